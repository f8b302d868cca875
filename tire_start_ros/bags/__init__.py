"""rosbag2-compatible MCAP bags (contract §3): writer, reader, schemas, QoS and the topic table.

This is ROS adapter code: it needs rclpy and the message packages, plus ``mcap`` and
``mcap-ros2-support``. The numerical core never imports it.
"""

from tire_start_ros.bags.reader import BagError, BagMessage, BagReader, sample_time_ns
from tire_start_ros.bags.writer import BagWriteError, BagWriter

__all__ = ["BagError", "BagMessage", "BagReader", "BagWriteError", "BagWriter", "sample_time_ns"]
