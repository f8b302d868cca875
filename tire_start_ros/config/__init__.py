"""Parameter schema and ROS 2 parameter files, shared by the node and the command line."""
