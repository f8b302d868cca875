"""`tire-start monitor` (issue 11, item 8): the sparkline's scale and resolution floor, and saying
plainly that nothing is received. Live runs are real processes on the non-TTY path (stdout a pipe):
one against a running suspension_node fed a drift of ~1e-11 m, one with no node at all."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tire_start_ros.cli.monitor import remapped_by_type, remapped_topics
from tire_start_ros.cli.monitor_view import SPARK, SPARK_RESOLUTION, scale_text, spark_scale, sparkline

MS = 1_000_000
FIELD_TOPICS = ("suspension/x1", "suspension/x2", "suspension/tire_wrench", "suspension/strut_wrench",
                "tire/temperature", "tire/pressure", "tire/stiffness", "tire/damping")


def test_a_negligible_span_is_drawn_flat_with_its_scale():
    drift = [1e-3 + k * 1e-12 for k in range(20)]  # 1.9e-11 m of drift around 1 mm
    assert sparkline(drift) != SPARK[0] * 20  # without the floor it fills the full height
    assert sparkline(drift, SPARK_RESOLUTION["x1"]) == SPARK[0] * 20
    scale = spark_scale(drift, SPARK_RESOLUTION["x1"])
    assert scale["flat"] and scale["span"] == pytest.approx(1.9e-11)
    text = scale_text(scale, "m")
    assert text.startswith("flat at 0.001 m") and "span 1.9e-11 m < resolution 1e-06 m" in text


def test_a_real_motion_is_scaled_and_the_scale_is_shown():
    wave = [2e-4 * (k % 5) for k in range(20)]  # 0 .. 0.8 mm
    line = sparkline(wave, SPARK_RESOLUTION["x1"])
    assert line[0] == SPARK[0] and SPARK[-1] in line
    scale = spark_scale(wave, SPARK_RESOLUTION["x1"])
    assert not scale["flat"]
    assert scale_text(scale, "m") == "0 .. 0.0008 m, span 0.0008 m"
    assert spark_scale([], 1e-6) is None and scale_text(None, "m") == "(no data)"
    assert spark_scale([0.0, float("nan")], 1e-6) is None


def test_remapped_topics_follow_the_node_into_the_shared_vehicle_inputs():
    topics = {"wheel/force": "/front_left/wheel/force",
              "ambient/temperature": "/front_left/ambient/temperature",
              "suspension/x1": "/front_left/suspension/x1"}
    node = ["/front_left/wheel/force", "/ambient/temperature", "/vehicle/speed", "/front_left/suspension/x1"]
    assert remapped_topics(topics, node) == {"ambient/temperature": "/ambient/temperature"}
    # ambiguous (two candidates) or absent: left alone
    assert remapped_topics(topics, [*node, "/other/ambient/temperature"]) == {}
    assert remapped_topics(topics, []) == {}


def test_a_force_remapped_to_any_name_is_found_by_its_type():
    """`-r wheel/force:=/my/force` (found from outside): no name ends in wheel/force, but the node
    has exactly one WrenchStamped subscription; the Float64s stay ambiguous, so they are left alone."""
    wrench, f64 = "geometry_msgs/msg/WrenchStamped", "std_msgs/msg/Float64"
    subs = [("/my/force", [wrench]), ("/front_left/ambient/temperature", ["sensor_msgs/msg/Temperature"]),
            ("/front_left/vehicle/speed", [f64]), ("/front_left/road/height", [f64])]
    taken = {"/front_left/ambient/temperature"}
    assert remapped_by_type({"wheel/force": wrench}, subs, taken) == {"wheel/force": "/my/force"}
    assert remapped_by_type({"suspension/x1": f64}, subs, taken) == {}  # two Float64s: ambiguous
    assert remapped_by_type({"wheel/force": wrench}, subs, {"/my/force"}) == {}  # already someone's


def _other_domain() -> str:
    """A DDS domain other than this session's, so no node of any test is seen."""
    return str(int(os.environ["ROS_DOMAIN_ID"]) % 101 + 1)


def _monitor(args: list[str], cwd: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "tire_start_ros.cli.main", "monitor", *args],
                            env=env or dict(os.environ), cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_with_no_node_it_says_nothing_is_received_on_which_topics_and_for_how_long(tmp_path):
    pytest.importorskip("rclpy")
    env = {**os.environ, "ROS_DOMAIN_ID": _other_domain()}
    plain = _monitor(["--namespace", "/front_left", "--duration", "1.5"], tmp_path, env)
    as_json = _monitor(["--namespace", "/front_left", "--duration", "1.5", "--json"], tmp_path, env)
    text, err = plain.communicate(timeout=60)
    assert plain.returncode == 0, err
    print(text)
    lines = text.splitlines()
    # the time it listened: at least the --duration; under load the last spin may overrun it
    waited = re.match(r"NOTHING RECEIVED in ([0-9.]+) s ", lines[1])
    assert waited and 1.5 <= float(waited.group(1)) < 10.0, lines[1]
    assert "on any of the 11 topics" in lines[1]
    assert "suspension_node running in namespace /front_left" in lines[1]
    for topic in (*FIELD_TOPICS, "wheel/force", "ambient/temperature"):
        assert f"/front_left/{topic}" in lines[1]
    assert "/diagnostics" in lines[1]
    assert sum(line.endswith("not received") for line in lines) == len(FIELD_TOPICS)
    assert re.search(r"diagnostics: nothing received on /diagnostics in [0-9.]+ s", text), text
    assert "no warnings" not in text and " - " not in text
    assert "x1  (no data)" in text

    out, err = as_json.communicate(timeout=60)
    assert as_json.returncode == 0, err
    doc = json.loads(out)
    assert doc["values"] == {} and doc["diagnostics"] == [] and doc["warnings"] == []
    assert len(doc["never_received"]) == 11 and "/diagnostics" in doc["never_received"]
    assert all(n == 0 for n in doc["received"].values())
    assert doc["sparkline_scale"] == {"x1": None, "x2": None}
    assert doc["elapsed_s"] >= 1.5


