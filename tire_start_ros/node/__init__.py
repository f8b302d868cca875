"""The real-time ROS 2 node ``suspension_node`` (issue 4): a thin rclpy adapter around
:class:`tire_start_ros.runtime.realtime.RealtimeSuspension`.

Started with ``ros2 run tire_start_ros suspension_node`` or ``python -m tire_start_ros.node.suspension_node``.
"""

import os as _os

# The node's matrices are 4x4: BLAS worker threads only cost CPU (OpenBLAS threads spin after each
# call) and compete with the callbacks. Set before numpy is imported by the model; an explicit
# environment setting wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
