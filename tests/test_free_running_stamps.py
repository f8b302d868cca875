"""Stamps of a free-running logger: every period jitters, so the stamps wander off any line.

Found from outside (session 25): an exact zero-order-hold simulation at stamps 2 ms ± 0.3 ms apart
(a software loop that sleeps one period after each sample), written by rosbags with float-second
stamps, fitted the true constants at 89.5 / 95.6 % and was called ``unexplained``; with a real
tire stiffness error the recalibration moved four other constants by 3-7 % as well. The loader
resampled the outputs onto the fitted grid (right) but took for each grid point the last input
sample at or before it, so each change of the force acted up to a whole sample late, at random.
Now the input fed to each grid cell is the mean over the cell of the input held from its stamps
(``load._cell_means``). The truth here is scipy's matrix exponential step by step over the real
stamps, not this package's simulator.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm
from test_outside_bags import T0_NS, _types, write_rosbags

from tire_start_ros.analysis.diagnosis import diagnose
from tire_start_ros.analysis.load import _cell_means, load_bag
from tire_start_ros.config.params_file import load_model_params

NORMAL = load_model_params("normal")


def free_running_bag(path, truth, seconds: float = 10.0, rate: float = 500.0, jitter: float = 0.15,
                     seed: int = 4):
    """A bag of ``truth`` driven by a wheel force held from each stamp, the stamps
    t_{k+1} = t_k + (1 + U(−jitter, jitter))/rate (float seconds from a 2023 epoch), x1 and x2 the
    state at each stamp (before that stamp's force acts) plus 1 % white noise."""
    header, stamp_t, float64, vector3, wrench, wrench_stamped, _ = _types()
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    periods = (1.0 + rng.uniform(-jitter, jitter, n)) / rate
    t = np.concatenate([[0.0], np.cumsum(periods[:-1])])
    steps = np.repeat(rng.normal(0.0, 800.0, n // 10 + 1), 10)[:n]  # N, a new level every 10 samples
    force = steps + 150.0 * rng.standard_normal(n)
    m1, m2, c1 = truth.wheel_mass, truth.body_mass, truth.tire_stiffness
    c2, k1, k2 = truth.suspension_stiffness, truth.tire_damping, truth.suspension_damping
    aug = np.zeros((5, 5))  # [x1, v1, x2, v2, F]: the seed's two masses, the force on the wheel
    aug[0, 1] = aug[2, 3] = 1.0
    aug[1, :5] = -(c1 + c2) / m1, -(k1 + k2) / m1, c2 / m1, k2 / m1, 1.0 / m1
    aug[3, :4] = c2 / m2, k2 / m2, -c2 / m2, -k2 / m2
    x, y = np.zeros(4), np.zeros((n, 2))
    for k in range(n):
        y[k] = x[0], x[2]
        if k + 1 < n:
            e = expm(aug * (t[k + 1] - t[k]))
            x = e[:4, :4] @ x + e[:4, 4] * force[k]
    y += 0.01 * np.std(y, axis=0) * rng.standard_normal(y.shape)
    events = []
    for k in range(n):
        ns = T0_NS + int(round(t[k] * 1e9))
        stamp = float(ns) * 1e-9  # float seconds, as a Python logger keeps them
        sec = int(stamp)
        head = header(stamp=stamp_t(sec=sec, nanosec=int(round((stamp - sec) * 1e9)) % 1_000_000_000),
                      frame_id="")
        msg = wrench_stamped(header=head, wrench=wrench(force=vector3(x=0.0, y=0.0, z=float(force[k])),
                                                        torque=vector3(x=0.0, y=0.0, z=0.0)))
        events += [("/wheel/force", ns, wrench_stamped.__msgtype__, msg),
                   ("/measured/x1", ns, float64.__msgtype__, float64(data=float(y[k, 0]))),
                   ("/measured/x2", ns, float64.__msgtype__, float64(data=float(y[k, 1])))]
    return write_rosbags(path, events)


def test_cell_means_are_the_held_input_averaged_over_each_cell():
    stamps, values, cells = np.array([0.0, 1.0, 2.5, 3.0, 3.2]), np.array([1.0, 2, 3, 4, 5]), np.arange(6.0)
    assert _cell_means(stamps, values, cells, 0.0) == pytest.approx([1, 2, 2.5, 4.8, 5, 5])
    assert _cell_means(stamps + 0.5, values, cells, 0.0) == pytest.approx([0.5, 1.5, 2, 3.8, 5, 5])


def test_a_free_running_logger_of_the_seed_model_is_none(tmp_path):
    data = load_bag(free_running_bag(tmp_path / "bag", NORMAL))
    assert any("stamps not uniform" in n for n in data.notes), data.notes  # the path under test
    d = diagnose(data, NORMAL)
    assert d.cause == "none", (d.cause, d.detail)
    assert min(d.baseline.fit_percent.values()) > 98.5, d.baseline.fit_percent


def test_a_free_running_logger_of_a_stiffer_tire_moves_the_tire_stiffness_only(tmp_path):
    truth = replace(NORMAL, tire_stiffness=1.15 * NORMAL.tire_stiffness)
    d = diagnose(load_bag(free_running_bag(tmp_path / "bag", truth, seed=5)), NORMAL)
    assert d.cause == "parameter_mismatch", (d.cause, d.detail)
    moved = d.detail.to_json()["moved"]
    assert list(moved) == ["tire_stiffness"], moved
    assert d.recalibrated.params.tire_stiffness == pytest.approx(truth.tire_stiffness, rel=0.01)
