"""The parameter table (collected from the layers below), ROS 2 parameter files and the typed
settings built from them, shared by the node, the replay and the command line."""
