"""The real-time layer: the sample-by-sample model, its output table and the offline replay.

Rank 3 (README, "Package layout"): built on model, tire, bags and config; no ROS.
"""
