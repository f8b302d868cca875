"""One record through the node (in process, real rclpy), the replay and the analysis: the same x1, x2
to 1e-9 m, with the warm-up on and non-default warm-up settings read from a parameter file.

The record: 3 s at 1 kHz from a cold start at −30 °C, a speed profile (held at 10 Hz) and a wheel
force. The file changes the heat capacity (a tire that warms within the record and cools within
minutes), the soak (shorter than it takes to cool fully, so the start temperature and the flat
spot's set depth depend on it), the flat spot's depth and recovery, the coefficient update period
and c1. The analysis reads the same file
and the bag the replay read (``tire-start diagnose``'s loading), and simulates the ``tire_warmup``
effect at its neutral parameters (the laws of tire/ exactly) together with the flat spot as the node
applies it: the same tire code (tire/schedule.py), the same discretisation and step.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from node_helpers import Harness  # noqa: E402

from tire_start_ros.analysis.effects import FlatSpotEffect, TireWarmupEffect, combined  # noqa: E402
from tire_start_ros.bags import cdr  # noqa: E402
from tire_start_ros.bags.reader import BagReader  # noqa: E402
from tire_start_ros.bags.topics import message_value  # noqa: E402
from tire_start_ros.bags.writer import BagWriter  # noqa: E402
from tire_start_ros.cli.diagnose import load_data  # noqa: E402
from tire_start_ros.config.params_file import load_params_file  # noqa: E402
from tire_start_ros.config.settings import settings_from_values  # noqa: E402
from tire_start_ros.runtime.replay import replay  # noqa: E402
from tire_start_ros.tire.parameters import WarmupParams  # noqa: E402

MS = 1_000_000
T0 = 5_000_000_000  # first force stamp, ns
N = 3000  # samples at 1 kHz
SPEED_EVERY = 100  # samples: the speed is logged at 10 Hz
AMBIENT_C = -30.0
DEFAULTS = WarmupParams.from_values()
SETTINGS = {  # all differ from the defaults
    "tire_heat_capacity": DEFAULTS.tire_heat_capacity / 1000.0,  # warms within the record
    "soak_hours": 0.001,  # 3.6 s: about the parked cooling time of this light tire
    "flat_spot_amplitude": 1.0e-3,
    "flat_spot_recovery_rise": 8.0,
    "coefficient_update_period": 0.05,
    "tire_stiffness": 1.6e6,
}

pytestmark = pytest.mark.usefixtures("ros_context")


def _record() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps (ns), wheel force (N) and the speed held at each sample (m/s)."""
    k = np.arange(N)
    t = k * 1e-3
    rng = np.random.default_rng(12)
    force = (400.0 * np.sin(2 * math.pi * 2.3 * t) + 200.0 * np.sin(2 * math.pi * 17.0 * t)
             + 50.0 * rng.standard_normal(N))
    held_t = (k // SPEED_EVERY) * SPEED_EVERY * 1e-3
    speed = np.round(np.clip(12.0 * (held_t - 0.4), 0.0, 25.0), 3)
    return T0 + k * MS, force, speed


def _params_file(path) -> dict:
    values = {**load_params_file("normal"), "warmup": True, **SETTINGS}
    path.write_text(yaml.safe_dump({"suspension_node": {"ros__parameters": values}}))
    return load_params_file(path)


def _write_bag(path, stamps, force, speed) -> None:
    """The record as a bag: ambient before the first sample, each new speed half a sample before
    the force it holds for, measured/x1, x2 (zeros: the analysis's loader wants an output)."""
    with BagWriter(path, wall_clock=False) as w:
        for topic, type_name in (("ambient/temperature", "sensor_msgs/msg/Temperature"),
                                 ("vehicle/speed", "std_msgs/msg/Float64"),
                                 ("wheel/force", "geometry_msgs/msg/WrenchStamped"),
                                 ("measured/x1", "std_msgs/msg/Float64"),
                                 ("measured/x2", "std_msgs/msg/Float64")):
            w.add_topic(topic, type_name)
        w.write("ambient/temperature", cdr.temperature(T0 - MS, AMBIENT_C), T0 - MS)
        for k in range(N):
            s = int(stamps[k])
            if k % SPEED_EVERY == 0:
                w.write("vehicle/speed", cdr.float64(float(speed[k])), s - MS // 2)
            w.write("wheel/force", cdr.wrench_stamped(s, float(force[k])), s)
            w.write("measured/x1", cdr.float64(0.0), s)
            w.write("measured/x2", cdr.float64(0.0), s)


def _node(values, stamps, force, speed) -> np.ndarray:
    h = Harness(values)
    try:
        h.temperature(AMBIENT_C, T0 - MS)
        h.wait(lambda: h.node.model.ambient_c == AMBIENT_C, what="the ambient temperature")
        for a in range(0, N, SPEED_EVERY):  # a new speed must reach the node before the next force
            v = float(speed[a])
            h.value("vehicle/speed", v)
            h.wait(lambda v=v: h.node.model.speed == v, what=f"speed {v}")
            b = min(N, a + SPEED_EVERY)
            h.forces([(int(stamps[k]), float(force[k])) for k in range(a, b)])
        h.settle_outputs(N, "suspension/x2")
        return np.column_stack([[m.data for m in h.got["suspension/x1"]],
                                [m.data for m in h.got["suspension/x2"]]])
    finally:
        h.close()


def _read(path, topic: str) -> np.ndarray:
    return np.array([message_value(topic, m.message) for m in BagReader(path).messages([topic])])


def test_node_replay_and_analysis_agree_to_1e_9_with_warmup_settings_from_a_file(tmp_path):
    values = _params_file(tmp_path / "params.yaml")
    stamps, force, speed = _record()
    bag = tmp_path / "record"
    _write_bag(bag, stamps, force, speed)

    node = _node(values, stamps, force, speed)

    replay(bag, settings_from_values(values), tmp_path / "replayed")
    replayed = np.column_stack([_read(tmp_path / "replayed", "suspension/x1"),
                                _read(tmp_path / "replayed", "suspension/x2")])

    args = argparse.Namespace(bag=bag, validate=None, params=str(tmp_path / "params.yaml"), namespace=None)
    params, data, _ = load_data(args)
    assert data.n == N and data.soak_hours == SETTINGS["soak_hours"]
    assert np.array_equal(data.speed, speed) and np.array_equal(data.force, force)
    warm = combined([TireWarmupEffect(node_update_period=values["coefficient_update_period"]),
                     FlatSpotEffect(node_schedule=True)])
    theta = warm.neutral(data)
    analysis = warm.simulate(params, data, theta, warm.prepare(data, params))

    assert node.shape == replayed.shape == analysis.shape == (N, 2)
    assert np.max(np.abs(node)) > 1e-4  # the force moved the wheel
    print(f"max |replay - node| {np.max(np.abs(replayed - node)):.2e} m, max |analysis - node| "
          f"{np.max(np.abs(analysis - node)):.2e} m, max |x| {np.max(np.abs(node)):.2e} m")
    assert np.max(np.abs(replayed - node)) <= 1e-9
    assert np.max(np.abs(analysis - node)) <= 1e-9

    # The warm-up mattered: the tire warmed, the flat spot faded, and each setting of the file
    # changes the answer far beyond the tolerance (the analysis reads them all).
    tire = warm.effects[0]._compute(data, 1.0)
    assert tire["temperature"][-1] - tire["temperature"][0] > 5.0
    constant = warm.simulate(params, data, np.array([0.0, 1.0, 0.0, theta[3]]), warm.prepare(data, params))
    assert np.max(np.abs(constant - node)) > 1e-6
    for name in ("tire_heat_capacity", "soak_hours", "flat_spot_amplitude", "flat_spot_recovery_rise"):
        default = DEFAULTS.as_dict().get(name, 10.0)  # soak_hours: the node's default 10 h
        if name == "soak_hours":
            other = dataclasses.replace(data, soak_hours=default)
        else:
            other = dataclasses.replace(data, warmup=data.warmup.replace(**{name: default}))
        y = warm.simulate(params, other, warm.neutral(other), warm.prepare(other, params))
        print(f"{name} at its default: max |analysis - node| {np.max(np.abs(y - node)):.2e} m")
        assert np.max(np.abs(y - node)) > 1e-7, name
    coarse = combined([TireWarmupEffect(node_update_period=0.1), FlatSpotEffect(node_schedule=True)])
    y = coarse.simulate(params, data, theta, coarse.prepare(data, params))
    assert np.max(np.abs(y - node)) > 1e-8  # the update period is the file's
