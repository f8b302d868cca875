"""`tire-start replay`: the node's model over a bag, deterministic and equal to the offline model."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from node_helpers import fed_like_the_node
from rosbags.highlevel import AnyReader

from tire_start_ros.bags import cdr
from tire_start_ros.bags.reader import BagReader
from tire_start_ros.bags.writer import BagWriter
from tire_start_ros.config.params_file import load_params_file, model_params
from tire_start_ros.config.settings import settings_from_values
from tire_start_ros.model.simulate import input_matrix, simulate
from tire_start_ros.runtime.realtime import RealtimeSuspension
from tire_start_ros.runtime.replay import replay
from tire_start_ros.testing.input_bags import START_NS as T0
from tire_start_ros.testing.input_bags import write_input_bag as make_input_bag

REPO = Path(__file__).resolve().parents[1]
BUNDLED = REPO / "bags" / "cold_start_drive"


def outputs(bag: Path, topic: str) -> np.ndarray:
    r = BagReader(bag)
    from tire_start_ros.bags.topics import message_value

    return np.array([message_value(topic, m.message) for m in r.messages([topic])])


def test_constant_coefficients_equal_the_offline_state_space_to_1e_9(tmp_path):
    force, road = make_input_bag(tmp_path / "in")
    values = load_params_file("adverse") | {"warmup": False}
    replay(tmp_path / "in", settings_from_values(values), tmp_path / "out")
    x1 = outputs(tmp_path / "out", "suspension/x1")
    x2 = outputs(tmp_path / "out", "suspension/x2")
    y = simulate(model_params(values), 1e-3, input_matrix(len(force), force=force, road_height=road))
    assert len(x1) == len(force)
    assert np.max(np.abs(x1 - y[:, 0])) < 1e-9 * np.max(np.abs(y[:, 0]))
    assert np.max(np.abs(x2 - y[:, 1])) < 1e-9 * np.max(np.abs(y[:, 1]))


def test_warm_up_replay_equals_the_model_fed_by_hand(tmp_path):
    force, road = make_input_bag(tmp_path / "in", seconds=3.0)
    values = {"warmup": True, "tire_state_rate": 0.0}  # the tire topics with every sample
    replay(tmp_path / "in", settings_from_values(values), tmp_path / "out")
    expected = fed_like_the_node(tmp_path / "in", values)
    c1 = outputs(tmp_path / "out", "tire/stiffness")
    assert np.array_equal(c1, [o.tire_stiffness for o in expected])
    assert np.array_equal(outputs(tmp_path / "out", "suspension/x1"), [o.x1 for o in expected])
    assert c1[0] == pytest.approx(1.7e6, rel=1e-4) and c1[-1] < c1[0]


def _per_message_records(bag: Path, values: dict) -> dict[str, list[tuple[int, int, bytes]]]:
    """topic → (sequence, log time, CDR) as writing message by message gives them: the model fed by
    hand, each sample's outputs by the node's per-message encoders (sample_cdr, tire_cdr) at its
    stamp, in sample order; the inputs copied with their log times."""
    from tire_start_ros.runtime.outputs import OutputSchedule, sample_cdr, tire_cdr

    settings = settings_from_values(values)
    frame = settings.node.frame_id
    expected: dict[str, list[tuple[int, int, bytes]]] = {}
    schedule = OutputSchedule.for_settings(settings.realtime)
    for sample in fed_like_the_node(bag, values):
        per_sample, tire = schedule(sample.stamp_ns)
        encoded = ((sample_cdr(sample, frame) if per_sample else [])
                   + (tire_cdr(sample, frame) if tire else []))
        for topic, data in encoded:
            records = expected.setdefault("/" + topic, [])
            records.append((len(records), sample.stamp_ns, data))
    for m in BagReader(bag).raw_messages():
        records = expected.setdefault(m.topic, [])
        records.append((len(records), m.log_time_ns, m.message))
    return expected


def _file_records(bag: Path) -> dict[str, list[tuple[int, int, bytes]]]:
    """topic → (sequence, log time, data) in file order (mcap's reader, CRCs checked)."""
    from mcap.reader import make_reader

    got: dict[str, list[tuple[int, int, bytes]]] = {}
    with open(bag / f"{bag.name}_0.mcap", "rb") as fh:
        for _, ch, msg in make_reader(fh, validate_crcs=True).iter_messages(log_time_order=False):
            got.setdefault(ch.topic, []).append((msg.sequence, msg.log_time, msg.data))
            assert msg.publish_time == msg.log_time
    return got


def test_every_output_record_is_what_the_per_message_encoders_give(tmp_path):
    """The replay writes its outputs in blocks (runtime/output_columns.py, BagWriter.write_block):
    per topic the same payload bytes, sequence numbers and log times (the sample stamps), in the
    same order, as message by message; the inputs copied byte for byte with their log times."""
    make_input_bag(tmp_path / "in", seconds=5.3)  # > 2 windows of 2048 messages
    values = {"warmup": True, "tire_state_rate": 7.0, "output_decimation": 3, "frame_id": "rear_right"}
    replay(tmp_path / "in", settings_from_values(values), tmp_path / "out")
    got = _file_records(tmp_path / "out")
    assert got == _per_message_records(tmp_path / "in", values)
    assert len(got["/suspension/state"]) == 1767 and len(got["/tire/damping"]) == 38


def _force_bag(path: Path, stamps: list[int], logs: list[int] | None = None) -> None:
    """wheel/force with the given header stamps, logged at 1 kHz from T0 (or at ``logs``), and one
    temperature first."""
    logs = [T0 + k * 10**6 for k in range(len(stamps))] if logs is None else logs
    with BagWriter(path, wall_clock=False) as w:
        w.add_topic("ambient/temperature", "sensor_msgs/msg/Temperature")
        w.add_topic("wheel/force", "geometry_msgs/msg/WrenchStamped")
        w.write("ambient/temperature", cdr.temperature(T0, -30.0), T0)
        for k, (stamp, log) in enumerate(zip(stamps, logs, strict=True)):
            w.write("wheel/force", cdr.wrench_stamped(stamp, 500.0 * np.sin(0.05 * k)), log)


def test_outputs_of_a_clock_reset_stay_in_sample_order(tmp_path):
    """Stamps that jump back 10 s (a sensor clock reset: the model resets) are the outputs' log times:
    each topic's records stay in sample order, sequence numbers rising, as message by message
    (found from outside: a block sorted by log time put the samples after the jump first)."""
    stamps = [T0 + k * 10**6 for k in range(300)] + [T0 - 10**10 + k * 10**6 for k in range(300, 3000)]
    _force_bag(tmp_path / "in", stamps)
    values = {"warmup": True, "tire_state_rate": 0.0}
    result = replay(tmp_path / "in", settings_from_values(values), tmp_path / "out")
    assert result.counters["stamp_backwards"] == 1
    got = _file_records(tmp_path / "out")
    assert got == _per_message_records(tmp_path / "in", values)
    assert [s for s, _, _ in got["/suspension/x1"]] == list(range(3000))


@pytest.mark.parametrize("late", [False, True], ids=["stamped before 1970", "unstamped, logged after 2038"])
def test_a_stamp_no_output_can_carry_is_dropped_and_counted_as_the_node_does(tmp_path, late):
    """An output's log time is its sample stamp (MCAP's are unsigned) and its header holds int32
    seconds: such a sample is dropped and counted (``stamp_out_of_range``) by the model the node
    and the replay share, and the samples after it go on from the state before it. Found from
    outside: the node took a stamp of -5 s (a reset, the tire cold-soaked again) and recorded
    outputs that the replay of its own bag refused; before that, a bare struct.error."""
    good = [T0 + k * 10**6 for k in range(2500)]
    after = [T0 + k * 10**6 for k in range(2500, 2600)]
    bad = [2**31 * 10**9 + k for k in range(3)] if late else [-5 * 10**9 + k for k in range(3)]
    stamps = good + ([0, 0, 0] if late else bad) + after
    logs = good + (bad if late else [T0 + 2500 * 10**6 - 1] * 3) + after
    _force_bag(tmp_path / "in", stamps, logs)
    result = replay(tmp_path / "in", settings_from_values({}), tmp_path / "out")
    assert result.counters["stamp_out_of_range"] == 3
    assert result.counters["stamp_backwards"] == 0 and result.counters["stamp_jump"] == 0
    assert result.outputs == 2600
    with AnyReader([tmp_path / "out"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/suspension/x1"] == 2600 and counts["/wheel/force"] == 2603  # every input recorded
    rt = RealtimeSuspension.from_values({})  # the same messages, straight into the model
    rt.on_ambient_temperature(-30.0)
    outs = [rt.on_force(s or log, 500.0 * np.sin(0.05 * k))
            for k, (s, log) in enumerate(zip(stamps, logs, strict=True))]
    assert rt.counters["stamp_out_of_range"] == 3 and outs[2500:2503] == [None] * 3
    with AnyReader([tmp_path / "out"]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/suspension/x1")
        x1 = [reader.deserialize(raw, conn.msgtype).data for _, _, raw in reader.messages(connections=[conn])]
    assert x1[-1] == outs[-1].x1  # the samples after the bad ones go on as if they were not there


def test_a_replayed_bag_replays_to_the_same_outputs_with_its_inputs_in_the_same_order(tmp_path):
    """Inputs logged at the same time (the first temperature with the first force) keep their
    order in the output bag, so replaying it again gives the same outputs."""
    make_input_bag(tmp_path / "in", seconds=3.0, rate_hz=200)
    settings = settings_from_values(load_params_file("normal"))
    replay(tmp_path / "in", settings, tmp_path / "once")
    replay(tmp_path / "once", settings, tmp_path / "twice")
    inputs = ["/wheel/force", "/ambient/temperature", "/vehicle/speed", "/road/height"]
    order = [(m.topic, m.log_time_ns) for m in BagReader(tmp_path / "in").raw_messages()]
    assert len(set(t for _, t in order)) < len(order)  # there are ties
    assert [(m.topic, m.log_time_ns) for m in BagReader(tmp_path / "once").raw_messages(inputs)] == order
    for topic in ("suspension/x1", "tire/temperature"):
        assert np.array_equal(outputs(tmp_path / "once", topic), outputs(tmp_path / "twice", topic)), topic


def test_a_payload_that_cannot_be_its_type_stops_the_replay_after_writing_what_came_before(tmp_path):
    """The block being gathered when a bad message arrives is written before the error goes up."""
    with BagWriter(tmp_path / "in", wall_clock=False) as w:
        w.add_topic("wheel/force", "geometry_msgs/msg/WrenchStamped")
        for k in range(3000):
            w.write("wheel/force", cdr.wrench_stamped(T0 + k * 10**6, 10.0 * k), T0 + k * 10**6)
        w.write("wheel/force", cdr.float64(1.0), T0 + 3000 * 10**6)  # a Float64 under a wrench channel
    from tire_start_ros.bags.reader import BagError

    with pytest.raises(BagError, match="wheel/force"):
        replay(tmp_path / "in", settings_from_values({}), tmp_path / "out")
    topics = BagReader(tmp_path / "out").topics()
    assert topics["/wheel/force"][1] == topics["/suspension/x1"][1] == 3000


def test_the_same_bag_twice_gives_identical_payloads(tmp_path):
    make_input_bag(tmp_path / "in", seconds=2.0)
    replay(tmp_path / "in", settings_from_values({"warmup": True}), tmp_path / "a")
    replay(tmp_path / "in", settings_from_values({"warmup": True}), tmp_path / "b")
    a = [(m.topic, m.log_time_ns, m.message) for m in BagReader(tmp_path / "a").raw_messages()]
    b = [(m.topic, m.log_time_ns, m.message) for m in BagReader(tmp_path / "b").raw_messages()]
    assert a == b and len(a) > 2000 * 6


def test_output_bag_reads_with_rosbags_and_holds_inputs_and_outputs(tmp_path):
    make_input_bag(tmp_path / "in", seconds=1.0)
    result = replay(tmp_path / "in", settings_from_values({"warmup": True}), tmp_path / "out")
    with AnyReader([tmp_path / "out"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        wrench = next(c for c in reader.connections if c.topic == "/suspension/tire_wrench")
        first = next(reader.messages(connections=[wrench]))
        msg = reader.deserialize(first[2], wrench.msgtype)
        state_conn = next(c for c in reader.connections if c.topic == "/suspension/state")
        states = [reader.deserialize(raw, state_conn.msgtype) for _, _, raw in
                  reader.messages(connections=[state_conn])]
    assert counts["/wheel/force"] == counts["/suspension/x1"] == counts["/suspension/state"] == 1000
    assert counts["/tire/pressure"] == 10  # 1 s of stamps at the default tire_state_rate of 10 Hz
    assert types["/tire/pressure"] == "sensor_msgs/msg/FluidPressure"
    assert types["/suspension/state"] == "sensor_msgs/msg/JointState"
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == T0
    assert result.outputs == 1000
    # suspension/state: stamped, names wheel/body, and the same x1, x2 as the Float64 topics
    x1 = outputs(tmp_path / "out", "suspension/x1")
    x2 = outputs(tmp_path / "out", "suspension/x2")
    assert [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states[:3]] == [T0, T0 + 10**6,
                                                                                       T0 + 2 * 10**6]
    assert all(list(s.name) == ["wheel", "body"] for s in states)
    assert np.array_equal([s.position[0] for s in states], x1)
    assert np.array_equal([s.position[1] for s in states], x2)
    wrench_z = outputs(tmp_path / "out", "suspension/tire_wrench")
    assert np.array_equal([s.effort[0] for s in states], wrench_z)
    assert max(abs(s.velocity[0]) for s in states) > 0


def test_tire_state_at_its_own_rate_in_stamp_time(tmp_path):
    """tire/* at tire_state_rate Hz of stamp time: 2 s at 1 kHz and 4 Hz -> stamps 0, 250 ms, ...;
    each value is the model's at that stamp."""
    make_input_bag(tmp_path / "in", seconds=2.0)
    replay(tmp_path / "in", settings_from_values({"warmup": True, "tire_state_rate": 4.0}), tmp_path / "out")
    r = BagReader(tmp_path / "out")
    msgs = list(r.messages(["tire/temperature"]))
    stamps = [m.message.header.stamp.sec * 10**9 + m.message.header.stamp.nanosec for m in msgs]
    assert stamps == [T0 + k * 250_000_000 for k in range(8)]
    every_sample = settings_from_values({"warmup": True, "tire_state_rate": 0.0})
    replay(tmp_path / "in", every_sample, tmp_path / "every")
    every = {m.message.header.stamp.sec * 10**9 + m.message.header.stamp.nanosec: m.message.temperature
             for m in BagReader(tmp_path / "every").messages(["tire/temperature"])}
    assert len(every) == 2000
    assert [m.message.temperature for m in msgs] == [every[s] for s in stamps]


def test_tire_state_keeps_its_rate_on_an_input_whose_intervals_round_short():
    """Found from outside: a 30 Hz force stamped from float seconds near 1.7e9 (``sec = int(t)``,
    ``nanosec = round(frac * 1e9)``) gave 160 tire messages in 20 s at 10 Hz: three intervals
    a nanosecond short of 0.1 s waited for a fourth. Now each 0.1 s slot takes its first sample."""
    from tire_start_ros.runtime.outputs import OutputSchedule

    def stamp(t: float) -> int:
        sec = int(t)
        return sec * 10**9 + round((t - sec) * 1e9)

    for rate_in in (30.0, 200.0, 1000.0 / 3.0):
        schedule = OutputSchedule(1, 10.0)
        stamps = [stamp(1.7e9 + 12345.678 + k / rate_in) for k in range(int(20 * rate_in))]
        tire = [s for s in stamps if schedule(s)[1]]
        assert len(tire) == 200, (rate_in, len(tire))
        assert min(np.diff(tire)) > 1e8 - 1e9 / rate_in - 1e3  # one per slot: never a burst
    schedule = OutputSchedule(1, 10.0)  # a pause of 1 s: one publication after it, no burst
    stamps = [k * 10**7 for k in range(50)] + [1_500_000_000 + k * 10**7 for k in range(50)]
    tire = [s for s in stamps if schedule(s)[1]]
    assert tire == [k * 10**8 for k in range(5)] + [1_500_000_000 + k * 10**8 for k in range(5)]


def test_decimation_writes_every_nth_sample(tmp_path):
    make_input_bag(tmp_path / "in", seconds=1.0)
    replay(tmp_path / "in", settings_from_values({"output_decimation": 10}), tmp_path / "out")
    assert BagReader(tmp_path / "out").topics()["/suspension/x1"][1] == 100


def test_the_settings_frame_id_stamps_the_outputs_as_the_node_would(tmp_path):
    """A parameter file's frame_id reaches the replay's headers (the node's own setting)."""
    make_input_bag(tmp_path / "in", seconds=0.05)
    replay(tmp_path / "in", settings_from_values({"frame_id": "front_left_wheel"}), tmp_path / "out")
    r = BagReader(tmp_path / "out")
    for topic in ("suspension/tire_wrench", "suspension/state", "tire/temperature"):
        assert {m.message.header.frame_id for m in r.messages([topic])} == {"front_left_wheel"}, topic


def tire_start(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tire_start_ros.cli.main", *args],
                          capture_output=True, text=True, cwd=REPO)


def test_cli_replays_the_bundled_cold_start_with_a_plot(tmp_path):
    res = tire_start("replay", str(BUNDLED), "--params", "normal", "--out", str(tmp_path / "out"),
                     "--plot", str(tmp_path / "p.png"), "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["inputs"]["wheel/force"] == doc["output_samples"] == 120_000
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    c1 = outputs(tmp_path / "out", "tire/stiffness")
    assert c1[0] == pytest.approx(1.7e6, rel=1e-4) and c1[-1] < 1.69e6


@pytest.mark.parametrize(("setup", "message"), [("missing", "no such bag"), ("no_force", "no wheel/force")])
def test_cli_errors_are_one_line(tmp_path, setup, message):
    bag = tmp_path / "in"
    if setup == "no_force":
        with BagWriter(bag) as w:
            w.add_topic("vehicle/speed", "std_msgs/msg/Float64")
            w.write("vehicle/speed", cdr.float64(1.0), T0)
    res = tire_start("replay", str(bag), "--params", "normal", "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    assert message in res.stderr and "Traceback" not in res.stderr
