"""Four corners of one car: four suspension_node processes in /front_left, /front_right, /rear_left,
/rear_right, sharing /ambient/temperature and /vehicle/speed.

    ros2 launch tire_start_ros vehicle.launch.py
    ros2 launch tire_start_ros vehicle.launch.py params_file:=my_car.yaml record_dir:=/tmp/drive1

Each corner subscribes to its own ``<corner>/wheel/force`` (and road/height, actuator force) and
publishes ``<corner>/suspension/x1`` ...; the vehicle-level inputs are remapped to one absolute topic
each. The corner table is :mod:`tire_start_ros.node.vehicle` (plain data, no ROS imports), so a test
can turn the same description into command lines; ``launch`` and ``launch_ros`` are imported only
inside the functions that build the launch description.
"""

from __future__ import annotations

import os
from typing import Any

from tire_start_ros.node.vehicle import LAUNCH_ARGUMENTS, PACKAGE, CornerNode, corner_nodes


def default_params_file() -> str:
    """The installed per-corner parameter file, share/tire_start_ros/msg_config/vehicle.yaml."""
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory(PACKAGE), "msg_config", "vehicle.yaml")


def describe(params_file: str = "", record_dir: str = "", use_sim_time: str = "false",
             corners: str = "") -> list[CornerNode]:
    """The nodes this launch file starts for these launch-argument values (defaults: LAUNCH_ARGUMENTS)."""
    defaults = {name: default for name, default, _ in LAUNCH_ARGUMENTS}
    return corner_nodes(params_file or default_params_file(), record_dir, use_sim_time,
                        corners or defaults["corners"])


def _launch_nodes(context: Any) -> list[Any]:
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in LAUNCH_ARGUMENTS}
    return [Node(package=c.package, executable=c.executable, name=c.name, namespace=c.namespace,
                 parameters=c.parameters(), remappings=list(c.remappings), output="screen")
            for c in describe(**values)]


def generate_launch_description() -> Any:
    from launch import LaunchDescription  # noqa: I001 - ROS's launch, not this repo's launch/ folder
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in LAUNCH_ARGUMENTS),
        OpaqueFunction(function=_launch_nodes),
    ])
