"""The yardstick of bench/bench_node.py: a plain rclpy relay, the least a Python ROS 2 node can do.

    python -m bench.relay_node [--ros-args -r __ns:=/front_left]   # COUNT_FILE in $RELAY_COUNT_FILE

``rclpy.spin`` (the default SingleThreadedExecutor), one subscription to ``wheel/force``
(geometry_msgs/WrenchStamped, the node's own input QoS: sensor-data reliability and durability,
depth 1000), each message republished once, as it came, on ``suspension/tire_wrench`` (reliable,
depth 10: the node's output QoS). That is one take, one deserialisation, one serialisation and
one publish per sample, with no model, no other outputs, no recording and no diagnostics. On
SIGINT it writes how many messages it received to ``$RELAY_COUNT_FILE`` (the drop count).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data


class Relay(Node):
    """wheel/force -> suspension/tire_wrench, one message out per message in."""

    def __init__(self) -> None:
        super().__init__("suspension_node")  # the node's name, so namespaces resolve alike
        in_qos = QoSProfile(depth=1000)
        in_qos.history = qos_profile_sensor_data.history
        in_qos.reliability = qos_profile_sensor_data.reliability
        in_qos.durability = qos_profile_sensor_data.durability
        self.received = 0
        self._pub = self.create_publisher(WrenchStamped, "suspension/tire_wrench",
                                          QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(WrenchStamped, "wheel/force", self._on_force, in_qos)

    def _on_force(self, msg: WrenchStamped) -> None:
        self.received += 1
        self._pub.publish(msg)


def write_count(received: int) -> None:
    """How many messages came in, to ``$RELAY_COUNT_FILE`` (bench_node's drop count)."""
    out = os.environ.get("RELAY_COUNT_FILE")
    if out:
        Path(out).write_text(str(received))


def main() -> int:
    rclpy.init(args=sys.argv)
    node = Relay()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        write_count(node.received)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
