"""Tire warm-up: temperature, pressure, stiffness and damping over a cold start (no ROS)."""
