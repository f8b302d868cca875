"""The bundled bags are what bags/make_bags.py makes, small, and of the contract's types."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from tire_start_ros.bags import BagReader  # noqa: E402

BAGS = Path(__file__).resolve().parents[1] / "bags"


def _make_bags():
    spec = importlib.util.spec_from_file_location("make_bags", BAGS / "make_bags.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.skipif(not (BAGS / "cold_start_drive").is_dir(), reason="bundled bag not generated")
def test_cold_start_drive_is_reproducible(tmp_path):
    bundled = BagReader(BAGS / "cold_start_drive")
    assert bundled.warnings == []
    size = sum(p.stat().st_size for p in (BAGS / "cold_start_drive").iterdir())
    assert size < 5_000_000
    assert {t: ty for t, (ty, _) in bundled.topics().items()} == {
        "/wheel/force": "geometry_msgs/msg/WrenchStamped",
        "/ambient/temperature": "sensor_msgs/msg/Temperature",
        "/vehicle/speed": "std_msgs/msg/Float64"}
    temps = {m.message.temperature for m in bundled.messages(["ambient/temperature"])}
    assert temps == {-30.0}
    speeds = [m.message.data for m in bundled.messages(["vehicle/speed"])]
    assert speeds[0] == 0.0 and max(speeds) == pytest.approx(25.0)
    fresh = _make_bags().cold_start_drive(tmp_path)
    a = list(BagReader(fresh).raw_messages())
    b = list(bundled.raw_messages())
    assert a == b  # same topics, times and payload bytes
