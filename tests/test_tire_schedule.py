"""The tire's public vectorised API and the node's per-sample schedule (tire/schedule.py): the same
numbers as the per-sample model the node runs."""

from __future__ import annotations

import numpy as np
import pytest

from tire_start_ros.runtime.realtime import RealtimeSuspension
from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.schedule import coefficients_due, sampled_trajectory
from tire_start_ros.tire.warmup import TireWarmup

MS = 1_000_000


def test_the_vectorised_laws_equal_the_per_sample_state():
    wp = WarmupParams.from_values({"speed_dependent_damping": True, "flat_spot_recovery_rise": 3.0,
                                   "tire_heat_capacity": 3.03e3})
    tire = TireWarmup.cold_start(-25.0, 10.0, wp)
    rng = np.random.default_rng(3)
    speeds = np.clip(np.cumsum(rng.normal(0.3, 1.0, 4000)), 0.0, 40.0)
    states, phases, rises = [], [], []
    for v in speeds:
        states.append(tire.step(-25.0, float(v), 0.01))
        phases.append(tire.phase)
        rises.append(tire.max_rise)
    st = np.array(states)
    c1, k1 = tire.coefficients_array(st[:, 0], st[:, 1], speeds)
    assert np.max(np.abs(c1 / st[:, 2] - 1.0)) < 1e-13
    assert np.max(np.abs(k1 / st[:, 3] - 1.0)) < 1e-13
    assert float(tire.stiffness_law(-25.0, 2.0e5)) == pytest.approx(float(tire.stiffness_law(
        np.array([-25.0]), np.array([2.0e5]))[0]), rel=1e-15)
    depth = tire.flat_spot_depth * np.clip(1.0 - np.array(rises) / wp.flat_spot_recovery_rise, 0.0, 1.0)
    height = -depth * tire.flat_spot_shape(np.array(phases))
    assert np.max(np.abs(height - st[:, 4])) < 1e-15
    assert np.min(st[:, 4]) < -0.5 * tire.flat_spot_depth and np.max(st[:, 5]) > 0.0  # a dip was seen


def test_the_sampled_trajectory_is_what_the_realtime_model_holds():
    """The node's model fed a record event by event, and sampled_trajectory over it: the c1, k1
    the integrator holds and the flat spot's road height, per sample, equal."""
    values = {"warmup": True, "coefficient_update_period": 0.02, "tire_heat_capacity": 3.03e3,
              "soak_hours": 0.2, "flat_spot_amplitude": 2e-3}
    model = RealtimeSuspension.from_values(values)
    n = 3000
    stamps = 7 * 10**9 + np.arange(n) * MS + (np.arange(n) % 3) * 1000  # a little jitter
    speed = np.repeat(np.linspace(0.0, 25.0, n // 100), 100)
    model.on_ambient_temperature(-20.0)
    held_c1, held_k1, road = [], [], []
    for k in range(n):
        model.on_speed(float(speed[k]))
        out = model.on_force(int(stamps[k]), 100.0)
        held_c1.append(model.stepper.params.c1)
        held_k1.append(model.stepper.params.k1)
        road.append(out.road_height)
    wp = model.warm_params
    tr = sampled_trajectory(wp, 0.2, 0.02, stamps, np.full(n, -20.0), speed)
    assert np.array_equal(tr.applied_stiffness, held_c1)
    assert np.array_equal(tr.applied_damping, held_k1)
    assert np.array_equal(tr.flat_spot_height, road)
    assert len(set(held_c1)) > 20 and min(road) < 0.0  # the coefficients moved, the dip was applied


def test_coefficients_are_due_every_period_of_stamp_time():
    assert coefficients_due(5, None, 100)
    assert not coefficients_due(99, 0, 100)
    assert coefficients_due(100, 0, 100)
    assert coefficients_due(1, 0, 0)  # 0: every sample
