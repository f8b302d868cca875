"""Two defects of the offline path found from outside (session 7, bags q2 and q3).

* ``header.stamp = 0`` is "unstamped": the live node uses its own clock for it, so replay and the
  analysis loader use the message's log time (when the recorder received it). Before, replay of a
  rosbags bag with zero stamps wrote 1 output sample of 6000 (5999 ``stamp_repeated``) and the loader
  said "5999 repeated stamps" and "wheel/force ends 30 s before the measurements".
* A topic of the right name but the wrong type (``wheel/force`` stored as ``std_msgs/Float64``):
  replay decoded it as the force and copied the 12-byte payloads under the WrenchStamped channel
  type, a bag rosbags could not read and ``tire-start diagnose`` failed on with an IndexError. Now
  replay leaves such an input out (a warning; the node's subscription would never receive it) and the
  bulk decoder refuses payloads that cannot be of the declared type in one line.

The bags are written by rosbags (a writer this project did not write) or, for payloads under a
wrong type, by our BagWriter (it takes bytes as they are).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from node_helpers import fed_like_the_node
from rosbags import rosbag2, typesys
from rosbags.highlevel import AnyReader

from tire_start_ros.analysis.load import load_bag
from tire_start_ros.bags import cdr
from tire_start_ros.bags.reader import BagReader
from tire_start_ros.bags.topics import FLOAT64, TEMPERATURE, WRENCH, message_value
from tire_start_ros.bags.writer import BagWriter
from tire_start_ros.cli.main import main as cli_main
from tire_start_ros.config.settings import settings_from_values
from tire_start_ros.runtime.replay import replay

TS = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
T0_NS = 1_700_012_345_678_000_000  # a logger's epoch time, as in the outside tester's bags
VALUES = {"warmup": True, "tire_state_rate": 0.0}  # the tire topics with every sample


def _types():
    names = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time", FLOAT64, "geometry_msgs/msg/Vector3",
             "geometry_msgs/msg/Wrench", WRENCH, TEMPERATURE)
    return tuple(TS.types[name] for name in names)


def write_rosbags(path: Path, events: list[tuple[str, int, str, object]]) -> Path:
    """(topic, log ns, type, message) through ``rosbags.rosbag2.Writer`` in log-time order."""
    events = sorted(events, key=lambda e: e[1])
    with rosbag2.Writer(path, version=9, storage_plugin=rosbag2.StoragePlugin.MCAP) as w:
        conns = {}
        for topic, log, msgtype, msg in events:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=TS)
            w.write(conns[topic], log, TS.serialize_cdr(msg, msgtype))
    return path


def unstamped_drive(n: int, rate_hz: float, seed: int = 5, frame_ids: tuple[str, ...] = ("wheel",),
                    ambient_type: str = TEMPERATURE, force_stamp=lambda log: 0,
                    measured: bool = False) -> tuple[list, np.ndarray]:
    """Events of a drive whose WrenchStamped and Temperature messages carry header.stamp 0 (as
    ``force_stamp`` gives), logged at a jittering software clock; and the force values (N).

    ``frame_ids`` cycle over the stamped messages (several lengths: messages of unequal size);
    ``ambient_type`` Float64 stores ambient/temperature with the wrong type; ``measured`` adds
    measured/x1, x2 and tire_temperature (stamp 0) for the loader.
    """
    header, stamp_t, float64, vector3, wrench, wrench_stamped, temperature = _types()
    rng = np.random.default_rng(seed)
    dt = int(round(1e9 / rate_hz))
    force = 400.0 * rng.standard_normal(n)  # N, dynamic wheel force
    events = []
    for k in range(n):
        log = T0_NS + k * dt + int(rng.integers(-dt // 20, dt // 20))  # ±5 % log-time jitter
        frame = frame_ids[k % len(frame_ids)]
        st = force_stamp(log)
        w = wrench(vector3(0.0, 0.0, float(force[k])), vector3(0.0, 0.0, 0.0))
        stamp = stamp_t(st // 10**9, st % 10**9)
        events.append(("/wheel/force", log, WRENCH, wrench_stamped(header(stamp, frame), w)))
        events.append(("/road/height", log + 1000, FLOAT64, float64(0.004 * np.sin(k / 9.0))))
        if k % max(1, int(rate_hz // 10)) == 0:
            celsius = -30.0 + k / n
            msg = (float64(celsius) if ambient_type == FLOAT64
                   else temperature(header(stamp_t(0, 0), frame), celsius, 0.0))
            events.append(("/ambient/temperature", log + 2000, ambient_type, msg))
            events.append(("/vehicle/speed", log + 2000, FLOAT64, float64(20.0)))
        if measured:
            events.append(("/measured/x1", log - 3000, FLOAT64, float64(1e-3 * rng.standard_normal())))
            events.append(("/measured/x2", log - 3000, FLOAT64, float64(2e-3 * rng.standard_normal())))
            events.append(("/measured/tire_temperature", log - 3000, TEMPERATURE,
                           temperature(header(stamp_t(0, 0), frame), -30.0 + 5.0 * k / n, 0.0)))
    return events, force


def values_of(bag: Path, topic: str) -> np.ndarray:
    return np.array([message_value(topic, m.message) for m in BagReader(bag).messages([topic])])


def readable_by_rosbags(bag: Path) -> dict[str, str]:
    """Every message of every channel deserialises with rosbags under its declared type, and
    serialises back to as many bytes as it had; topic → type."""
    types = {}
    with AnyReader([bag]) as reader:
        for conn in reader.connections:
            types[conn.topic] = conn.msgtype
            for _, _, raw in reader.messages(connections=[conn]):
                msg = reader.deserialize(raw, conn.msgtype)
                again = TS.serialize_cdr(msg, conn.msgtype)
                assert len(again) == len(raw), (conn.topic, conn.msgtype, len(raw))
    return types


# -- header.stamp = 0 ---------------------------------------------------------------------------
def test_replay_of_zero_stamps_gives_what_the_node_gives(tmp_path, capsys):
    n = 2000
    events, force = unstamped_drive(n, 1000.0)
    bag = write_rosbags(tmp_path / "in", events)
    result = replay(bag, settings_from_values(VALUES), tmp_path / "out")
    expected = fed_like_the_node(bag, VALUES)
    assert len(expected) == n  # the node's rule loses nothing
    assert result.outputs == n and result.counters["stamp_repeated"] == 0
    assert np.array_equal(values_of(tmp_path / "out", "suspension/x1"), [s.x1 for s in expected])
    assert np.array_equal(values_of(tmp_path / "out", "tire/stiffness"), [s.tire_stiffness for s in expected])
    logs = [m.log_time_ns for m in BagReader(bag).raw_messages(["wheel/force"])]
    states = list(BagReader(tmp_path / "out").messages(["suspension/state"]))
    assert [s.message.header.stamp.sec * 10**9 + s.message.header.stamp.nanosec for s in states] == logs
    assert [s.log_time_ns for s in states] == logs
    assert result.unstamped == {"wheel/force": n, "ambient/temperature": n // 100}
    assert any("/wheel/force" in w and f"{n} of {n}" in w and "header.stamp 0" in w for w in result.warnings)
    assert cli_main(["replay", str(bag), "--params", "normal", "--out", str(tmp_path / "cli"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["output_samples"] == n and doc["unstamped"]["wheel/force"] == n


def test_replay_mixes_stamped_and_unstamped_samples_as_the_node_does(tmp_path):
    """Every other wheel-force message stamped 0.2 ms before its log time, the others unstamped."""
    n = 1000
    events, _ = unstamped_drive(n, 1000.0, force_stamp=lambda log: 0 if (log // 1000) % 2 else log - 200_000)
    bag = write_rosbags(tmp_path / "in", events)
    result = replay(bag, settings_from_values(VALUES), tmp_path / "out")
    expected = fed_like_the_node(bag, VALUES)
    zeros = sum(1 for m in BagReader(bag).messages(["wheel/force"]) if m.message.header.stamp.sec == 0)
    assert 0 < zeros < n and result.unstamped["wheel/force"] == zeros
    assert result.outputs == len(expected) > n // 2
    assert np.array_equal(values_of(tmp_path / "out", "suspension/x2"), [s.x2 for s in expected])


@pytest.mark.parametrize("frame_ids", [("wheel",), ("w", "front_left_wheel")], ids=["bulk", "one_by_one"])
def test_the_loader_uses_log_times_for_zero_stamps(tmp_path, frame_ids):
    """Equal-size messages go through the bulk decoder, frame_ids of two lengths one by one: both
    give the log times, and a note per topic."""
    n = 600  # 3 s at 200 Hz
    events, force = unstamped_drive(n, 200.0, frame_ids=frame_ids, measured=True)
    d = load_bag(write_rosbags(tmp_path / "in", events))
    assert d.n == n
    np.testing.assert_array_equal(d.force, force)
    for key, count in (("wheel/force", n), ("ambient/temperature", n // 20),
                       ("measured/tire_temperature", n)):
        said = f"{key}: {count} of {count} messages had header.stamp 0"
        assert any(note.startswith(said) and "log time" in note for note in d.notes), (key, d.notes)
    assert not any("repeated stamp" in note for note in d.notes), d.notes
    assert not any(" ends " in note or " starts " in note for note in d.notes), d.notes
    assert d.tire_temperature_c is not None and d.tire_temperature_c[-1] == pytest.approx(-25.0, abs=0.05)


# -- the right name, the wrong type ---------------------------------------------------------------
def test_replay_leaves_out_an_input_stored_with_another_type(tmp_path, capsys):
    n = 1000
    stamped = lambda log: log  # noqa: E731 - real stamps on the force
    events, _ = unstamped_drive(n, 1000.0, ambient_type=FLOAT64, force_stamp=stamped)
    bag = write_rosbags(tmp_path / "in", events)
    result = replay(bag, settings_from_values(VALUES), tmp_path / "out")
    types = readable_by_rosbags(tmp_path / "out")  # the old replay: 12-byte payloads as Temperature
    assert "/ambient/temperature" not in types and types["/wheel/force"] == WRENCH
    assert "ambient/temperature" not in result.inputs
    assert result.outputs == n and result.counters["no_temperature"] == n  # the model never saw it
    assert result.wrong_type == {"ambient/temperature": FLOAT64}
    assert any("/ambient/temperature" in w and FLOAT64 in w and TEMPERATURE in w for w in result.warnings)
    assert cli_main(["replay", str(bag), "--params", "normal", "--out", str(tmp_path / "cli")]) == 0
    err = capsys.readouterr().err
    assert "/ambient/temperature is stored as std_msgs/msg/Float64" in err


def test_replay_of_a_float64_wheel_force_says_why_there_is_none(tmp_path, capsys):
    """The outside tester's q3: wheel/force logged as std_msgs/Float64."""
    header, stamp_t, float64, *_ = _types()
    events = []
    for k in range(300):
        log = T0_NS + k * 5_000_000
        events += [("/wheel/force", log, FLOAT64, float64(100.0 * k)),
                   ("/road/height", log, FLOAT64, float64(0.0))]
    bag = write_rosbags(tmp_path / "in", events)
    with pytest.raises(ValueError, match="no wheel/force topic to integrate") as info:
        replay(bag, settings_from_values(VALUES), tmp_path / "out")
    assert FLOAT64 in str(info.value) and WRENCH in str(info.value) and "\n" not in str(info.value)
    assert cli_main(["replay", str(bag), "--params", "normal", "--out", str(tmp_path / "cli")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "stored as std_msgs/msg/Float64" in err, err


def test_replay_of_a_wheel_force_channel_without_messages_is_an_error(tmp_path, capsys):
    """Found from outside: a bag whose /wheel/force channel holds no message "replayed 0 input
    messages" and exited 0, while a bag without the channel, and `tire-start play`, said why."""
    header, stamp_t, float64, *_ = _types()
    bag = tmp_path / "in"
    with rosbag2.Writer(bag, version=9, storage_plugin=rosbag2.StoragePlugin.MCAP) as w:
        w.add_connection("/wheel/force", WRENCH, typestore=TS)
        road = w.add_connection("/road/height", FLOAT64, typestore=TS)
        for k in range(50):
            w.write(road, T0_NS + k * 5_000_000, TS.serialize_cdr(float64(0.0), FLOAT64))
    with pytest.raises(ValueError, match="/wheel/force holds no messages: nothing to integrate"):
        replay(bag, settings_from_values(VALUES), tmp_path / "out")
    assert cli_main(["replay", str(bag), "--params", "normal", "--out", str(tmp_path / "cli")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds no messages" in err, err


def test_replay_drops_wheel_forces_out_of_stamp_order_as_the_node_would_and_says_so(tmp_path, capsys):
    """Found from outside: log times of stamp + 0.1..3 ms of random delay at 500 Hz put 5 % of the
    wheel forces after a later-stamped one; replay dropped them as stamp_late without a word, which
    read as a contradiction of "the answer depends only on stamps". In log-time order (the order a
    live node receives them) each one that comes after a later stamp is dropped, and replay says so."""
    header, stamp_t, float64, vector3, wrench, wrench_stamped, temperature = _types()
    rng = np.random.default_rng(3)
    events = []
    for k in range(1000):
        stamp = T0_NS + k * 2_000_000
        log = stamp + int(rng.uniform(0.1e6, 3e6))
        w = wrench(vector3(0.0, 0.0, 0.0), vector3(0.0, 0.0, 0.0))
        w.force.z = float(100.0 * np.sin(k / 20.0))
        msg = wrench_stamped(header(stamp_t(stamp // 10**9, stamp % 10**9), "wheel"), w)
        events.append(("/wheel/force", log, WRENCH, msg))
        if k % 50 == 0:
            events.append(("/ambient/temperature", stamp, TEMPERATURE,
                           temperature(header(stamp_t(0, 0), ""), -30.0, 0.0)))
    bag = write_rosbags(tmp_path / "in", events)
    in_log_order = [e[3].header.stamp for e in sorted(events, key=lambda e: e[1]) if e[0] == "/wheel/force"]
    newest, late = -1, 0
    for st in in_log_order:
        ns = st.sec * 10**9 + st.nanosec
        late += ns < newest
        newest = max(newest, ns)
    assert 10 < late < 100  # the logger's reordering is there
    assert cli_main(["replay", str(bag), "--params", "normal", "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert f"stamp_late: {late} wheel forces came after a later-stamped one in log-time order" in out, out
    assert f"wrote {1000 - late} output samples" in out, out


def test_the_loader_says_when_it_reads_a_float64_wheel_force(tmp_path):
    """Found from outside: replay refuses a wheel/force stored as std_msgs/Float64, while the
    analysis read its value as the force without a word; it now says so in the load notes."""
    header, stamp_t, float64, *_ = _types()
    events = []
    for k in range(400):
        log = T0_NS + k * 10_000_000
        events += [("/wheel/force", log, FLOAT64, float64(100.0 * math.sin(k / 7.0))),
                   ("/measured/x1", log, FLOAT64, float64(1e-4 * math.sin(k / 7.0))),
                   ("/measured/x2", log, FLOAT64, float64(1e-5 * math.sin(k / 7.0)))]
    data = load_bag(write_rosbags(tmp_path / "in", events))
    assert np.allclose(data.force[:50], 100.0 * np.sin(np.arange(50) / 7.0))  # read as the force
    notes = [n for n in data.notes if n.startswith("wheel/force: stored as")]
    assert notes == [f"wheel/force: stored as {FLOAT64}, not the contract's {WRENCH}: its value is read "
                     "as the signal"], data.notes
    assert not [n for n in data.notes if n.startswith("measured/x1: stored as")]  # its own type: quiet


def _misfit_bag(path: Path, topic: str, declared: str, payload) -> Path:
    """A short measured bag (1 s at 100 Hz) whose ``topic`` declares ``declared`` but holds
    ``payload(k)`` bytes; the other topics are right."""
    right = {"measured/x1": FLOAT64, "measured/x2": FLOAT64, "wheel/force": WRENCH}
    with BagWriter(path, wall_clock=False) as w:
        for name, ty in right.items():
            w.add_topic(name, declared if name == topic else ty)
        for k in range(100):
            t = T0_NS + k * 10_000_000
            for name, ty in right.items():
                data = (payload(k, t) if name == topic else
                        cdr.encode_value(ty, 1e-3 * k, t, "wheel"))
                w.write(name, data, t)
    return path


@pytest.mark.parametrize(("topic", "declared", "payload", "size"), [
    ("wheel/force", WRENCH, lambda k, t: cdr.float64(1.0 * k), "12-byte"),  # replay's old output: IndexError
    ("measured/x1", FLOAT64, lambda k, t: cdr.wrench_stamped(t, 1.0 * k), "68-byte"),
    ("measured/x1", FLOAT64, lambda k, t: cdr.wrench_stamped(t, 1.0, "w" * (k % 9)), "-byte"),  # sizes vary
    ("measured/x2", FLOAT64, lambda k, t: cdr.temperature(t, 1.0 * k), "36-byte"),
    ("wheel/force", WRENCH, lambda k, t: cdr.temperature(t, 1.0 * k), "36-byte"),
], ids=["float64_as_wrench", "wrench_as_float64", "wrench_as_float64_unequal", "temperature_as_float64",
        "temperature_as_wrench"])
def test_diagnose_refuses_payloads_of_another_type_in_one_line(tmp_path, capsys, topic, declared, payload,
                                                                size):
    bag = _misfit_bag(tmp_path / "bag", topic, declared, payload)
    assert cli_main(["diagnose", str(bag), "--params", "normal"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"/{topic}" in err and declared in err and size in err and "payload" in err, err


def test_replay_refuses_a_wrench_channel_holding_float64_payloads(tmp_path, capsys):
    """What the old replay wrote for q3, replayed: one line naming topic, type and size."""
    bag = _misfit_bag(tmp_path / "bag", "wheel/force", WRENCH, lambda k, t: cdr.float64(1.0 * k))
    assert cli_main(["replay", str(bag), "--params", "normal", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "/wheel/force: a 12-byte payload cannot be a " + WRENCH in err, err
