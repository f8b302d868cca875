"""rosbag2-compatible MCAP bags (contract §3): writer, reader, schemas, QoS and the topic table.

Bytes in, bytes out: it needs ``mcap`` and ``mcap-ros2-support``, never rclpy or a message package
(message objects are :mod:`tire_start_ros.node.messages`'). It knows nothing of the model.
"""

from tire_start_ros.bags.reader import BagError, BagMessage, BagReader, sample_time_ns
from tire_start_ros.bags.writer import BagWriteError, BagWriter

__all__ = ["BagError", "BagMessage", "BagReader", "BagWriteError", "BagWriter", "sample_time_ns"]
