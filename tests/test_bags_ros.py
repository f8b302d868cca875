"""record and play with real rclpy across processes: counts, stamps and /clock survive the trip."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from tire_start_ros.bags import BagReader, BagWriter  # noqa: E402
from tire_start_ros.bags.topics import stamp_ns  # noqa: E402
from tire_start_ros.node.messages import make_message, message_cdr  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
T0 = 1_700_000_000_000_000_000


def cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "tire_start_ros.cli.main", *args]


def test_play_with_clock_is_recorded(tmp_path):
    src = tmp_path / "src"
    with BagWriter(src) as w:
        w.add_topic("wheel/force", "geometry_msgs/msg/WrenchStamped")
        w.add_topic("vehicle/speed", "std_msgs/msg/Float64")
        for i in range(200):  # 2 s at 100 Hz; stamps 3 ms before the log time
            log = T0 + i * 10_000_000
            w.write("wheel/force", message_cdr(make_message("wheel/force", float(i), log - 3_000_000)), log)
            if i % 10 == 0:
                w.write("vehicle/speed", message_cdr(make_message("vehicle/speed", i / 10, log)), log)
    out = tmp_path / "rec"
    rec = subprocess.Popen(cmd("record", str(out), "wheel/force", "/vehicle/speed", "clock", "--json"),
                           cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)
        play = subprocess.run(cmd("play", str(src), "--clock", "--wait-for-subscribers", "20", "--rate", "2",
                                  "--json"),
                              cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
        assert play.returncode == 0, play.stderr
        assert "Traceback" not in play.stderr and "[play]" in play.stderr and "rate" in play.stderr
        assert "no subscriber has matched yet" not in play.stderr  # it waited for the recorder
        import json

        doc = json.loads(play.stdout)
        assert doc["published"] == 220
        assert 0.8 < doc["wall_seconds"] < 3.0  # 2 s of bag at rate 2, plus scheduling
        time.sleep(1.0)
    finally:
        rec.send_signal(signal.SIGINT)
        stdout, stderr = rec.communicate(timeout=30)
    assert rec.returncode == 0, stderr
    assert "Traceback" not in stderr
    r = BagReader(out)
    assert r.warnings == []
    topics = r.topics()
    assert topics["/wheel/force"] == ("geometry_msgs/msg/WrenchStamped", 200)
    assert topics["/vehicle/speed"] == ("std_msgs/msg/Float64", 20)
    assert topics["/clock"][0] == "rosgraph_msgs/msg/Clock" and topics["/clock"][1] >= 220
    stamps = [stamp_ns(m.message) for m in r.messages(["wheel/force"])]
    assert stamps == [T0 + i * 10_000_000 - 3_000_000 for i in range(200)]
    assert [m.message.wrench.force.z for m in r.messages(["wheel/force"])] == [float(i) for i in range(200)]
    clocks = [stamp for stamp in (m.message.clock.sec * 10**9 + m.message.clock.nanosec
                                  for m in r.messages(["clock"]))]
    assert min(clocks) >= T0 and max(clocks) <= T0 + 199 * 10_000_000
    assert clocks == sorted(clocks)


def test_record_duration_and_sigterm(tmp_path):
    import json

    p = subprocess.run(cmd("record", str(tmp_path / "quiet"), "nobody/publishes", "--duration", "1",
                           "--json"),
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["never_seen"] == ["/nobody/publishes"]
    r = BagReader(tmp_path / "quiet")
    assert r.warnings == [] and r.message_count == 0
    rec = subprocess.Popen(cmd("record", str(tmp_path / "term"), "x"), cwd=ROOT, env=ENV,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = rec.stderr.readline()  # the ready line: signals are handled from then on (no sleep)
    assert "recording to" in first, first
    rec.send_signal(signal.SIGTERM)
    out, err = rec.communicate(timeout=30)
    assert rec.returncode == 0 and "Traceback" not in err
    assert "never published" in out
    assert (tmp_path / "term" / "metadata.yaml").is_file()
    again = subprocess.run(cmd("record", str(tmp_path / "term"), "x"), cwd=ROOT, env=ENV,
                           capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "already exists" in again.stderr


LATE_BEST_EFFORT_PUBLISHER = """
import sys, time
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import qos_profile_sensor_data
rclpy.init()
node = rclpy.create_node("late_publisher")
node.create_subscription(WrenchStamped, "/wheel/force", lambda m: None, 10)  # a node waiting for input
time.sleep(float(sys.argv[1]))  # the recorder sees /wheel/force with a subscriber and no publisher


def send(qos, count, matched):
    pub = node.create_publisher(WrenchStamped, "/wheel/force", qos)
    t_end = time.monotonic() + 30
    while pub.get_subscription_count() < matched and time.monotonic() < t_end:
        time.sleep(0.02)
    time.sleep(0.3)
    msg = WrenchStamped()
    for i in range(count):
        msg.wrench.force.z = float(i)
        pub.publish(msg)
        time.sleep(0.005)
    time.sleep(0.5)
    return pub.get_subscription_count()


