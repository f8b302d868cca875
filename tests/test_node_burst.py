"""suspension_node under a burst of 10x its nominal input rate for 5 s (issue 7), across processes.

The node runs as `ros2 run` starts it (adverse preset, default sensor-data QoS, recording on). This
process sends wheel/force at 1 kHz, then at 10 kHz for 5 s, then at 1 kHz again, with wall-clock
stamps (so the node's lag is real queueing delay), and watches /diagnostics and suspension/x1.
Asserted: the node stays up; /diagnostics reports the overload during the burst; it reports no
overload once the burst has drained; outputs keep coming after it (in the bag); the bag holds every output the
node reported publishing, and the overload reports too.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from node_helpers import NodeProcess, diag_values, wait_for  # noqa: E402

NOMINAL_HZ = 1000.0
BURST_HZ = 10 * NOMINAL_HZ
BEFORE_S, BURST_S, AFTER_S = 2.0, 5.0, 5.0
AFTER_MAX_S = 40.0  # the longest the nominal stream goes on after the burst, waiting for recovery


class Driver:
    """Publishes wheel/force at a given rate with wall-clock stamps, spinning between batches."""

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import Temperature

        self.node = rclpy.create_node(f"burst_test_{os.getpid()}")
        self.force_pub = self.node.create_publisher(WrenchStamped, "wheel/force", qos_profile_sensor_data)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.temp_pub = self.node.create_publisher(Temperature, "ambient/temperature", reliable)
        self.diagnostics: list[tuple[float, object]] = []  # (monotonic receive time, DiagnosticArray)
        self.subs = [
            self.node.create_subscription(DiagnosticArray, "/diagnostics",
                                          lambda m: self.diagnostics.append((time.monotonic(), m)), 100),
        ]
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.msg = WrenchStamped()
        self.sent = 0

    def spin(self) -> None:
        self.executor.spin_once(timeout_sec=0.005)

    def stream(self, rate: float, seconds: float) -> tuple[float, float]:
        """Send at ``rate`` for ``seconds``; returns (start, achieved rate)."""
        start = time.monotonic()
        sent = 0
        while (now := time.monotonic()) - start < seconds:
            due = min(int((now - start) * rate) + 1, sent + 500)
            while sent < due:
                self.msg.header.stamp.sec, self.msg.header.stamp.nanosec = divmod(time.time_ns(), 10**9)
                self.msg.wrench.force.z = 1000.0 if (self.sent // 500) % 2 else -1000.0
                self.force_pub.publish(self.msg)
                sent += 1
                self.sent += 1
            self.executor.spin_once(timeout_sec=0.0)
            time.sleep(0.0005)
        return start, sent / (time.monotonic() - start)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


pytestmark = pytest.mark.usefixtures("ros_context")


def _timing(arr) -> tuple[object, dict[str, str]]:
    return diag_values(arr, ": timing")


def test_burst_of_ten_times_the_rate_is_reported_and_the_node_recovers(tmp_path: Path):
    from sensor_msgs.msg import Temperature

    from tire_start_ros.bags.reader import BagReader

    bag = tmp_path / "burst_bag"
    proc = NodeProcess(tmp_path, f"record:={bag}")
    d = Driver()
    try:
        def up() -> bool:
            assert proc.proc.poll() is None, f"node exited:\n{proc.text()}"
            return (d.force_pub.get_subscription_count() > 0 and d.temp_pub.get_subscription_count() > 0
                    and all(s.get_publisher_count() > 0 for s in d.subs))
        wait_for(up, d.spin, 30.0, "the node to come up")
        d.temp_pub.publish(Temperature(temperature=-30.0))

        _, nominal = d.stream(NOMINAL_HZ, BEFORE_S)
        burst_start, burst = d.stream(BURST_HZ, BURST_S)
        burst_end, burst_end_wall_ns = time.monotonic(), time.time_ns()
        assert proc.proc.poll() is None, f"the node died in the burst:\n{proc.text()}"
        d.stream(NOMINAL_HZ, AFTER_S)
        # Beside make test's other workers the node may get less than a core and drain its queue
        # later (found once: every sample still 83 ms late 3 s after the burst): the nominal stream
        # goes on, a second at a time, until the last two reports are fresh and clear, for at most
        # AFTER_MAX_S; a node that does not recover still fails the assertions below.
        def clear() -> bool:  # (found again, session 28: clear, but one period's max lag 106 ms)
            late = [_timing(a) for t, a in d.diagnostics if t > burst_end + 3.0]
            return len(late) >= 2 and all(s.level == b"\x00" and float(v["max lag in period (ms)"]) < 100.0
                                          for s, v in late[-2:])
        while not clear() and time.monotonic() - burst_end < AFTER_MAX_S:
            d.stream(NOMINAL_HZ, 1.0)
        after_end = time.monotonic()
        wait_for(lambda: d.diagnostics and d.diagnostics[-1][0] > time.monotonic() - 0.1, d.spin, 5.0,
                 "a fresh /diagnostics")
        assert proc.proc.poll() is None, f"the node died after the burst:\n{proc.text()}"
        print(f"sent {d.sent}: nominal {nominal:.0f} Hz, burst {burst:.0f} Hz")
        assert burst >= 6 * nominal, f"the test could only send {burst:.0f} Hz against {nominal:.0f} Hz"

        during = [(t, a) for t, a in d.diagnostics if burst_start + 1.0 < t < burst_end + 0.5]
        reports = [_timing(a) for _, a in during]
        overloaded = [(s, v) for s, v in reports if s.level == b"\x01" and "overloaded" in s.message]
        # At least the first reports of the burst: once burst periods are most of the rate history
        # the burst is the usual rate, and a node that keeps up (46 us a sample here) is then fine.
        assert len(overloaded) >= 2, [s.message for s, _ in reports]
        assert reports[0][0].level == b"\x01" and "overloaded" in reports[0][0].message, reports[0][0]
        assert all(v["overloaded"].startswith("yes") for _, v in overloaded)

        # recovered: the last two reports (>= 3 s after the burst) see no overload, lag below max_lag
        tail = [a for t, a in d.diagnostics if burst_end + 3.0 < t <= after_end]
        assert len(tail) >= 2, len(tail)
        for arr in tail[-2:]:
            status, values = _timing(arr)
            assert status.level == b"\x00", status.message
            assert values["overloaded"] == "no"
            assert float(values["max lag in period (ms)"]) < 100.0, values
            assert int(values["overload periods"]) >= len(overloaded)
        _, inputs = diag_values(tail[-1], ": inputs")
        assert float(inputs["wheel/force rate (Hz)"]) == pytest.approx(nominal, rel=0.3)
        published = int(diag_values(tail[-1], ": samples")[1]["published"])
    finally:
        d.close()
        code = proc.stop(signal.SIGINT)
    assert code == 0, proc.text()

    r = BagReader(bag)
    assert r.warnings == [], r.warnings
    topics = r.topics()
    x1 = next(v for k, v in topics.items() if k.endswith("suspension/x1"))[1]
    forces = next(v for k, v in topics.items() if k.endswith("wheel/force"))[1]
    assert published <= x1 <= forces <= d.sent  # nothing published was lost from the bag
    x1_topic = next(k for k in topics if k.endswith("suspension/x1"))
    after = [m for m in r.raw_messages([x1_topic]) if m.log_time_ns > burst_end_wall_ns + 2 * 10**9]
    assert len(after) > 0.5 * NOMINAL_HZ * (AFTER_S - 2.0)  # outputs kept coming after the burst
    diag_topic = next(k for k in topics if k.endswith("diagnostics"))
    texts = [s.message for m in r.messages([diag_topic]) for s in m.message.status]
    assert any(t.startswith("overloaded") for t in texts)


def test_sigint_while_overloaded_exits_cleanly_with_a_finalised_bag(tmp_path: Path):
    """SIGINT while the node is still working through a 5 kHz backlog: rclpy shuts the context
    down between (or inside) callbacks; the node exits 0 without a traceback and finalises the bag."""
    from sensor_msgs.msg import Temperature

    from tire_start_ros.bags.reader import BagReader

    bag = tmp_path / "sigint_bag"
    proc = NodeProcess(tmp_path, f"record:={bag}")
    d = Driver()
    try:
        wait_for(lambda: d.force_pub.get_subscription_count() > 0 and d.temp_pub.get_subscription_count() > 0,
                 d.spin, 30.0, "the node to come up")
        d.temp_pub.publish(Temperature(temperature=-30.0))
        d.stream(NOMINAL_HZ, 0.5)
        d.stream(5 * NOMINAL_HZ, 1.5)
        proc.proc.send_signal(signal.SIGINT)
        d.stream(5 * NOMINAL_HZ, 0.5)  # still arriving while it shuts down
    finally:
        d.close()
        code = proc.stop(signal.SIGINT)
    assert code == 0, proc.text()
    assert "Traceback" not in proc.text() and "finalised" in proc.text(), proc.text()
    r = BagReader(bag)
    assert r.warnings == [], r.warnings
    assert next(v for k, v in r.topics().items() if k.endswith("suspension/x1"))[1] > 500
