"""suspension_node under the real `ros2` command line (issue 11, items 2, 3, 4, 6, 7).

ros2cli Jazzy is installed into the venv from ../shared/tools/ros2cli when it is missing (a session
fixture; the tests skip with a message naming that directory where it is absent). One node per
module, started with the README's own `ros2 run` command and fed wheel forces at RATE_HZ from this
process; every `ros2` command runs as its own process, and the tests read what it prints.
Commands that take `--no-daemon` get it, so no ros2 daemon outlives the tests.
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from node_helpers import REPO, child_pids, ensure_ros2cli, ros2cli_env, stamp_of, wait_for  # noqa: E402

from tire_start_ros.bags.topics import INPUT_TOPICS, OUTPUT_TOPICS  # noqa: E402
from tire_start_ros.config.params_file import load_params_file  # noqa: E402
from tire_start_ros.config.schema import all_specs  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros_context")

RATE_HZ = 200
PERIOD_NS = 1_000_000_000 // RATE_HZ
NODE = "/suspension_node"
OUTPUT_DEPTH = all_specs()["output_depth"].default  # keep-last history of each output publisher
# README "Running it", as written, plus a second parameter file and -p values (integers for doubles)
RUN = ("exec ros2 run tire_start_ros suspension_node --ros-args \\\n"
       "    --params-file $(ros2 pkg prefix tire_start_ros)/share/tire_start_ros/msg_config/adverse.yaml")
EXTRA_ARGS = "-p max_lag:=1 -p input_qos:=reliable -p diagnostics_period:=0.5"
# `ros2 param ...`: no daemon, a short discovery spin, then wait up to 10 s for the node
PARAMS = ("--no-daemon", "--spin-time", "0.1", "--timeout", "10")
DISCOVERY = ("--no-daemon", "--spin-time", "2")  # echo / info: no daemon, 2 s to discover the graph
# A command runs again when it missed the node in its 0.1 s spin, or hung. Hangs: ros2cli's `param`
# verbs wait for the service's answer without a timeout (spin_until_future_complete), and with many
# DDS participants starting at once on a loaded machine a request or its answer is sometimes lost
# (CI of 9bbf241: one of seven `param set` at once hung for 60 s). Measured in session 11 with 14
# commands at once, two such runs side by side on separate domains beside four busy loops: 6 hung
# in 22 rounds against suspension_node (EventsExecutor), 5 in 25 with the SingleThreadedExecutor,
# 7 in 9 against a plain rclpy node with none of this package's code: the CLI and DDS, not the node
# (README, "Watching it live"). A node that stopped answering would hang every attempt and fail.
ATTEMPTS = 4
COMMAND_TIMEOUT = 45.0  # s; a healthy `param` command waits at most 10 s (node) + 5 s (service)


def _without_dds_log(out: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    """stdout without Fast DDS's own log lines, moved to stderr.

    Fast DDS prints its errors in colour to the process's *stdout* ("\x1b[31;1m... [RTPS_TRANSPORT_SHM
    Error] Failed init_port ...", when many processes open shared-memory ports at once); a
    `ros2 param dump` under load then is not YAML (seen once: "unacceptable character #x001b")."""
    lines = out.stdout.splitlines(keepends=True)
    dds = [line for line in lines if "\x1b[" in line]  # ros2cli itself prints no colour
    if dds:
        out.stdout = "".join(line for line in lines if line not in dds)
        out.stderr = "".join(dds) + out.stderr
    return out


def _missed_the_node(args: tuple[str, ...], out: subprocess.CompletedProcess) -> bool:
    """ros2cli's `param` verbs print exactly this when discovery had not yet seen the node."""
    return args[0] == "param" and out.returncode != 0 and out.stderr.strip() == "Node not found"


@pytest.fixture(scope="session")
def ros2() -> Path:
    path, how = ensure_ros2cli()
    if path is None:
        pytest.skip(f"ros2 CLI tests skipped: {how}")
    sys.stderr.write(f"[test_ros2cli] ros2cli: {how}\n")
    return path