if sys.argv[2] == "reliable_first":  # matched by its own node's subscription and the recorder's
    print(send(10, 50, 2))
print(send(qos_profile_sensor_data, 100, 1))
"""


@pytest.mark.parametrize("first", ["best_effort", "reliable_first"])
def test_record_matches_a_best_effort_publisher_that_comes_after_a_subscriber(tmp_path, first):
    """Found from outside: with the node already subscribed to /wheel/force, `tire-start record`
    subscribed at once, reliable (no publisher to match), and a sensor-data publisher started later
    was never matched: "/wheel/force: 0 messages" while the node took all of them. Now it waits for a
    publisher, and subscribes again, best effort, when a best-effort one joins a reliable one."""
    import json

    out = tmp_path / "rec"
    rec = subprocess.Popen(cmd("record", str(out), "/wheel/force", "--json"), cwd=ROOT, env=ENV,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "recording to" in rec.stderr.readline()
        pub = subprocess.run([sys.executable, "-c", LATE_BEST_EFFORT_PUBLISHER, "2.0", first], cwd=ROOT,
                             env=ENV, capture_output=True, text=True, timeout=120)
        assert pub.returncode == 0, pub.stderr
        # the recorder matched the best-effort publisher (and the reliable one, with the node's subscription)
        assert pub.stdout.split() == (["2", "1"] if first == "reliable_first" else ["1"]), pub.stdout
    finally:
        rec.send_signal(signal.SIGINT)
        stdout, stderr = rec.communicate(timeout=30)
    assert rec.returncode == 0, stderr
    counts = json.loads(stdout)["counts"]
    expected = 150 if first == "reliable_first" else 100
    assert expected - 10 <= counts.get("/wheel/force", 0) <= expected, (counts, stderr)  # best effort
    if first == "reliable_first":
        assert "a best-effort publisher appeared; subscribed best effort from now on" in stderr, stderr
    else:
        profiles = BagReader(out).offered_qos("/wheel/force")
        assert profiles and profiles[0]["reliability"] == "best_effort", profiles


def test_play_loop_topics_and_ctrl_c(tmp_path):
    import json

    src = tmp_path / "short"
    with BagWriter(src) as w:
        w.add_topic("wheel/force", "geometry_msgs/msg/WrenchStamped")
        w.add_topic("vehicle/speed", "std_msgs/msg/Float64")
        for i in range(20):  # 0.2 s
            log = T0 + i * 10_000_000
            w.write("wheel/force", message_cdr(make_message("wheel/force", float(i), log)), log)
            w.write("vehicle/speed", message_cdr(make_message("vehicle/speed", 1.0, log)), log)
    p = subprocess.Popen(cmd("play", str(src), "--loop", "--topics", "vehicle/speed", "--json"), cwd=ROOT,
                         env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)  # process start-up (imports, DDS) can take a second or two on a busy machine
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 0 and "Traceback" not in err
    doc = json.loads(out)
    assert doc["stopped"] and doc["loops"] >= 2 and doc["published"] >= 40
    assert "no subscriber has matched yet and playing starts at once" in err, err  # nobody listens
    bad = subprocess.run(cmd("play", str(src), "--topics", "no/such"), cwd=ROOT, env=ENV,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "no topic" in bad.stderr
    bad = subprocess.run(cmd("play", str(src), "--wait-for-subscribers", "-2"), cwd=ROOT, env=ENV,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--wait-for-subscribers must be a non-negative number" in bad.stderr
    bad = subprocess.run(cmd("record", str(tmp_path / "never"), "bad topic!", "--duration", "1"), cwd=ROOT,
                         env=ENV, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "not a ROS topic name: 'bad topic!'" in bad.stderr
    assert not (tmp_path / "never").exists()  # refused before anything is created


def test_record_ten_topics_at_1khz_loses_nothing(tmp_path):
    """10 topics at 1 kHz for 3 s through DDS: every message is recorded."""
    src = tmp_path / "ten"
    names = [f"load/t{k}" for k in range(10)]
    with BagWriter(src) as w:
        for n in names:
            w.add_topic(n, "std_msgs/msg/Float64")
        for i in range(3000):
            log = T0 + i * 1_000_000
            for n in names:
                w.write(n, message_cdr(make_message("vehicle/speed", float(i), log)), log)
    out = tmp_path / "rec10"
    rec = subprocess.Popen(cmd("record", str(out), *names), cwd=ROOT, env=ENV, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)
        play = subprocess.run(cmd("play", str(src), "--wait-for-subscribers", "20", "--quiet"), cwd=ROOT,
                              env=ENV, capture_output=True, text=True, timeout=60)
        assert play.returncode == 0, play.stderr
        time.sleep(1.0)
    finally:
        rec.send_signal(signal.SIGINT)
        rec.communicate(timeout=30)
    r = BagReader(out)
    assert {t: n for t, (_, n) in r.topics().items()} == {"/" + n: 3000 for n in names}
    for n in names[:2]:
        assert [m.message.data for m in r.messages([n])] == [float(i) for i in range(3000)]
