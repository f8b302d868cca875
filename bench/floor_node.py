"""The floor of bench/bench_node.py: the DDS work of suspension_node's per-sample outputs, and nothing else.

    python -m bench.floor_node [--ros-args -r __ns:=/front_left]   # COUNT_FILE in $RELAY_COUNT_FILE
    FLOOR_TOPICS=suspension/tire_wrench python -m bench.floor_node   # fewer outputs (comma-separated)

What the contract makes every sample cost in rclpy, whatever the model: one raw take of
``wheel/force`` (the node's input QoS) and the five per-sample outputs (contract §2: x1, x2, the two
wrenches, ``suspension/state``; the node's output QoS) published raw, with the node's own executor
(rclpy's C++ EventsExecutor, polled by ``spin_once`` as the node's main loop does). The payloads
are made once: the wrenches are the input's bytes as received (so ``tire_wrench`` carries the
sample's stamp, as the listener needs), x1, x2 and the state fixed messages. No model, no parsing,
no recording, no diagnostics, no timers. suspension_node's CPU less this floor's is what the
node's own code costs; this floor against the relay's is what no code of the node can remove
(issue 15, goal 1).
"""

from __future__ import annotations

import os
import sys

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from bench.relay_node import write_count
from tire_start_ros.node.qos import input_qos, output_qos
from tire_start_ros.runtime.outputs import PER_SAMPLE_TOPICS

FIXED = {
    "suspension/x1": serialize_message(Float64(data=-1.0e-3)),
    "suspension/x2": serialize_message(Float64(data=-2.0e-3)),
    "suspension/state": serialize_message(JointState(name=["x1", "x2"], position=[0.0, 0.0],
                                                     velocity=[0.0, 0.0], effort=[0.0, 0.0])),
}
TYPES = {"suspension/x1": Float64, "suspension/x2": Float64, "suspension/tire_wrench": WrenchStamped,
         "suspension/strut_wrench": WrenchStamped, "suspension/state": JointState}


class Floor(Node):
    """wheel/force -> the five per-sample outputs, raw bytes in and out."""

    def __init__(self) -> None:
        super().__init__("suspension_node")  # the node's name, so namespaces resolve alike
        self.received = 0
        out_qos = output_qos("reliable", 10)
        topics = os.environ.get("FLOOR_TOPICS", ",".join(PER_SAMPLE_TOPICS)).split(",")
        pubs = {t: self.create_publisher(TYPES[t], t, out_qos) for t in topics}
        self._out = [(pubs[t].handle.publish_raw, FIXED.get(t)) for t in topics]
        self.create_subscription(WrenchStamped, "wheel/force", self._on_force, input_qos("sensor_data", 1000),
                                 raw=True)

    def _on_force(self, data: bytes) -> None:
        self.received += 1
        for publish, fixed in self._out:
            publish(data if fixed is None else fixed)


def main() -> int:
    rclpy.init(args=sys.argv)
    node = Floor()
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        write_count(node.received)
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
