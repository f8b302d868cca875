"""Four corners of one car across processes (issue 11, item 10).

``ros2 launch`` has no wheel here, so the four suspension_node processes are started as
``launch/vehicle.launch.py`` starts them: the *installed* launch file is loaded, its own description
(:func:`describe`, the corner table of ``tire_start_ros.node.vehicle``) gives the four command lines
that launch_ros would run (``<prefix>/lib/tire_start_ros/suspension_node --ros-args -r __ns:=...``),
with the installed ``msg_config/vehicle.yaml`` and a ``record_dir``. Then, with real rclpy and DDS:
one shared /ambient/temperature and /vehicle/speed; wheel force on /front_left (+1 kN) and on
/rear_right (-500 N) only; `tire-start monitor --namespace` on both, `tire-start record` of one
corner, and each corner's own bag. One scenario runs once (module fixture, about
15 s here); the tests below check its parts.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from node_helpers import ros2_run_executable, set_stamp, wait_for  # noqa: E402

from tire_start_ros.config.params_file import load_params_file  # noqa: E402
from tire_start_ros.runtime.realtime import RealtimeSuspension  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros_context")

CORNERS = ("front_left", "front_right", "rear_left", "rear_right")
PARTS = ("inputs", "samples", "timing", "tire")
MS = 1_000_000
N_FORCES = 300  # per driven corner, sent at 200 Hz
FORCE = {"front_left": 1000.0, "rear_right": -500.0}  # N, a different answer per driven corner
AMBIENT_C = -30.0
SPEED = 12.5  # m/s


def _installed_launch_file() -> Path:
    """share/tire_start_ros/launch/vehicle.launch.py of this environment, found as ros2 launch finds
    it (get_package_share_directory under AMENT_PREFIX_PATH)."""
    code = ("from ament_index_python.packages import get_package_share_directory as g; "
            "print(g('tire_start_ros'))")
    env = {**os.environ, "AMENT_PREFIX_PATH": sys.prefix}
    share = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           check=True, cwd="/").stdout.strip()
    path = Path(share) / "launch" / "vehicle.launch.py"
    assert path.is_file(), f"{path} missing (make venv?)"
    return path


def _load_launch_module(path: Path) -> Any:
    spec = importlib.util.spec_from_file_location("vehicle_launch", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # imports no launch/launch_ros at module level
    return module


@dataclass
class Run:
    commands: dict[str, list[str]]
    params_file: str
    record_dir: Path
    x1: dict[str, list[float]]
    diagnostics: list = field(default_factory=list)
    monitor_front_left: str = ""
    monitor_rear_right: dict = field(default_factory=dict)
    record_json: dict = field(default_factory=dict)
    record_bag: Path | None = None
    exit_codes: dict[str, int] = field(default_factory=dict)
    logs: dict[str, str] = field(default_factory=dict)


class Car:
    """The test's side: the vehicle-level publishers, two corners' wheel force, every corner's x1."""

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Temperature
        from std_msgs.msg import Float64

        self.node = rclpy.create_node(f"four_corners_test_{os.getpid()}")
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        n = self.node
        self.ambient = n.create_publisher(Temperature, "/ambient/temperature", qos)
        self.speed = n.create_publisher(Float64, "/vehicle/speed", qos)
        self.force = {c: n.create_publisher(WrenchStamped, f"/{c}/wheel/force", qos) for c in CORNERS}
        self.x1: dict[str, list[float]] = {c: [] for c in CORNERS}
        self.subs = [n.create_subscription(Float64, f"/{c}/suspension/x1",
                                           lambda m, c=c: self.x1[c].append(m.data), qos) for c in CORNERS]
        self.diagnostics: list = []
        self.subs.append(n.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 100))
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)

    def spin(self) -> None:
        self.executor.spin_once(timeout_sec=0.01)

    def wait(self, cond, timeout: float = 30.0, what: str = "") -> None:
        wait_for(cond, self.spin, timeout, what)

    def vehicle_inputs(self) -> None:
        from sensor_msgs.msg import Temperature
        from std_msgs.msg import Float64

        self.ambient.publish(Temperature(temperature=AMBIENT_C))
        self.speed.publish(Float64(data=SPEED))

    def subscribers(self, topic: str, prefix: str) -> int:
        return sum(i.node_name.startswith(prefix) for i in self.node.get_subscriptions_info_by_topic(topic))

    def tire_value(self, corner: str, key: str) -> str | None:
        """The latest value of ``key`` in this corner's ``tire`` status."""
        name = f"/{corner}/suspension_node: tire"
        for arr in reversed(self.diagnostics):
            for st in arr.status:
                if st.name == name:
                    return {kv.key: kv.value for kv in st.values}.get(key)
        return None

    def drive(self, n: int, period_s: float = 0.005) -> None:
        """n samples per driven corner, stamped on a grid of period_s from now (so the lag is real), the
        vehicle inputs every 100 samples."""
        from geometry_msgs.msg import WrenchStamped

        t0 = time.time_ns() // MS * MS  # the node clock's time: the lag in /diagnostics is real
        next_t = time.monotonic()
        for k in range(n):
            for corner, value in FORCE.items():
                msg = set_stamp(WrenchStamped(), t0 + round(k * period_s * 1e9))
                msg.wrench.force.z = value
                self.force[corner].publish(msg)
            if k % 100 == 99:
                self.vehicle_inputs()
            next_t += period_s
            while time.monotonic() < next_t:
                self.executor.spin_once(timeout_sec=max(0.0, next_t - time.monotonic()))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def _cli(args: list[str], cwd: Path) -> subprocess.Popen:
    # cwd outside the checkout: the installed copy runs, as a user's `tire-start` does
    return subprocess.Popen([sys.executable, "-m", "tire_start_ros.cli.main", *args], env=dict(os.environ),
                            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _interrupt(proc: subprocess.Popen, timeout: float = 20.0) -> tuple[str, str]:
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err
    return out, err


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Run:
    tmp = tmp_path_factory.mktemp("four_corners")
    old_prefix = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = sys.prefix  # what a sourced install sets; the launch file looks here
    try:
        launch = _load_launch_module(_installed_launch_file())
        defaults = {name: default for name, default, _ in launch.LAUNCH_ARGUMENTS}
        nodes = launch.describe(**{**defaults, "record_dir": str(tmp / "bags")})
    finally:
        if old_prefix is None:
            os.environ.pop("AMENT_PREFIX_PATH")
        else:
            os.environ["AMENT_PREFIX_PATH"] = old_prefix
    prefix = ros2_run_executable("suspension_node").parents[2]
    commands = {c.corner: c.command(prefix) for c in nodes}
    (tmp / "bags").mkdir()
    result = Run(commands=commands, params_file=nodes[0].params_file, record_dir=tmp / "bags",
                 x1={}, record_bag=tmp / "front_left_cli_bag")
    logs = {c: open(tmp / f"{c}.log", "wb") for c in commands}  # noqa: SIM115 - closed in finally
    procs = {c: subprocess.Popen(cmd, env=dict(os.environ), cwd=tmp, stdout=logs[c], stderr=subprocess.STDOUT)
             for c, cmd in commands.items()}
    car = Car()
    helpers: list[subprocess.Popen] = []
    try:
        def up() -> bool:
            for c, p in procs.items():
                if p.poll() is not None:
                    raise AssertionError(f"{c} exited:\n{(tmp / f'{c}.log').read_text()}")
            return (car.ambient.get_subscription_count() == 4 and car.speed.get_subscription_count() == 4
                    and all(p.get_subscription_count() == 1 for p in car.force.values())
                    and all(s.get_publisher_count() == 1 for s in car.subs[:4]))
        car.wait(up, 90.0, "the four corners to come up")

        record = _cli(["record", str(result.record_bag), "--namespace", "/front_left", "suspension/x1",
                       "wheel/force", "suspension/tire_wrench", "/ambient/temperature",
                       "/rear_right/suspension/x1", "--json"], tmp)
        mon_fl = _cli(["monitor", "--namespace", "/front_left"], tmp)
        mon_rr = _cli(["monitor", "--namespace", "rear_right", "--json"], tmp)
        helpers += [record, mon_fl, mon_rr]
        car.wait(lambda: car.subscribers("/front_left/suspension/x1", "tire_start_recorder_") == 1
                 and car.subscribers("/front_left/wheel/force", "tire_start_recorder_") == 1
                 and car.subscribers("/front_left/suspension/tire_wrench", "tire_start_recorder_") == 1
                 and car.subscribers("/ambient/temperature", "tire_start_recorder_") == 1
                 and car.subscribers("/rear_right/suspension/x1", "tire_start_recorder_") == 1
                 and car.subscribers("/front_left/suspension/x1", "tire_start_monitor_") == 1
                 and car.subscribers("/rear_right/suspension/x1", "tire_start_monitor_") == 1
                 and car.subscribers("/diagnostics", "tire_start_monitor_") == 2
                 # matched with this process's publishers (DDS, not only the graph): the corner's
                 # node, the recorder, the monitor; the ambient one also by the two monitors, which
                 # found it remapped to /ambient/temperature in the graph
                 and car.force["front_left"].get_subscription_count() == 3
                 and car.force["rear_right"].get_subscription_count() == 2
                 and car.ambient.get_subscription_count() == 4 + 1 + 2,
                 60.0, "the recorder and the monitors to subscribe")

        def shared_inputs_in() -> bool:
            car.vehicle_inputs()
            t_end = time.monotonic() + 0.2
            while time.monotonic() < t_end:
                car.spin()
            return all(car.tire_value(c, "ambient (degC)") == f"{AMBIENT_C:g}"
                       and car.tire_value(c, "speed (m/s)") == f"{SPEED:g}" for c in CORNERS)
        car.wait(shared_inputs_in, 30.0, "every corner to report the shared ambient temperature and speed")

        car.drive(N_FORCES)
        last, since = (-1, -1), time.monotonic()
        while time.monotonic() - since < 0.5:  # until the outputs stop coming
            car.spin()
            now = (len(car.x1["front_left"]), len(car.x1["rear_right"]))
            if now != last:
                last, since = now, time.monotonic()
        n_diag = len(car.diagnostics)
        car.wait(lambda: {st.hardware_id for arr in car.diagnostics[n_diag:] for st in arr.status}
                 >= {f"/{c}/suspension_node" for c in CORNERS}, 10.0, "one more /diagnostics of every corner")

        out, _ = _interrupt(mon_fl)
        result.monitor_front_left = out
        out, _ = _interrupt(mon_rr)
        result.monitor_rear_right = json.loads(out)
        out, _ = _interrupt(record)
        result.record_json = json.loads(out)
        result.x1 = {c: list(v) for c, v in car.x1.items()}
        result.diagnostics = list(car.diagnostics)
    finally:
        for h in helpers:
            if h.poll() is None:
                h.kill()
                h.communicate()
        car.close()
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for c, p in procs.items():
            try:
                result.exit_codes[c] = p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                result.exit_codes[c] = p.wait()
            logs[c].close()
            result.logs[c] = (tmp / f"{c}.log").read_text(errors="replace")
    return result


def _statuses(run: Run, corner: str) -> dict[str, Any]:
    """The latest status of each part of this corner, by name."""
    out: dict[str, Any] = {}
    for arr in run.diagnostics:
        for st in arr.status:
            if st.hardware_id == f"/{corner}/suspension_node":
                out[st.name] = st
    return out


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _model_x1_from_bag(bag: Path, corner: str) -> tuple[list[float], list[float]]:
    """(x1 the node recorded, x1 of the model fed the node's recorded inputs in their order)."""
    from tire_start_ros.bags.reader import BagReader

    r = BagReader(bag)
    model = RealtimeSuspension.from_values(load_params_file(f"vehicle:/{corner}/suspension_node"))
    recorded = [m.message.data for m in r.messages([f"/{corner}/suspension/x1"])]
    expected = []
    for m in r.messages([f"/{corner}/wheel/force", "/ambient/temperature", "/vehicle/speed"]):
        if m.topic == "/ambient/temperature":
            model.on_ambient_temperature(m.message.temperature)
        elif m.topic == "/vehicle/speed":
            model.on_speed(m.message.data)
        else:
            stamp = m.message.header.stamp.sec * 10**9 + m.message.header.stamp.nanosec
            out = model.on_force(stamp, m.message.wrench.force.z)
            if out is not None:
                expected.append(out.x1)
    return recorded, expected


def test_the_commands_are_the_launch_files_description(run):
    exe = str(ros2_run_executable("suspension_node"))
    assert sorted(run.commands) == sorted(CORNERS)
    assert run.params_file.endswith("share/tire_start_ros/msg_config/vehicle.yaml")
    for corner, cmd in run.commands.items():
        args = cmd[1:]
        assert cmd[0] == exe
        assert args[:5] == ["--ros-args", "-r", "__node:=suspension_node", "-r", f"__ns:=/{corner}"]
        pairs = list(zip(args[1::2], args[2::2], strict=True))  # after --ros-args: flag, value
        assert ("--params-file", run.params_file) in pairs
        assert ("-p", f"record:={run.record_dir / corner}") in pairs
        # inside /front_left a relative ambient/temperature would be /front_left/ambient/temperature:
        # the remap makes it the one absolute topic of the car
        assert ("-r", "ambient/temperature:=/ambient/temperature") in pairs
        assert ("-r", "vehicle/speed:=/vehicle/speed") in pairs
        assert not any(a.startswith("wheel/force:=") for a in args)  # the wheel force stays per corner


def test_every_corner_ran_and_shut_down_cleanly(run):
    for corner in CORNERS:
        assert run.exit_codes[corner] == 0, run.logs[corner]
        assert "finalised" in run.logs[corner], run.logs[corner]
        assert "Traceback" not in run.logs[corner]


def test_each_corner_reacts_only_to_its_own_wheel_force(run):
    fl, rr = run.x1["front_left"], run.x1["rear_right"]
    print(f"x1 messages: { {c: len(v) for c, v in run.x1.items()} }")
    assert len(fl) > 0.9 * N_FORCES and len(rr) > 0.9 * N_FORCES
    assert run.x1["front_right"] == [] and run.x1["rear_left"] == []  # no force: they publish nothing
    # +1 kN against -500 N: each corner its own answer (the flat spot, at the shared speed, is common)
    assert max(abs(a - b) for a, b in zip(fl, rr, strict=False)) > 1e-5
    assert max(fl) > max(rr)
    for corner in ("front_right", "rear_left"):
        samples = _values(_statuses(run, corner)[f"/{corner}/suspension_node: samples"])
        assert samples["accepted"] == "0" and samples["published"] == "0"
    samples = _values(_statuses(run, "front_left")["/front_left/suspension_node: samples"])
    assert int(samples["accepted"]) == len(fl)


def test_every_corner_received_the_shared_ambient_temperature_and_speed(run):
    for corner in CORNERS:
        tire = _values(_statuses(run, corner)[f"/{corner}/suspension_node: tire"])
        assert tire["ambient (degC)"] == f"{AMBIENT_C:g}", (corner, tire)
        assert tire["speed (m/s)"] == f"{SPEED:g}", (corner, tire)
        inputs = _values(_statuses(run, corner)[f"/{corner}/suspension_node: inputs"])
        assert int(inputs["ambient/temperature received"]) >= 1
        assert int(inputs["vehicle/speed received"]) >= 1


def test_diagnostics_tell_the_corners_apart(run):
    ids = {st.hardware_id for arr in run.diagnostics for st in arr.status}
    assert ids == {f"/{c}/suspension_node" for c in CORNERS}
    for corner in CORNERS:
        assert set(_statuses(run, corner)) == {f"/{corner}/suspension_node: {p}" for p in PARTS}
    # the idle corners say why they are idle; the driven ones do not say so
    idle = _statuses(run, "rear_left")["/rear_left/suspension_node: inputs"]
    assert "no wheel/force yet" in idle.message
    driven = _statuses(run, "front_left")["/front_left/suspension_node: inputs"]
    assert "no wheel/force yet" not in driven.message


def test_the_outputs_are_the_models_answer_to_each_corners_own_inputs(run):
    for corner in ("front_left", "rear_right"):
        recorded, expected = _model_x1_from_bag(run.record_dir / corner, corner)
        assert len(recorded) == len(expected) == len(run.x1[corner])
        assert max(abs(a - b) for a, b in zip(recorded, expected, strict=True)) <= 1e-9
        assert recorded == run.x1[corner]


def test_each_corner_records_its_own_bag(run):
    from tire_start_ros.bags.reader import BagReader

    for corner in CORNERS:
        r = BagReader(run.record_dir / corner)
        assert r.warnings == [], r.warnings  # finalised
        topics = r.topics()
        assert topics[f"/{corner}/wheel/force"][1] == len(run.x1[corner])
        assert topics[f"/{corner}/suspension/x1"][1] == len(run.x1[corner])
        assert topics["/ambient/temperature"][1] >= 1  # the shared topic, under its own name
        assert topics["/vehicle/speed"][1] >= 1
        others = [f"/{c}/" for c in CORNERS if c != corner]
        assert not any(t.startswith(o) for t in topics for o in others)
        # the per-corner section of vehicle.yaml reached the node: its frame_id
        if topics[f"/{corner}/suspension/tire_wrench"][1]:
            frame = next(iter(r.messages([f"/{corner}/suspension/tire_wrench"]))).message.header.frame_id
            assert frame == f"{corner}_wheel"


def test_replay_of_a_corners_bag_in_its_namespace_writes_what_the_node_recorded(run, tmp_path):
    """``replay --namespace``: the output bag's topics are the node's (found from outside: the
    outputs were written at the top, /suspension/x1 instead of /front_left/suspension/x1), and its
    x1 the node's sample for sample."""
    from tire_start_ros.bags.reader import BagReader
    from tire_start_ros.config.settings import settings_from_values
    from tire_start_ros.runtime.replay import replay

    corner = "front_left"
    node_bag = BagReader(run.record_dir / corner)
    settings = settings_from_values(load_params_file(f"vehicle:/{corner}/suspension_node"))
    replay(run.record_dir / corner, settings, tmp_path / "out", namespace=f"/{corner}")
    out = BagReader(tmp_path / "out")
    counted = {t: n for t, (_, n) in node_bag.topics().items() if n and t != "/diagnostics"}  # the node's own
    assert {t: n for t, (_, n) in out.topics().items() if n} == counted
    x1 = f"/{corner}/suspension/x1"
    assert [m.message.data for m in out.messages([x1])] == [m.message.data for m in node_bag.messages([x1])]


def test_monitor_namespace_shows_that_corner_only(run):
    text = run.monitor_front_left
    print(text)
    lines = text.splitlines()
    assert lines[0].startswith("tire-start monitor: /front_left")
    x1_line = next(line for line in lines if line.startswith("x1 wheel"))
    shown = float(x1_line.split()[3])
    assert any(abs(v - shown) <= 1e-5 * abs(v) for v in run.x1["front_left"]), x1_line
    assert "rate /front_left/wheel/force" in text and "rate /front_left/suspension/x1" in text
    # the shared input, found where the corner really subscribes it (the remap), and received
    assert "rate /ambient/temperature" in text and "/front_left/ambient" not in text
    assert "nothing received" not in text.lower()
    # the sparkline of a moving wheel: its scale, with units, not flat
    spark = next(line for line in lines if line.startswith("x1 ") and "span" in line)
    assert " m, span " in spark and "flat" not in spark
    before, after = spark.split(" .. ")
    lo, hi = float(before.split()[-1]), float(after.split()[0])
    fl_lo, fl_hi = min(run.x1["front_left"]), max(run.x1["front_left"])
    slack = 1e-5 * (fl_hi - fl_lo)  # printed to 6 significant digits
    assert lo < hi and fl_lo - slack <= lo and hi <= fl_hi + slack
    # /diagnostics: this corner's four statuses, none of the other corners'
    diag = [line for line in lines if "/suspension_node: " in line and not line.startswith("rate")]
    assert sorted(d.split()[1] for d in diag) == sorted(["/front_left/suspension_node:"] * 4), diag
    for other in ("front_right", "rear_left", "rear_right"):
        assert f"/{other}/" not in text
    assert "NOTHING RECEIVED" not in text


def test_monitor_json_of_another_corner(run):
    doc = run.monitor_rear_right  # --namespace rear_right (no slash): the same as /rear_right
    assert doc["namespace"] == "/rear_right"
    assert doc["topics"]["suspension/x1"] == "/rear_right/suspension/x1"
    assert any(doc["values"]["x1"] == v for v in run.x1["rear_right"])
    assert not any(doc["values"]["x1"] == v for v in run.x1["front_left"])
    scale = doc["sparkline_scale"]["x1"]
    assert not scale["flat"] and scale["span"] > 1e-6 and scale["unit"] == "m"
    rr = run.x1["rear_right"]
    assert min(rr) <= scale["min"] < scale["max"] <= max(rr)
    assert len(set(doc["sparkline"]["x1"])) > 1 and len(doc["sparkline"]["x1"]) > 10
    assert doc["received"]["wheel/force"] > 0.9 * N_FORCES
    assert doc["topics"]["ambient/temperature"] == "/ambient/temperature"
    assert doc["received"]["ambient/temperature"] >= 1 and doc["never_received"] == []
    assert {d["node"] for d in doc["diagnostics"]} == {"/rear_right/suspension_node"}
    assert doc["diagnostics_from_other_namespaces"] == sorted(
        f"/{c}/suspension_node" for c in CORNERS if c != "rear_right")


def test_record_cli_records_one_corner(run):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from tire_start_ros.bags.reader import BagReader

    counts = run.record_json["counts"]
    print(f"tire-start record: {counts}")
    assert run.record_json["never_seen"] == []
    fl = run.x1["front_left"]
    # the inputs: this process saw the recorder matched before sending, so every sample is there
    assert counts["/front_left/wheel/force"] == N_FORCES
    assert counts["/ambient/temperature"] >= 1
    r = BagReader(run.record_bag)
    assert r.warnings == []
    x1 = [m.message.data for m in r.messages(["/front_left/suspension/x1"])]
    assert counts["/front_left/suspension/x1"] == len(x1)
    # the node's outputs: the node's publisher may match the recorder a little after the graph
    # shows it (no way to wait for that from here), so the first samples can be missing; after
    # that, every one, in order
    assert len(x1) >= 0.5 * len(fl) and x1 == fl[len(fl) - len(x1):]
    rr = [m.message.data for m in r.messages(["/rear_right/suspension/x1"])]
    assert len(rr) >= 0.5 * len(run.x1["rear_right"]) and rr == run.x1["rear_right"][-len(rr):]
    frames = {m.message.header.frame_id for m in r.messages(["/front_left/suspension/tire_wrench"])}
    assert frames == {"front_left_wheel"}
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(run.record_bag) as rb:
        conns = [cn for cn in rb.connections if cn.topic == "/front_left/suspension/x1"]
        values = [ts.deserialize_cdr(raw, cn.msgtype).data for cn, _, raw in rb.messages(connections=conns)]
    assert values == x1
    assert math.isfinite(sum(values))