def test_a_message_that_does_not_decode_is_counted_and_shown_and_the_monitor_goes_on(tmp_path):
    """Bytes that are no Float64 on /suspension/x1 (a broken publisher, or a buffer rclpy could
    not convert, seen once under load): counted per topic, named, and the good ones still used."""
    pytest.importorskip("rclpy")
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    env = {**os.environ, "ROS_DOMAIN_ID": _other_domain()}
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(env["ROS_DOMAIN_ID"]))  # the monitor's domain
    node = rclpy.create_node(f"undecodable_test_{os.getpid()}", context=context)
    pub = node.create_publisher(Float64, "suspension/x1",
                                QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    monitors = [_monitor(["--json", "--duration", "4"], tmp_path, env),
                _monitor(["--duration", "4"], tmp_path, env)]
    try:
        while any(m.poll() is None for m in monitors):  # good and broken ones until both exit
            pub.publish(Float64(data=0.25))
            pub.publish(b"\x00\x01\x00\x00\x01")  # CDR header and one byte: no float64
            time.sleep(0.02)
        (out, err), (text, err_plain) = (m.communicate(timeout=30) for m in monitors)
    finally:
        for m in monitors:
            if m.poll() is None:
                m.kill()
        node.destroy_node()
        context.try_shutdown()
    assert [m.returncode for m in monitors] == [0, 0], (err, err_plain)
    doc = json.loads(out)
    assert doc["undecodable"]["/suspension/x1"] > 5
    assert doc["received"]["suspension/x1"] > 5 and doc["values"]["x1"] == 0.25
    line = next(line for line in text.splitlines() if "undecodable" in line)
    assert "undecodable message(s) on /suspension/x1 (last: RMWError: failed to deserialize" in line
    assert "x1 wheel                 x1                 0.25 m" in text


def test_live_against_a_node_a_drift_of_picometres_is_flat_and_labelled(tmp_path):
    pytest.importorskip("rclpy")
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from node_helpers import NodeProcess, set_stamp, wait_for
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Temperature
    from std_msgs.msg import Float64

    # warmup off: no flat spot, so 1e-4 N moves the wheel by ~6e-11 m only (c1 = 1.7e6 N/m)
    proc = NodeProcess(tmp_path, "warmup:=false", "input_qos:=reliable")
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(f"monitor_test_{os.getpid()}", context=context)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    force = node.create_publisher(WrenchStamped, "wheel/force", qos)
    ambient = node.create_publisher(Temperature, "ambient/temperature", qos)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    probe_x1 = []
    node.create_subscription(Float64, "suspension/x1", lambda m: probe_x1.append(m.data), qos)
    monitors = []

    def spin() -> None:
        executor.spin_once(timeout_sec=0.01)

    t0 = time.time_ns() // MS * MS
    sent = 0
    next_t = time.monotonic()

    def feed(n: int) -> None:  # n samples at 200 Hz of wall time
        nonlocal sent, next_t
        for _ in range(n):
            msg = set_stamp(WrenchStamped(), t0 + sent * 5 * MS)
            msg.wrench.force.z = 1e-4
            force.publish(msg)
            sent += 1
            next_t += 0.005
            while time.monotonic() < next_t:
                spin()

    try:
        wait_for(lambda: proc.proc.poll() is None and force.get_subscription_count() == 1, spin, 60.0,
                 "the node")
        monitors = [_monitor([], tmp_path), _monitor(["--json"], tmp_path)]
        wait_for(lambda: force.get_subscription_count() == 3
                 and node.count_subscribers("/suspension/x1") == 3, spin, 60.0, "the monitors")
        ambient.publish(Temperature(temperature=-30.0))
        # Under load the node and a monitor can take 2-3 s more to match each other (seen: a
        # monitor received the test's wheel/force but nothing of the node's for 2.5 s). Nothing
        # outside the two processes shows that match, so: feed until the node answers this probe,
        # then a further 4 s, longer than any match delay seen.
        next_t = time.monotonic()
        while not probe_x1:
            feed(1)
            if sent > 6000:
                raise AssertionError("the node published no x1 in 30 s")
        feed(800)
        for m in monitors:
            m.send_signal(signal.SIGINT)
        (text, err_plain), (out, err_json) = (m.communicate(timeout=20) for m in monitors)
    finally:
        for m in monitors:
            if m.poll() is None:
                m.kill()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        code = proc.stop()
    assert code == 0, proc.text()
    assert all(m.returncode == 0 for m in monitors), (err_plain, err_json)
    print(text)
    lines = text.splitlines()
    assert "NOTHING RECEIVED" not in text
    x1 = float(next(line for line in lines if line.startswith("x1 wheel")).split()[3])
    assert 0 < abs(x1) < 1e-9
    spark = next(line for line in lines if line.startswith("x1 ") and "resolution" in line)
    assert spark.split()[1] == SPARK[0] * len(spark.split()[1]) and len(spark.split()[1]) > 5
    assert "flat at " in spark and " m (span " in spark and "< resolution 1e-06 m)" in spark
    assert any(line.startswith("OK    /suspension_node: samples") for line in lines), text

    doc = json.loads(out)
    scale = doc["sparkline_scale"]["x1"]
    assert scale["flat"] and 0 < scale["span"] < 1e-9 and scale["unit"] == "m"
    assert doc["received"]["suspension/x1"] > 100
    assert doc["undecodable"] == {}
    assert {d["node"] for d in doc["diagnostics"]} == {"/suspension_node"}
