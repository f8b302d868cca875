"""The ``suspension_node`` entry point: says in one line what to install when ROS 2 is missing.

A plain ``pip install tire_start_ros`` (no ``[ros]`` extra) has the model, the bags and the
analysis but no rclpy (contract §6). Importing the node there would end in a traceback; this
wrapper checks first and imports the node only when ROS 2 is present.
"""

from __future__ import annotations

import sys

from tire_start_ros.cli.common import missing_ros

NODE_NAME = "suspension_node"


def main(args: list[str] | None = None) -> int:
    """Start the node (``ros2 run tire_start_ros suspension_node``), or exit 2 without ROS 2."""
    why = missing_ros()
    if why is not None:
        print(f"{NODE_NAME}: error: {why}", file=sys.stderr)
        return 2
    from tire_start_ros.node.suspension_node import main as node_main

    return node_main(args)


if __name__ == "__main__":
    sys.exit(main())
