"""Causes that fit only with a car that is not this one are not named (fit.unphysical, session 19).

Found from outside: a damper whose force lags the strut's velocity by 10 ms (a Maxwell element: the
damper in series with a compliance, outside the library) was named ``sensor_delay`` +
``sensor_gain`` with the body at 0.133 × its mass and the suspension spring at 0.136 ×, each pinned
by the data to about 1 %. The truth here is scipy.signal.lsim of the five-state linear system, not
this package's simulator.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

from tire_start_ros.analysis.diagnosis import diagnose, fit
from tire_start_ros.analysis.diagnosis.choose import UNEXPLAINED
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES, QuarterCarParams
from tire_start_ros.testing import synth

ADVERSE = load_model_params("adverse")


def lagging_damper(p: QuarterCarParams, seed: int, rate: float, duration: float, tau: float,
                   noise: float = 0.015):
    """The generator's inputs (taken as linear between samples) through the quarter car whose damper
    force f relaxes to k2 (v1 − v2) with time constant ``tau`` (df/dt = (k2 (v1 − v2) − f)/tau);
    states [x1, v1, x2, v2, f], inputs [F, zr, dzr/dt, Fa]; white noise of ``noise`` × each output's
    RMS."""
    d = synth.generate("none", 0.0, seed, duration, rate, p).data
    m1, m2, c1, c2 = p.wheel_mass, p.body_mass, p.tire_stiffness, p.suspension_stiffness
    k1, k2 = p.tire_damping, p.suspension_damping
    A = np.array([[0, 1, 0, 0, 0],
                  [-(c1 + c2) / m1, -k1 / m1, c2 / m1, 0, -1 / m1],
                  [0, 0, 0, 1, 0],
                  [c2 / m2, 0, -c2 / m2, 0, 1 / m2],
                  [0, k2 / tau, 0, -k2 / tau, -1 / tau]])
    B = np.array([[0, 0, 0, 0], [1 / m1, c1 / m1, k1 / m1, -1 / m1], [0, 0, 0, 0], [0, 0, 0, 1 / m2],
                  [0, 0, 0, 0]])
    C = np.array([[1.0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0]])
    u = d.inputs
    U = np.column_stack([u[:, 0], u[:, 1], np.gradient(u[:, 1], d.dt), u[:, 2]])
    y = signal.lsim((A, B, C, np.zeros((2, 4))), U, d.t - d.t[0], interp=True)[1]
    y = y + noise * y.std(axis=0) * np.random.default_rng(seed + 7).standard_normal(y.shape)
    return replace(d, x1=y[:, 0], x2=y[:, 1])


def test_a_damper_that_lags_its_velocity_is_unexplained_not_a_delay():
    """Without the rule this record is named ``sensor_delay`` + ``sensor_gain`` (a delay of 0.11 ms,
    z 6.8) with the body at 0.129 × its mass (seeds 6 and 7: ``damper_asymmetry``,
    ``progressive_stiffness``, each with the body at 0.13 ×); with it, the verdict says what the
    candidates would need."""
    d = diagnose(lagging_damper(ADVERSE, seed=5, rate=100.0, duration=12.0, tau=0.010), ADVERSE)
    assert d.cause == UNEXPLAINED and d.causes == [], (d.cause, d.causes)
    detail = d.detail.to_json()
    needs = detail["unphysical_constants"]
    assert needs and set(needs) <= set(fit.ANCHORED), needs
    assert needs["body_mass"] < math.exp(-fit.UNPHYSICAL_SIGMAS * fit.PRIOR_LOG_SD["body_mass"])
    assert detail["unphysical_fit_by"] and detail["best_effect"] == detail["unphysical_fit_by"][0]
    assert "a car that is not this one" in detail["reason"] and "body mass at 0.1" in detail["reason"]
    assert d.remaining.verdict.startswith("structure remains"), d.remaining.verdict
    doc = d.to_json()
    assert doc["cause"] == UNEXPLAINED and doc["causes"] == []
    assert doc["detail"]["unphysical_constants"] == pytest.approx(needs)


@pytest.fixture(scope="module")
def prob() -> fit.Problem:
    d = synth.generate("none", 0.0, 1, 4.0, 100.0, ADVERSE).data
    return fit.Problem(ADVERSE, d, ["x1", "x2"])


def _model(factors: dict[str, float], sds: dict[str, float]) -> fit.Model:
    """A model with the constants at ``factors`` of nominal and the log factors' 1σ ``sds``."""
    x = np.zeros(len(MODEL_PARAMETER_NAMES) + 2)
    cov = np.diag(np.full(len(x), 1e-4))
    for i, n in enumerate(MODEL_PARAMETER_NAMES):
        x[i] = math.log(factors.get(n, 1.0))
        cov[i, i] = sds.get(n, 0.01) ** 2
    return fit.Model("test", None, x, len(x), cov=cov)


def test_only_masses_and_springs_far_out_and_pinned_count(prob):
    lo = math.exp(-fit.UNPHYSICAL_SIGMAS * fit.PRIOR_LOG_SD["body_mass"])  # 0.44
    assert fit.unphysical(prob, _model({}, {})) == {}
    assert fit.unphysical(prob, _model({"body_mass": 0.3}, {})) == pytest.approx({"body_mass": 0.3})
    # inside the prior's 2σ: believable, however well determined
    assert fit.unphysical(prob, _model({"body_mass": lo * 1.05, "tire_stiffness": 2.1}, {})) == {}
    # far out but not pinned by the data (its own σ as large as its distance): not evidence
    assert fit.unphysical(prob, _model({"suspension_stiffness": 0.3}, {"suspension_stiffness": 0.5})) == {}
    # the dampers never: the seed's tire damping is a choice of the paper, not a measurement
    assert fit.unphysical(prob, _model({"tire_damping": 50.0, "suspension_damping": 0.05}, {})) == {}
    # at a bound of the refit range counts whatever its σ
    at_bound = _model({"wheel_mass": fit.FACTOR_BOUNDS["wheel_mass"][0]}, {"wheel_mass": float("nan")})
    assert set(fit.unphysical(prob, at_bound)) == {"wheel_mass"}
