"""suspension_node across processes: started through the `ros2 run` lookup (get_package_prefix, then
lib/tire_start_ros/suspension_node) with the adverse preset, talked to from this process:
SetParameters refusals and a run-time preset switch, `tire-start monitor`, and SIGINT / SIGTERM
leaving a finalised bag that BagReader and rosbags read (with the same numbers as the model)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from node_helpers import REPO, NodeProcess, ros2_run_executable, set_stamp, wait_for  # noqa: E402

from tire_start_ros.config.params_file import load_params_file  # noqa: E402
from tire_start_ros.config.settings import settings_from_values  # noqa: E402
from tire_start_ros.runtime.realtime import RealtimeSuspension  # noqa: E402

MS = 1_000_000
T0 = 1_000_000_000


pytestmark = pytest.mark.usefixtures("ros_context")


class Client:
    """The test's side: input publishers, output subscriptions, parameter service clients."""

    def __init__(self) -> None:
        from geometry_msgs.msg import WrenchStamped
        from rcl_interfaces.srv import DescribeParameters, SetParameters
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Temperature
        from std_msgs.msg import Float64

        self.node = rclpy.create_node(f"node_process_test_{os.getpid()}_{id(self)}")
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.force_pub = self.node.create_publisher(WrenchStamped, "wheel/force", qos)
        self.temp_pub = self.node.create_publisher(Temperature, "ambient/temperature", qos)
        self.x1: list[float] = []
        self.c1: list[float] = []
        self.subs = [self.node.create_subscription(Float64, "suspension/x1", lambda m: self.x1.append(m.data),
                                                   qos),
                     self.node.create_subscription(Float64, "tire/stiffness",
                                                   lambda m: self.c1.append(m.data), qos)]
        from diagnostic_msgs.msg import DiagnosticArray

        self.diagnostics: list = []
        self.subs.append(self.node.create_subscription(DiagnosticArray, "/diagnostics",
                                                       self.diagnostics.append, 10))
        self.set_client = self.node.create_client(SetParameters, "/suspension_node/set_parameters")
        self.describe_client = self.node.create_client(DescribeParameters,
                                                       "/suspension_node/describe_parameters")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.sent = 0

    def spin(self) -> None:
        self.executor.spin_once(timeout_sec=0.01)

    def wait(self, cond, timeout: float = 30.0, what: str = "") -> None:
        wait_for(cond, self.spin, timeout, what)

    def connect(self, proc: NodeProcess) -> None:
        def up() -> bool:
            if proc.proc.poll() is not None:
                raise AssertionError(f"node exited:\n{proc.text()}")
            return (self.force_pub.get_subscription_count() > 0 and self.temp_pub.get_subscription_count() > 0
                    and all(s.get_publisher_count() > 0 for s in self.subs))
        self.wait(up, 30.0, "the node to come up")
        assert self.set_client.wait_for_service(timeout_sec=10.0)

    def temperature(self, celsius: float) -> None:
        from sensor_msgs.msg import Temperature

        self.temp_pub.publish(Temperature(temperature=celsius))

    def wait_ambient(self, celsius: float) -> None:
        """Until /diagnostics says the node holds this ambient temperature."""
        def seen() -> bool:
            for arr in self.diagnostics[-2:]:
                for st in arr.status:
                    for kv in st.values:
                        if kv.key == "ambient (degC)" and kv.value == f"{celsius:g}":
                            return True
            return False
        self.wait(seen, 10.0, "the ambient temperature in /diagnostics")

    def forces(self, n: int, value: float = 1000.0, period_s: float = 0.002) -> None:
        """n samples with stamps on a 1 ms grid, paced at period_s of wall time."""
        from geometry_msgs.msg import WrenchStamped

        next_t = time.monotonic()
        for _ in range(n):
            msg = set_stamp(WrenchStamped(), T0 + self.sent * MS)
            msg.wrench.force.z = value
            self.force_pub.publish(msg)
            self.sent += 1
            next_t += period_s
            while time.monotonic() < next_t:
                self.executor.spin_once(timeout_sec=max(0.0, next_t - time.monotonic()))

    def call(self, client, request, timeout: float = 10.0):
        future = client.call_async(request)
        self.wait(future.done, timeout, "a service response")
        return future.result()

    def set_parameters(self, **values):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
        return self.call(self.set_client, req).results

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def _start(tmp_path: Path, *params: str) -> tuple[NodeProcess, Client]:
    proc = NodeProcess(tmp_path, *params)
    client = Client()
    try:
        client.connect(proc)
    except BaseException:
        proc.stop(signal.SIGKILL)
        client.close()
        raise
    return proc, client


