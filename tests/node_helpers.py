"""Helpers of the suspension_node tests: an in-process harness and the `ros2 run` lookup.

In process: the node and a test node spin in one SingleThreadedExecutor; the test publishes with
reliable QoS (the node's ``input_qos`` is set to ``reliable`` with a deep history, so no sample is
lost) and collects every output. Waits are event-driven with timeouts, never fixed sleeps.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]

LOOKUP = (
    "import os\n"
    "from ament_index_python.packages import get_package_prefix\n"
    "print(os.path.join(get_package_prefix('tire_start_ros'), 'lib', 'tire_start_ros'))\n"
)


def ros2_run_executable(name: str = "suspension_node", prefix: str | None = None) -> Path:
    """What `ros2 run tire_start_ros NAME` starts: get_package_prefix, then lib/tire_start_ros/NAME."""
    env = {**os.environ, "AMENT_PREFIX_PATH": prefix or sys.prefix}
    out = subprocess.run([sys.executable, "-c", LOOKUP], env=env, capture_output=True, text=True,
                         check=True, cwd="/")
    exe = Path(out.stdout.strip()) / name
    assert exe.is_file() and os.access(exe, os.X_OK), f"{exe} is not an executable (make venv?)"
    return exe


def stamp_of(msg: Any) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def set_stamp(msg: Any, stamp_ns: int) -> Any:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return msg


def wait_for(cond, spin, timeout: float = 10.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        spin()


def diag_values(array_msg: Any, suffix: str) -> tuple[Any, dict[str, str]]:
    """(status, {key: value}) of the status whose name ends with ``suffix``."""
    for s in array_msg.status:
        if s.name.endswith(suffix):
            return s, {kv.key: kv.value for kv in s.values}
    raise KeyError(suffix)


class Harness:
    """SuspensionNode + a test node in one executor, both in a namespace of their own.

    The namespace keeps every other node of the test session's DDS domain out: a `ros2 run` node of
    another test still shutting down, or any node on wheel/force, would otherwise feed this one, and
    its /diagnostics (an absolute topic) would be read as this node's (seen once under load: a sim-time
    test read "clock: ros"). /diagnostics is therefore kept only for this node's own status names."""

    _count = itertools.count()

    def __init__(self, overrides: dict[str, Any] | None = None, sim_time: bool = False) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import FluidPressure, JointState, Temperature
        from std_msgs.msg import Float64

        from tire_start_ros.node.suspension_node import SuspensionNode

        # tire_state_rate 0: the tire topics with every sample, so tests can compare per sample
        values = {"input_qos": "reliable", "input_depth": 5000, "output_depth": 5000,
                  "diagnostics_period": 0.2, "tire_state_rate": 0.0, **(overrides or {})}
        params = [Parameter(k, value=v) for k, v in values.items()]
        if sim_time:
            params.append(Parameter("use_sim_time", value=True))
        namespace = f"/harness_{os.getpid()}_{next(Harness._count)}"
        self.node = SuspensionNode(parameter_overrides=params, namespace=namespace)
        import rclpy

        self.test = rclpy.create_node(f"node_test_{os.getpid()}_{id(self)}", namespace=namespace)
        own = self.node.get_fully_qualified_name() + ":"
        qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        t = self.test
        self.pub = {
            "wheel/force": t.create_publisher(WrenchStamped, "wheel/force", qos),
            "ambient/temperature": t.create_publisher(Temperature, "ambient/temperature", qos),
            "vehicle/speed": t.create_publisher(Float64, "vehicle/speed", qos),
            "road/height": t.create_publisher(Float64, "road/height", qos),
            "suspension/actuator_force": t.create_publisher(Float64, "suspension/actuator_force", qos),
        }
        self.clock_pub = t.create_publisher(Clock, "/clock", 10)
        self.got: dict[str, list] = {}
        types = {"suspension/x1": Float64, "suspension/x2": Float64, "suspension/tire_wrench": WrenchStamped,
                 "suspension/strut_wrench": WrenchStamped, "tire/temperature": Temperature,
                 "tire/pressure": FluidPressure, "tire/stiffness": Float64, "tire/damping": Float64,
                 "suspension/state": JointState}
        self.subs = []
        for topic, cls in types.items():
            self.got[topic] = []
            self.subs.append(t.create_subscription(cls, topic, self.got[topic].append, qos))
        self.got["diagnostics"] = []

        def diagnostics(msg: DiagnosticArray) -> None:
            if msg.status and all(st.name.startswith(own) for st in msg.status):
                self.got["diagnostics"].append(msg)

        self.subs.append(t.create_subscription(DiagnosticArray, "/diagnostics", diagnostics, 100))
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.executor.add_node(t)
        self.wait(lambda: all(p.get_subscription_count() > 0 for p in self.pub.values())
                  and all(s.get_publisher_count() > 0 for s in self.subs), what="discovery")

    def spin(self) -> None:
        self.executor.spin_once(timeout_sec=0.01)

    def wait(self, cond, timeout: float = 10.0, what: str = "condition") -> None:
        wait_for(cond, self.spin, timeout, what)

    # -- inputs ------------------------------------------------------------------------------
    def force(self, stamp_ns: int, value: float) -> None:
        from geometry_msgs.msg import WrenchStamped

        msg = set_stamp(WrenchStamped(), stamp_ns)
        msg.wrench.force.z = float(value)
        self.pub["wheel/force"].publish(msg)

    def temperature(self, celsius: float, stamp_ns: int = 0) -> None:
        from sensor_msgs.msg import Temperature

        msg = set_stamp(Temperature(), stamp_ns)
        msg.temperature = float(celsius)
        self.pub["ambient/temperature"].publish(msg)

    def value(self, topic: str, value: float) -> None:
        from std_msgs.msg import Float64

        self.pub[topic].publish(Float64(data=float(value)))

    def clock(self, stamp_ns: int) -> None:
        from rosgraph_msgs.msg import Clock

        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self.clock_pub.publish(msg)

    def forces(self, samples: list[tuple[int, float]]) -> None:
        """Publish samples and wait until the node has received all of them and published."""
        target = self.node.received["wheel/force"] + len(samples)
        for stamp, value in samples:
            self.force(stamp, value)
        self.wait(lambda: self.node.received["wheel/force"] >= target, what="the node to take the forces")

    def settle_outputs(self, n: int, topic: str = "suspension/x1") -> None:
        self.wait(lambda: len(self.got[topic]) >= n, what=f"{n} messages on {topic}")

    def next_diagnostics(self) -> Any:
        n = len(self.got["diagnostics"])
        self.wait(lambda: len(self.got["diagnostics"]) > n, timeout=5.0, what="/diagnostics")
        return self.got["diagnostics"][-1]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.close()
        self.node.destroy_node()
        self.test.destroy_node()


