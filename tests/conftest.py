"""Shared test set-up: a DDS domain of this session's own, and the presets."""

from __future__ import annotations

import os
import random

import pytest

# Every test session gets its own ROS_DOMAIN_ID (0..101 are valid for Fast DDS on Linux) and
# discovery on localhost only, so parallel runs on one machine never see each other's topics.
if "TIRE_START_TEST_DOMAIN" not in os.environ:
    os.environ["TIRE_START_TEST_DOMAIN"] = str(random.SystemRandom().randint(1, 101))
os.environ["ROS_DOMAIN_ID"] = os.environ["TIRE_START_TEST_DOMAIN"]
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


@pytest.fixture(params=["adverse", "normal", "quanser_rig"])
def preset_params(request):
    from tire_start_ros.config.params_file import load_model_params

    return load_model_params(request.param)


@pytest.fixture(scope="module")
def ros_context():
    """rclpy's default context for a module of node tests (``pytestmark = usefixtures(...)``)."""
    rclpy = pytest.importorskip("rclpy")
    owned = not rclpy.ok()  # another module may have initialised the default context already
    if owned:
        rclpy.init()
    yield
    if owned:
        rclpy.try_shutdown()