def test_set_parameters_service_refuses_and_switches_preset_keeping_the_state(tmp_path):
    proc, c = _start(tmp_path, "input_qos:=reliable", "tire_state_rate:=0.0")  # c1 with every sample
    try:
        c.temperature(-30.0)
        c.wait_ambient(-30.0)
        c.forces(300)  # 1 kN for 0.3 s of stamp time
        c.wait(lambda: len(c.x1) >= 300, what="300 outputs")
        # impossible values: refused, with a reason that names the parameter
        for name, value in (("tire_stiffness", -5.0), ("wheel_mass", 0.0), ("soak_hours", "long"),
                            ("input_qos", "fast")):
            (result,) = c.set_parameters(**{name: value})
            assert not result.successful, name
            assert name in result.reason, result.reason
        (result,) = c.set_parameters(record="/tmp/nowhere")
        assert not result.successful and "read-only" in result.reason
        # descriptors carry unit and range
        from rcl_interfaces.srv import DescribeParameters

        desc = c.call(c.describe_client, DescribeParameters.Request(names=["tire_stiffness"])).descriptors[0]
        assert "N/m" in desc.description and desc.floating_point_range[0].from_value == 0.0
        # a valid run-time change: the normal preset's c1, k1 with constant coefficients
        normal = load_params_file("normal")
        change = {"tire_stiffness": normal["tire_stiffness"], "tire_damping": normal["tire_damping"],
                  "warmup": False}
        results = c.set_parameters(**change)
        assert all(r.successful for r in results), [r.reason for r in results]
        c.forces(100)
        c.wait(lambda: len(c.c1) >= c.sent and len(c.x1) >= c.sent, what="all outputs")
        assert len(c.x1) == len(c.c1) == c.sent == 400
        assert c.c1[0] == pytest.approx(1.7e6, rel=1e-3)
        assert c.c1[300:] == [normal["tire_stiffness"]] * 100
        # the state was kept: the model fed the same samples, changed at the same sample, agrees
        adverse = load_params_file("adverse")
        model = RealtimeSuspension.from_values(adverse)
        model.on_ambient_temperature(-30.0)
        expected = [model.on_force(T0 + k * MS, 1000.0).x1 for k in range(300)]
        model.configure(*settings_from_values({**adverse, **change}).model)
        expected += [model.on_force(T0 + k * MS, 1000.0).x1 for k in range(300, 400)]
        assert max(abs(a - b) for a, b in zip(c.x1, expected, strict=True)) <= 1e-9
        reset = RealtimeSuspension.from_values({**adverse, **change})  # what losing the state would give
        assert abs(c.x1[300] - reset.on_force(T0 + 300 * MS, 1000.0).x1) > 1e-5
        assert all(math.isfinite(v) for v in c.x1)
    finally:
        c.close()
        assert proc.stop() == 0, proc.text()