class NodeProcess:
    """suspension_node as a process, started as `ros2 run` does, with the adverse preset."""

    def __init__(self, tmp: Path, *params: str, preexec_fn: Any = None) -> None:
        exe = ros2_run_executable("suspension_node")
        self.log = tmp / "node.log"
        args = [str(exe), "--ros-args", "--params-file", str(REPO / "msg_config" / "adverse.yaml"),
                "-p", "diagnostics_period:=0.5"]
        for p in params:
            args += ["-p", p]
        with open(self.log, "wb") as fh:
            # cwd outside the checkout: the installed copy runs, as with ros2 run
            self.proc = subprocess.Popen(args, env=dict(os.environ), cwd=tmp, stdout=fh,
                                         stderr=subprocess.STDOUT, preexec_fn=preexec_fn)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"node did not exit on signal {sig}:\n{self.log.read_text()}") from None

    def text(self) -> str:
        return self.log.read_text(errors="replace")


def all_finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


def dumps(obj: Any) -> str:
    return json.dumps(obj, indent=1, default=str)


# --- the real `ros2` command line (ros2cli Jazzy from ../shared/tools/ros2cli) -----------------------

ROS2CLI_SOURCE = REPO.parent / "shared" / "tools" / "ros2cli"
ROS2CLI_MODULES = ("ros2cli", "ros2pkg", "ros2run", "ros2topic", "ros2node", "ros2param", "rosidl_runtime_py")


