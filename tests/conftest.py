"""Shared test set-up: a DDS domain of this session's own, and the presets."""

from __future__ import annotations

import os
import random

import pytest

# Every test session gets its own ROS_DOMAIN_ID (0..101 are valid for Fast DDS on Linux) and
# discovery on localhost only, so parallel runs on one machine never see each other's topics.
# The session's random base domain is chosen once (by the xdist controller when there is one) and
# inherited by the workers; each worker then takes base + 2 * its index, so two workers never share
# a domain, and the domain just above each worker's (test_monitor's "nobody here" domain) is free too.
DOMAINS = range(1, 102)
if "TIRE_START_TEST_DOMAIN" not in os.environ:
    os.environ["TIRE_START_TEST_DOMAIN"] = str(random.SystemRandom().choice(DOMAINS))


def session_domain(base: int, worker: str | None) -> int:
    """This process's ROS_DOMAIN_ID: ``base`` itself without xdist, else base + 2 * the worker's
    index (gw0, gw1, ...), wrapped into 1..101."""
    index = int(worker.removeprefix("gw")) if worker and worker.startswith("gw") else 0
    return DOMAINS[(base - DOMAINS[0] + 2 * index) % len(DOMAINS)]


os.environ["ROS_DOMAIN_ID"] = str(session_domain(int(os.environ["TIRE_START_TEST_DOMAIN"]),
                                                 os.environ.get("PYTEST_XDIST_WORKER")))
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


# Modules whose module- or session-scoped fixtures are costly or one of a kind (a fleet diagnosed on
# a Dask cluster whose worker a test kills, four node processes, a venv or a prefix install, the
# node under `ros2 run`, chromium installed with apt-get): under `pytest -n 2 --dist loadgroup`
# (make test) each runs on one worker only, so its fixtures are built once and never twice at once.
ONE_WORKER_MODULES = ("test_fleet", "test_fleet_html", "test_four_corners", "test_install_layout",
                      "test_plain_install", "test_ros2cli")


def pytest_collection_modifyitems(config, items):
    for item in items:
        module = item.module.__name__.rpartition(".")[2] if item.module is not None else ""
        if module in ONE_WORKER_MODULES:
            item.add_marker(pytest.mark.xdist_group(module))