def _bag_check(bag: Path, n_forces: int | None) -> None:
    from tire_start_ros.bags.reader import BagReader

    r = BagReader(bag)
    assert r.warnings == [], r.warnings  # finalised: summary and metadata.yaml agree
    topics = r.topics()
    for t in ("/wheel/force", "/ambient/temperature", "/vehicle/speed", "/road/height",
              "/suspension/actuator_force", "/suspension/x1", "/suspension/x2", "/suspension/tire_wrench",
              "/suspension/strut_wrench", "/tire/temperature", "/tire/pressure", "/tire/stiffness",
              "/tire/damping", "/suspension/state", "/diagnostics"):
        assert t in topics, t
    assert topics["/suspension/state"] == ("sensor_msgs/msg/JointState", topics["/suspension/x1"][1])
    # an input's QoS is what its publisher offered (the Client's: reliable), as rosbag2 stores it
    # from the graph (history and depth are not discovered: unknown, 0), whatever the node
    # subscribed with (found from outside: the node's best effort, depth 1000, was stored)
    for t in ("/wheel/force", "/ambient/temperature"):
        (offered,) = r.offered_qos(t)
        assert (offered["reliability"], offered["history"]) == ("reliable", "unknown"), (t, offered)
    assert r.offered_qos("/vehicle/speed"), "never published: listed with the node's own QoS"
    if n_forces is None:  # best-effort inputs: what the node received
        n_forces = topics["/wheel/force"][1]
    assert topics["/wheel/force"] == ("geometry_msgs/msg/WrenchStamped", n_forces)
    assert topics["/suspension/x1"][1] == n_forces
    assert topics["/diagnostics"][1] >= 1
    # the recorded outputs are the model's answer to the recorded inputs, to 1e-9
    model = RealtimeSuspension.from_values(load_params_file("adverse"))
    x1_bag = [m.message.data for m in r.messages(["/suspension/x1"])]
    x1_model = []
    for m in r.messages(["/wheel/force", "/ambient/temperature"]):
        if m.topic == "/ambient/temperature":
            model.on_ambient_temperature(m.message.temperature)
        else:
            stamp = m.message.header.stamp.sec * 10**9 + m.message.header.stamp.nanosec
            x1_model.append(model.on_force(stamp, m.message.wrench.force.z).x1)
    assert len(x1_bag) == len(x1_model) == n_forces
    assert max(abs(a - b) for a, b in zip(x1_bag, x1_model, strict=True)) <= 1e-9
    # an independent reader agrees
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as rb:
        conns = [cn for cn in rb.connections if cn.topic == "/suspension/x1"]
        values = [ts.deserialize_cdr(raw, cn.msgtype).data for cn, _, raw in rb.messages(connections=conns)]
    assert values == x1_bag


def _quiet(c: Client, quiet_s: float = 0.5) -> None:
    last, since = -1, time.monotonic()
    while time.monotonic() - since < quiet_s:
        c.spin()
        if len(c.x1) != last:
            last, since = len(c.x1), time.monotonic()