def ros2cli_installed(prefix: str | None = None) -> bool:
    """`ros2` and its verbs are in the venv (a half-finished install counts as missing)."""
    bin_dir = Path(prefix or sys.prefix) / "bin"
    if not (bin_dir / "ros2").is_file():
        return False
    probe = "import importlib.util as u, sys; sys.exit(any(u.find_spec(m) is None for m in sys.argv[1:]))"
    python = bin_dir / "python"
    return subprocess.run([str(python), "-c", probe, *ROS2CLI_MODULES], capture_output=True).returncode == 0


def ensure_ros2cli(prefix: str | None = None) -> tuple[Path | None, str]:
    """(path of `ros2`, what was done), installing ros2cli into the venv with
    ../shared/tools/ros2cli/install.sh when it is missing; (None, why) when it cannot be had.

    A file lock keeps two test sessions from running pip in the same venv at once.
    """
    import fcntl

    prefix = prefix or sys.prefix
    ros2 = Path(prefix) / "bin" / "ros2"
    if ros2cli_installed(prefix):
        return ros2, "already installed"
    installer = ROS2CLI_SOURCE / "install.sh"
    if not installer.is_file():
        return None, (f"{ROS2CLI_SOURCE} not found (the real ros2 CLI is installed from there: "
                      "install.sh and the ros2cli Jazzy source archives)")
    with open(Path(prefix) / ".ros2cli.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if ros2cli_installed(prefix):
            return ros2, "installed by another session"
        t0 = time.monotonic()
        out = subprocess.run(["bash", str(installer), prefix], capture_output=True, text=True)
        if out.returncode != 0 or not ros2cli_installed(prefix):
            raise AssertionError(f"{installer} {prefix} failed ({out.returncode}):\n"
                                 f"{out.stdout}\n{out.stderr}")
        return ros2, f"installed in {time.monotonic() - t0:.0f} s"


def ros2cli_env(prefix: str | None = None) -> dict[str, str]:
    """The environment of a shell where `ros2 run tire_start_ros ...` works: AMENT_PREFIX_PATH and
    PATH point at the venv (ROS_DOMAIN_ID and the discovery range come from tests/conftest.py)."""
    prefix = prefix or sys.prefix
    return {**os.environ, "AMENT_PREFIX_PATH": prefix,
            "PATH": f"{Path(prefix) / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}",
            "PYTHONUNBUFFERED": "1"}


def child_pids(pid: int) -> list[int]:
    """The direct children of a process (Linux /proc): the node under `ros2 run`."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def fed_like_the_node(bag: Path, values: dict) -> list:
    """The test oracle of a replay: RealtimeSuspension fed a bag's inputs in arrival (log) order,
    as the live node takes them, a zero wheel-force stamp replaced by the node clock at arrival (the
    log time); the outputs of the accepted samples."""
    from tire_start_ros.bags.reader import BagReader
    from tire_start_ros.runtime.realtime import RealtimeSuspension

    model = RealtimeSuspension.from_values(values)
    out = []
    for m in BagReader(bag).messages():
        topic = m.topic.strip("/")
        if topic == "ambient/temperature":
            model.on_ambient_temperature(m.message.temperature)
        elif topic == "vehicle/speed":
            model.on_speed(m.message.data)
        elif topic == "road/height":
            model.on_road_height(m.message.data)
        elif topic == "wheel/force":
            stamp = m.message.header.stamp.sec * 10**9 + m.message.header.stamp.nanosec
            sample = model.on_force(stamp or m.log_time_ns, m.message.wrench.force.z)
            if sample is not None:
                out.append(sample)
    return out