class Driver:
    """wheel/force at RATE_HZ (stamps on a 5 ms grid from the wall clock at start) and an ambient
    temperature every second, published from a background executor thread."""

    def __init__(self) -> None:
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Temperature

        self._wrench, self._temperature = WrenchStamped, Temperature
        self.node = rclpy.create_node(f"ros2cli_test_driver_{os.getpid()}")
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.force_pub = self.node.create_publisher(WrenchStamped, "wheel/force", qos)
        self.temp_pub = self.node.create_publisher(Temperature, "ambient/temperature", qos)
        self.t0 = time.time_ns()
        self.sent = 0
        self.node.create_timer(1.0 / RATE_HZ, self._tick)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _tick(self) -> None:
        if self.sent % RATE_HZ == 0:
            self.temp_pub.publish(self._temperature(temperature=-30.0))
        msg = self._wrench()
        stamp = self.t0 + self.sent * PERIOD_NS
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        msg.wrench.force.z = 1000.0
        self.force_pub.publish(msg)
        self.sent += 1

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(10)
        self.node.destroy_node()


class Live:
    """The node under `ros2 run` (its log in ``log``) and a way to run `ros2` commands against it."""

    def __init__(self, ros2: Path, tmp: Path) -> None:
        self.ros2, self.env = ros2, ros2cli_env()
        self.hung: list[tuple[str, ...]] = []  # commands that hung and ran again (reported at the end)
        self.slow: list[tuple[str, ...]] = []  # discovery needed more than one try (reported at the end)
        self.log = tmp / "node.log"
        # integers where doubles are declared, in a params file and in -p: start-up overrides
        self.extra = tmp / "integers.yaml"
        self.extra.write_text("suspension_node:\n  ros__parameters:\n    soak_hours: 10\n")
        command = f"{RUN} --params-file {self.extra} {EXTRA_ARGS}"
        with open(self.log, "wb") as fh:
            # cwd outside the checkout: the installed copy runs, as for a user
            self.proc = subprocess.Popen(["bash", "-c", command], env=self.env, cwd=tmp, stdout=fh,
                                         stderr=subprocess.STDOUT)
        self.driver = Driver()

        def up() -> bool:
            if self.proc.poll() is not None:
                raise AssertionError(f"ros2 run exited ({self.proc.returncode}):\n{self.text()}")
            return bool(child_pids(self.proc.pid)) and self.driver.force_pub.get_subscription_count() > 0

        wait_for(up, lambda: time.sleep(0.1), timeout=60.0, what="the node under ros2 run")

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def cli(self, *args: str, timeout: float = COMMAND_TIMEOUT) -> subprocess.CompletedProcess:
        """One command, run again when ros2cli failed before reaching the node (_lost_on_the_way).

        `--no-daemon --spin-time 0.1` gives ros2cli 0.1 s to see the graph; on a loaded machine that
        is sometimes too short and the command fails with "Node not found" before doing anything.
        """
        out = None
        for _ in range(ATTEMPTS):
            try:
                out = _without_dds_log(subprocess.run([str(self.ros2), *args], env=self.env, cwd=REPO,
                                                      capture_output=True, text=True, timeout=timeout))
            except subprocess.TimeoutExpired:  # subprocess.run has killed it
                self.hung.append(args)
                out = None
                continue
            if not _missed_the_node(args, out):
                break
        assert out is not None, f"ros2 {' '.join(args)} hung {ATTEMPTS} times:\n{self.text()[-3000:]}"
        return out

    def cli_all(self, *commands: tuple[str, ...],
                timeout: float = COMMAND_TIMEOUT) -> list[subprocess.CompletedProcess]:
        """Independent commands at once (each mostly waits for discovery): their results in order."""
        procs = [subprocess.Popen([str(self.ros2), *args], env=self.env, cwd=REPO, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for args in commands]
        results = []
        for args, proc in zip(commands, procs, strict=True):
            try:
                out, err = proc.communicate(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
                self.hung.append(args)
                results.append(self.cli(*args, timeout=timeout))
                continue
            done = _without_dds_log(subprocess.CompletedProcess([str(self.ros2), *args], proc.returncode,
                                                                out, err))
            results.append(self.cli(*args, timeout=timeout) if _missed_the_node(args, done) else done)
        return results

    def cli_until(self, args: tuple[str, ...], done, attempts: int = 4) -> subprocess.CompletedProcess:
        """A discovery-dependent command (echo, info) again until its output is complete, each try
        with twice the discovery time of the one before (2, 4, 8, 16 s).

        `make test` of 78912ec (session 12): `topic info --spin-time 2` said "Unknown topic" five
        times in 14 s while the other worker started a Dask cluster; a fixed 2 s was too short there.
        """
        spin = args.index("--spin-time") + 1 if "--spin-time" in args else None
        for k in range(attempts):
            tried = args
            if spin is not None:
                tried = (*args[:spin], f"{float(args[spin]) * 2 ** k:g}", *args[spin + 1:])
            out = self.cli(*tried)
            if done(out):
                if k:
                    self.slow.append(tried)
                return out
        raise AssertionError(f"ros2 {' '.join(args)} never gave the expected output:\n"
                             f"{out.stdout}\n{out.stderr}\nnode log:\n{self.text()[-3000:]}")

    def get(self, name: str) -> str:
        out = self.cli("param", "get", *PARAMS, NODE, name)
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    def set(self, name: str, value: str) -> subprocess.CompletedProcess:
        out = self.cli("param", "set", *PARAMS, NODE, name, value)
        assert out.returncode == 0, out.stderr  # 0 also when refused: the text says which
        return out

    def dump(self) -> dict:
        out = self.cli("param", "dump", *PARAMS, NODE)
        assert out.returncode == 0, out.stderr
        return yaml.safe_load(out.stdout)[NODE]["ros__parameters"]

    def stop(self) -> int:
        """SIGINT to the node itself: `ros2 run` does not forward a signal sent to it in the background."""
        self.driver.close()
        for pid in child_pids(self.proc.pid):
            os.kill(pid, signal.SIGINT)
        try:
            return self.proc.wait(30)
        except subprocess.TimeoutExpired:
            for pid in child_pids(self.proc.pid):
                os.kill(pid, signal.SIGKILL)
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"the node did not stop on SIGINT:\n{self.text()}") from None


@pytest.fixture(scope="module")
def live(ros2, tmp_path_factory):
    node = Live(ros2, tmp_path_factory.mktemp("ros2cli"))
    try:
        yield node
    finally:
        code = node.stop()
        if node.hung:
            sys.stderr.write(f"[test_ros2cli] {len(node.hung)} command(s) hung and ran again: "
                             + "; ".join(" ".join(a) for a in node.hung) + "\n")
        if node.slow:
            sys.stderr.write(f"[test_ros2cli] {len(node.slow)} command(s) needed a longer discovery: "
                             + "; ".join(" ".join(a) for a in node.slow) + "\n")
    assert code == 0, node.text()


def _double(text: str) -> float:
    m = re.fullmatch(r"Double value is: (\S+)", text)
    assert m, f"not a double: {text!r}"
    return float(m.group(1))


# --- without the CLI: the presets as YAML 1.1 reads them, the conversions in process -------------------


@pytest.mark.parametrize("preset", ["adverse", "normal", "quanser_rig"])
def test_presets_give_doubles_to_a_yaml_1_1_reader(preset):
    """What `ros2 param load` reads (PyYAML, YAML 1.1) is what ROS's own parser reads: doubles."""
    path = REPO / "msg_config" / f"{preset}.yaml"
    as_cli_reads = yaml.safe_load(path.read_text())["suspension_node"]["ros__parameters"]
    assert as_cli_reads == load_params_file(path)
    specs = all_specs()
    for name, value in as_cli_reads.items():
        assert type(value) is specs[name].kind, (name, value)
    assert "tire_reference_state" in as_cli_reads  # so loading it after another preset resets it


def test_number_text_is_read_strictly():
    from tire_start_ros.core.specs import number_from_text

    assert number_from_text("1.6e6") == 1.6e6 and number_from_text("-5") == -5
    assert number_from_text("2500.") == 2500.0 and number_from_text(".5e-3") == 0.0005
    for text in ("nan", "inf", "1e999", "1_000", "0x10", " 12", "\u0661\u0662", "12 N", ""):
        assert number_from_text(text) is None, text


def test_in_process_node_keeps_declared_types():
    """The same conversions without the CLI: start-up overrides and set_parameters."""
    from rclpy.parameter import Parameter

    from tire_start_ros.node.suspension_node import SuspensionNode

    node = SuspensionNode(namespace="/ros2cli_types_test",
                          parameter_overrides=[Parameter("soak_hours", value=10),
                                               Parameter("tire_damping", value="12")])
    try:
        assert node.get_parameter("soak_hours").value == 10.0
        assert node.get_parameter("tire_damping").type_ == Parameter.Type.DOUBLE
        assert node.describe_parameter("tire_stiffness").dynamic_typing is False
        for value in (1500000, "1.6e6"):
            assert node.set_parameters([Parameter("tire_stiffness", value=value)])[0].successful
            assert node.get_parameter("tire_stiffness").type_ == Parameter.Type.DOUBLE
        assert node.model.base.tire_stiffness == 1.6e6  # and the model has it
        assert node.set_parameters([Parameter("output_decimation", value=2.0)])[0].successful
        assert node.get_parameter("output_decimation").value == 2
        refused = node.set_parameters([Parameter("soak_hours", value="long")])[0]
        assert not refused.successful and "soak_hours: expected a number (h), got 'long'" in refused.reason
        assert node.describe_parameter("soak_hours").type == Parameter.Type.DOUBLE.value
    finally:
        node.destroy_node()


# --- items 2 and 4: numbers through `ros2 param set` keep the declared type ----------------------------


def test_param_set_exponent_text_is_read_as_the_double(live):
    out = live.set("tire_stiffness", "1.6e6")  # the CLI's YAML 1.1 makes this the string '1.6e6'
    assert "Set parameter successful" in out.stdout, out.stdout + out.stderr
    assert _double(live.get("tire_stiffness")) == 1.6e6
    wait_for(lambda: "read the string '1.6e6' as the number 1600000.0" in live.text(),
             lambda: time.sleep(0.1), 10.0, "the node's log line")


def test_param_set_integer_keeps_the_double_type(live):
    out = live.set("tire_stiffness", "1500000")
    assert "Set parameter successful" in out.stdout, out.stdout + out.stderr
    got, described, dumped = live.cli_all(("param", "get", *PARAMS, NODE, "tire_stiffness"),
                                          ("param", "describe", *PARAMS, NODE, "tire_stiffness"),
                                          ("param", "dump", *PARAMS, NODE))
    assert got.stdout.strip() == "Double value is: 1500000.0", got.stdout + got.stderr
    assert "Type: double" in described.stdout and "Min value: 0.0" in described.stdout, described.stdout
    value = yaml.safe_load(dumped.stdout)[NODE]["ros__parameters"]["tire_stiffness"]
    assert value == 1500000.0 and isinstance(value, float), dumped.stdout


def test_start_up_integers_for_doubles_are_doubles(live):
    """`soak_hours: 10` in a params file and `-p max_lag:=1` on the command line."""
    soak, lag, described = live.cli_all(("param", "get", *PARAMS, NODE, "soak_hours"),
                                        ("param", "get", *PARAMS, NODE, "max_lag"),
                                        ("param", "describe", *PARAMS, NODE, "soak_hours", "max_lag"))
    assert soak.stdout.strip() == "Double value is: 10.0", soak.stdout + soak.stderr
    assert lag.stdout.strip() == "Double value is: 1.0", lag.stdout + lag.stderr
    assert described.stdout.count("Type: double") == 2, described.stdout


def test_param_set_refusals_say_why_and_change_nothing_and_dump_keeps_types(live):
    before = live.dump()
    for name, spec in all_specs().items():  # `param dump` writes each in its declared type
        assert type(before[name]) is spec.kind, (name, before[name])  # (read with YAML 1.1, as the CLI)
    refusals = (("tire_stiffness", "-5", "tire_stiffness: must be > 0 N/m, got -5.0"),
                ("suspension_damping", "stiff", "suspension_damping: expected a number (N*s/m), got 'stiff'"),
                ("output_decimation", "0", "output_decimation: must be >= 1, got 0"),
                ("input_qos", "reliable", "read-only"),
                ("no_such_param", "1.0", "suspension_node has no parameter 'no_such_param'"),
                # found from outside: accepted, then fatal at the next temperature
                ("tire_size", "garbage", "tire_size: expected a metric radial size like 265/70R16"),
                # refused before, but in the name of normal_tire_damping, which nobody had set
                ("tire_damping", "0", "tire_damping: 0 N*s/m cannot set the level of the warm-up"))
    results = live.cli_all(*(("param", "set", *PARAMS, NODE, name, value) for name, value, _ in refusals))
    for (name, _, reason), out in zip(refusals, results, strict=True):
        assert out.returncode == 0, out.stderr  # 0 although refused: the text says so
        assert "Setting parameter failed" in out.stderr and reason in out.stderr, (name, out.stdout,
                                                                                   out.stderr)
    assert live.dump() == before


# --- item 3: the shipped presets load whole through `ros2 param load` ---------------------------------


@pytest.mark.parametrize("preset", ["normal", "quanser_rig", "adverse"])  # from the node's adverse start
def test_param_load_applies_the_whole_preset(live, preset):
    path = REPO / "msg_config" / f"{preset}.yaml"
    expected = load_params_file(path)  # the file as ROS reads it (1.7e6 is a double there)
    out = live.cli("param", "load", *PARAMS, NODE, str(path))
    assert out.returncode == 0 and "failed" not in out.stderr, out.stdout + out.stderr
    for name in expected:
        assert f"Set parameter {name} successful" in out.stdout, (name, out.stdout)
    dumped = live.dump()
    assert {name: dumped[name] for name in expected} == expected
    for name in ("wheel_mass", "body_mass", "tire_stiffness", "suspension_stiffness", "tire_damping",
                 "suspension_damping"):
        assert isinstance(dumped[name], float), name


# --- topics: echo, hz, info; node info ---------------------------------------------------------------


def test_topic_echo_once(live):
    x1_args = ("topic", "echo", *DISCOVERY, "/suspension/x1", "--once", "--no-lost-messages")
    c1_args = ("topic", "echo", *DISCOVERY, "/tire/stiffness", "--field", "data", "--once")
    x1, c1 = live.cli_all(x1_args, c1_args)
    if "data:" not in x1.stdout:  # the type not discovered within the spin time: once more
        x1 = live.cli_until(x1_args, lambda o: "data:" in o.stdout)
    if c1.returncode != 0 or not c1.stdout.strip():
        c1 = live.cli_until(c1_args, lambda o: o.returncode == 0 and o.stdout.strip())
    assert "lost" not in x1.stdout + x1.stderr
    assert math.isfinite(yaml.safe_load(x1.stdout.split("---")[0])["data"])
    assert 1e5 < float(c1.stdout.split("---")[0].strip().splitlines()[-1]) < 1e7, c1.stdout


def test_topic_hz_of_one_topic(live, tmp_path):
    """`ros2 topic hz` takes one topic on Jazzy; run it a few seconds, then Ctrl-C."""
    log = tmp_path / "hz.txt"
    with open(log, "w") as fh:
        hz = subprocess.Popen([str(live.ros2), "topic", "hz", "/suspension/x1", "--window", "100"],
                              env=live.env, stdout=fh, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for(lambda: log.read_text().count("average rate") >= 2 or hz.poll() is not None,
                 lambda: time.sleep(0.2), 30.0, "two rate reports")
        sent_before, t_before = live.driver.sent, time.monotonic()
        wait_for(lambda: log.read_text().count("average rate") >= 3 or hz.poll() is not None,
                 lambda: time.sleep(0.2), 30.0, "one more rate report")
        sent_rate = (live.driver.sent - sent_before) / (time.monotonic() - t_before)
    finally:
        hz.send_signal(signal.SIGINT)
        hz.wait(10)
    rates = [float(r) for r in re.findall(r"average rate: ([0-9.]+)", log.read_text())]
    assert len(rates) >= 3, log.read_text()
    # every force sample gives an x1: the rate follows what the driver sent (loose: both are measured)
    assert 0.5 * sent_rate < rates[-1] < 1.5 * sent_rate, (rates, sent_rate)


def test_topic_info_and_node_info(live):
    """`topic info -v`: the outputs are reliable and volatile, as the README says (DDS discovery does
    not carry the history depth: `History (Depth): UNKNOWN`); `node info`: the contract's topics."""
    info_args = ("topic", "info", *DISCOVERY, "-v", "/suspension/x1")
    node_args = ("node", "info", *DISCOVERY, NODE)

    def info_complete(out: subprocess.CompletedProcess) -> bool:
        return "Node name: suspension_node" in out.stdout

    def node_complete(out: subprocess.CompletedProcess) -> bool:
        return all(f"/{t}: " in out.stdout for t in [*INPUT_TOPICS, *OUTPUT_TOPICS])

    info, out = live.cli_all(info_args, node_args)
    info = info if info_complete(info) else live.cli_until(info_args, info_complete)
    out = out if node_complete(out) else live.cli_until(node_args, node_complete)
    block = info.stdout.split("Node name: suspension_node", 1)[1].split("Node name:", 1)[0]
    assert "Endpoint type: PUBLISHER" in block
    assert "Reliability: RELIABLE" in block and "Durability: VOLATILE" in block, block
    subscribers = out.stdout.split("Subscribers:", 1)[1].split("Publishers:", 1)[0]
    publishers = out.stdout.split("Publishers:", 1)[1].split("Service Servers:", 1)[0]
    for topic, type_name in INPUT_TOPICS.items():
        assert f"/{topic}: {type_name}" in subscribers, topic
    for topic, type_name in OUTPUT_TOPICS.items():
        assert f"/{topic}: {type_name}" in publishers, topic
    assert f"{NODE}/set_parameters: rcl_interfaces/srv/SetParameters" in out.stdout


# --- item 6: "A message was lost!!!" from `ros2 topic echo` ----------------------------------------------


def test_late_reliable_reader_misses_nothing_after_it_joins(live):
    """What echo reports as lost is the writer's history at the moment it joined, not a gap.

    A reliable reader like echo's (but deep, so nothing is overwritten on our side) joins the running
    node three times. Fast DDS may raise its "sample lost" event for up to the writer's history
    depth (output_depth) right at the join; after the first sample every stamp follows on the 5 ms
    grid, so no sample published after the join is missing.
    """
    from geometry_msgs.msg import WrenchStamped
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    lost_totals = []
    for trial in range(3):
        node = rclpy.create_node(f"ros2cli_test_late_reader_{os.getpid()}_{trial}")
        got: list[int] = []
        lost: list[int] = []
        callbacks = SubscriptionEventCallbacks(message_lost=lambda s, lost=lost: lost.append(s.total_count))
        node.create_subscription(WrenchStamped, "suspension/tire_wrench",
                                 lambda m, got=got: got.append(stamp_of(m)),
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
                                 event_callbacks=callbacks)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            wait_for(lambda got=got: len(got) >= RATE_HZ // 2,
                     lambda executor=executor: executor.spin_once(timeout_sec=0.05), 30.0,
                     "half a second of samples")
        finally:
            executor.shutdown()
            node.destroy_node()
        steps = {b - a for a, b in zip(got, got[1:], strict=False)}
        assert steps == {PERIOD_NS}, f"trial {trial}: a sample after the join is missing ({sorted(steps)})"
        lost_totals.append(max(lost, default=0))
    assert all(total <= OUTPUT_DEPTH for total in lost_totals), lost_totals
    sys.stderr.write(f"[test_ros2cli] message_lost totals at three joins: {lost_totals}\n")


# --- item 7: every ros2 command in the README parses on Jazzy ----------------------------------------

NOT_HERE = {"bag", "launch"}  # verbs with no wheels (rosbag2, launch): not checkable in this venv
PARSE = r"""
import argparse, contextlib, io, json, sys
from ros2cli.command import add_subparsers_on_demand
result = {}
for argv in json.load(sys.stdin):
    sys.argv = ["ros2", *argv]  # the verbs' own parsers read sys.argv
    parser = argparse.ArgumentParser(prog="ros2")
    add_subparsers_on_demand(parser, "ros2", "_command", "ros2cli.command", required=False, argv=argv)
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            parser.parse_args(argv)
        result[" ".join(argv)] = ""
    except SystemExit as exc:
        result[" ".join(argv)] = err.getvalue().strip() or f"exit {exc.code}"
print(json.dumps(result))
"""


def readme_ros2_commands(text: str) -> list[str]:
    """Every `ros2 ...` in the README: inline code, and command lines of code blocks (joined at a
    trailing backslash, comments dropped). A bare verb ("`ros2 run`", "`ros2 param set`") is a mention."""
    commands = re.findall(r"`(ros2 [^`]+)`", text)
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        while line.endswith("\\") and i + 1 < len(lines):
            i += 1
            line = line[:-1] + " " + lines[i].strip()
        if line.startswith("ros2 "):
            commands.append(line.split("  #")[0].split(" # ")[0].strip())
        i += 1
    return [c for c in commands if len(c.split()) > 3]


def test_readme_ros2_commands_parse_on_jazzy(ros2):
    commands = readme_ros2_commands((REPO / "README.md").read_text())
    assert any(c.startswith("ros2 topic hz") for c in commands) and len(commands) >= 8, commands
    prefix = sys.prefix
    argvs = []
    for command in commands:
        argv = shlex.split(command.replace("$(ros2 pkg prefix tire_start_ros)", prefix)
                           .replace("<name>", "tire_stiffness"))[1:]
        if argv[0] not in NOT_HERE:
            argvs.append(argv)
    out = subprocess.run([sys.executable, "-c", PARSE], input=json.dumps(argvs), env=ros2cli_env(),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    errors = {cmd: err for cmd, err in json.loads(out.stdout).items() if err}
    assert not errors, json.dumps(errors, indent=1)