def test_sigint_leaves_a_readable_bag_and_monitor_shows_the_node(tmp_path):
    bag = tmp_path / "run_bag"
    proc, c = _start(tmp_path, f"record:={bag}")
    try:
        c.temperature(-30.0)
        c.forces(5, period_s=0.05)  # the temperature is in before the main stream
        # 6 s: under load (a CI run beside other jobs) discovery alone took over 4 s once
        monitor = subprocess.Popen([sys.executable, "-m", "tire_start_ros.cli.main", "monitor",
                                    "--duration", "6", "--json"], env=dict(os.environ), cwd=tmp_path,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        t_end = time.monotonic() + 6.5
        while time.monotonic() < t_end:
            c.forces(50)
            if int(time.monotonic() * 10) % 5 == 0:
                c.temperature(-30.0)
        out, err = monitor.communicate(timeout=20)
        assert monitor.returncode == 0, err
        doc = json.loads(out)
        assert doc["values"]["c1"] == pytest.approx(1.7e6, rel=1e-2)
        assert math.isfinite(doc["values"]["x1"]) and doc["values"]["x1"] != 0.0
        assert doc["rates_hz"]["suspension/x1"] > 50
        assert doc["rates_hz"]["wheel/force"] > 50
        assert len(doc["sparkline"]["x1"]) > 10
        _quiet(c)  # best effort: wait until the outputs stop coming, then count what the node got
        print(f"sensor-data inputs: {len(c.x1)} outputs for {c.sent} samples sent")
        assert len(c.x1) > 0.5 * c.sent
    finally:
        c.close()
        code = proc.stop(signal.SIGINT)
    assert code == 0, proc.text()
    assert "finalised" in proc.text()
    assert (bag / "metadata.yaml").is_file()
    _bag_check(bag, None)  # default sensor-data (best effort) inputs: count what the node got


def test_sigterm_finalises_the_bag_too(tmp_path):
    bag = tmp_path / "term_bag"
    proc, c = _start(tmp_path, f"record:={bag}", "input_qos:=reliable")
    try:
        c.temperature(-30.0)
        c.forces(5, period_s=0.05)
        c.forces(200)
        c.wait(lambda: len(c.x1) >= c.sent, what="all x1")
    finally:
        c.close()
        code = proc.stop(signal.SIGTERM)
    assert code == 0, proc.text()
    _bag_check(bag, c.sent)


def test_disk_full_while_recording_keeps_the_node_up_and_says_so(tmp_path):
    """A file-size limit (RLIMIT_FSIZE, as a full disk) hit by the node's bag: /diagnostics says
    ERROR with the reason, the node keeps publishing, and the chunks written before read back."""
    import resource

    from tire_start_ros.bags.reader import BagReader

    limit = 200_000

    def preexec() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # write() fails with EFBIG instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    bag = tmp_path / "full_bag"
    proc = NodeProcess(tmp_path, f"record:={bag}", "input_qos:=reliable", preexec_fn=preexec)
    c = Client()
    try:
        c.connect(proc)
        c.temperature(-30.0)
        c.wait_ambient(-30.0)

        def timing_error() -> bool:
            for arr in c.diagnostics[-3:]:
                for st in arr.status:
                    if st.name.endswith(": timing") and st.level == b"\x02":
                        return True
            return False
        deadline = time.monotonic() + 60
        while not timing_error():
            assert time.monotonic() < deadline, (
                f"no recording error reported in {len(c.diagnostics)} /diagnostics: "
                + str([(st.level, st.message) for arr in c.diagnostics[-2:] for st in arr.status]))
            c.forces(200, period_s=0.002)  # 500 Hz: the test client keeps up with x1 and diagnostics
        status = next(st for arr in c.diagnostics[-3:] for st in arr.status
                      if st.name.endswith(": timing") and st.level == b"\x02")
        assert "recording failed" in status.message, status.message
        before = len(c.x1)
        c.forces(200, period_s=0.002)
        c.wait(lambda: len(c.x1) >= before + 200, what="outputs after the recording failed")
        assert proc.proc.poll() is None
    finally:
        c.close()
        code = proc.stop(signal.SIGINT)
    assert code == 0, proc.text()
    assert "Traceback" not in proc.text()
    r = BagReader(bag)
    assert r.recovered and r.warnings  # no summary could be written: recovered chunk by chunk
    force_topic = next(k for k in r.topics() if k.endswith("wheel/force"))
    assert r.topics()[force_topic][1] > 500, r.topics()
    stamps = [m.log_time_ns for m in r.raw_messages([force_topic])]
    assert stamps == sorted(stamps)


@pytest.mark.parametrize(("value", "reason"), [
    ("tire_stiffness:=-1.0", "tire_stiffness: must be > 0 N/m, got -1.0"),
    ("soak_hours:=long", "soak_hours: expected a number (h), got 'long'"),
])
def test_impossible_start_up_parameter_exits_with_a_reason(tmp_path, value, reason):
    exe = ros2_run_executable("suspension_node")
    out = subprocess.run([str(exe), "--ros-args", "-p", value], env=dict(os.environ),
                         cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    # the reason alone, which names the parameter (rclpy's wrapper said "Invalid parameter value
    # (-1.0) for parameter. Reason: tire_stiffness: ...: tire_stiffness", and for a wrong type
    # "Trying to set parameter 'soak_hours' to 'long' of type 'STRING', ...": found from outside)
    assert f"suspension_node: error: {reason}\n" in out.stderr, out.stderr
    assert "Invalid parameter value" not in out.stderr and "Trying to set" not in out.stderr


@pytest.mark.parametrize(("args", "reason"), [
    (("--params-file", "missing.yaml"), "Couldn't parse params file: '--params-file missing.yaml'. "
                                        "Error: Error opening YAML file"),
    (("--params-file", "broken.yaml"), "Couldn't parse params file: '--params-file broken.yaml'. "
                                       "Error: Error parsing a event near line 3"),
    (("-r", "wheel/force"), "Couldn't parse remap rule: '-r wheel/force'."),
])
def test_an_unreadable_command_line_exits_with_rcls_reason_in_one_line(tmp_path, args, reason):
    """Found from outside: a missing or malformed params file, or a remap rule without its target,
    made rclpy.init raise, and the node printed a 15-line traceback and exited 1."""
    (tmp_path / "broken.yaml").write_text("suspension_node:\n  ros__parameters:\n    tire_stiffness: [1,\n")
    exe = ros2_run_executable("suspension_node")
    out = subprocess.run([str(exe), "--ros-args", *args], env=dict(os.environ), cwd=tmp_path,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    line = next(ln for ln in out.stderr.splitlines() if ln.startswith("suspension_node: error: "))
    assert reason in line and "/project/src" not in line, out.stderr


def _start_up_log(tmp_path, ros_args: list[str]) -> str:
    """What the installed node logs from its start with ``--ros-args ros_args`` to its ready line
    (then SIGINT)."""
    exe = ros2_run_executable("suspension_node")
    log = tmp_path / "node.log"
    with open(log, "wb") as fh:
        proc = subprocess.Popen([str(exe), "--ros-args", *ros_args], env=dict(os.environ), cwd=tmp_path,
                                stdout=fh, stderr=subprocess.STDOUT)
    try:
        wait_for(lambda: "ready:" in log.read_text(errors="replace") or proc.poll() is not None,
                 lambda: time.sleep(0.1), timeout=60.0, what="the node's ready line")
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return log.read_text(errors="replace")


def test_a_preset_that_does_not_apply_in_a_namespace_is_said_at_start_up(tmp_path):
    """Found from outside (session 25): ``-r __ns:=/rl --params-file adverse.yaml`` started the
    corner on its defaults without a word (the preset's key ``suspension_node`` is /suspension_node
    only; rcl's rule). The node now says so; the defaults stay (rcl applied nothing)."""
    preset = REPO / "msg_config" / "adverse.yaml"
    text = _start_up_log(tmp_path, ["-r", "__ns:=/rl", "--params-file", str(preset)])
    assert (f"--params-file {preset}: no section of it applies to this node /rl/suspension_node "
            "(its sections: suspension_node;") in text, text
    assert "key the section '/**' or '/rl/suspension_node'" in text and "k1=10 N*s/m" in text, text


def test_a_misspelt_name_in_a_parameter_file_is_named_at_start_up(tmp_path):
    """Found from outside: the node started on its default k1 when the file said `tire_dampning`."""
    typo = tmp_path / "typo.yaml"
    preset = (REPO / "msg_config" / "adverse.yaml").read_text()
    typo.write_text(preset.replace("tire_damping:", "tire_dampning:"))
    text = _start_up_log(tmp_path, ["--params-file", str(typo)])
    assert "ignored start-up parameter(s) this node does not have: tire_dampning" in text, text
    assert "k1=10 N*s/m" in text  # the default: the misspelt value really did not arrive
