"""The analysis: what the constant-coefficient model gets wrong on measured data, and why (no ROS)."""
