"""tire_start_ros: a quarter car whose tire warms up, as a model core, a ROS 2 node, bag tools and
an analysis.

The numerical core (:mod:`tire_start_ros.model`, :mod:`tire_start_ros.tire`) imports no ROS.
"""

__version__ = "0.1.0"
