"""Data with one effect at the edge of its range, simulated independently of the effects library
(RK4 of the continuous equations: tire_start_ros.testing.truth.truth_simulate where it has the
law, else :func:`rk4` below), and the effect fitted alone on it (shared by
tests/test_effects_edges.py and ``python tests/effects_edges.py``, which prints the fit % table).

Two records per case, different seeds: the effect is fitted on the first (constants recalibrated,
then the effect jointly with them: fit.fit_candidate) and scored on the second, as
``--validate BAG2``. "true" is the true model (the noise-free truth) on the second record's
measurements: what the noise leaves.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from tire_start_ros.analysis import effects as E
from tire_start_ros.analysis import stats
from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis import fit
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.testing import synth
from tire_start_ros.testing.truth import truth_simulate

NORMAL = load_model_params("normal")
DURATION, RATE = 30.0, 200.0
StrutLaw = Callable[[float, float, float, float], float]


def rk4(p: QuarterCarParams, dt: float, u: np.ndarray, strut_extra: StrutLaw | None = None,
        sub: int = 16, tire_extra: Callable[[float, float], float] | None = None) -> np.ndarray:
    """[x1, x2] at t_n of the quarter car with an extra strut force (+ on the body, − on the
    wheel) of the state and an extra tire force of (x1, zr) on the wheel, classical RK4 with
    ``sub`` substeps, inputs held per sample; a road step makes v1 jump by k1·Δzr/m1 (contract §1,
    as truth_simulate)."""
    h = dt / sub
    x1 = v1 = x2 = v2 = 0.0
    zr_prev = 0.0
    out = np.empty((len(u), 2))

    def deriv(x1, v1, x2, v2, f, zr, fa):
        ft = p.c1 * (zr - x1) - p.k1 * v1 + (tire_extra(x1, zr) if tire_extra is not None else 0.0)
        extra = strut_extra(x1, v1, x2, v2) if strut_extra is not None else 0.0
        fs = p.c2 * (x1 - x2) + p.k2 * (v1 - v2) + fa + extra
        return v1, (ft - fs + f) / p.m1, v2, fs / p.m2

    for i, (f, zr, fa) in enumerate(u.tolist()):
        out[i] = x1, x2
        v1 += p.k1 / p.m1 * (zr - zr_prev)
        zr_prev = zr
        for _ in range(sub):
            a = deriv(x1, v1, x2, v2, f, zr, fa)
            b = deriv(x1 + 0.5 * h * a[0], v1 + 0.5 * h * a[1], x2 + 0.5 * h * a[2], v2 + 0.5 * h * a[3],
                      f, zr, fa)
            c = deriv(x1 + 0.5 * h * b[0], v1 + 0.5 * h * b[1], x2 + 0.5 * h * b[2], v2 + 0.5 * h * b[3],
                      f, zr, fa)
            d = deriv(x1 + h * c[0], v1 + h * c[1], x2 + h * c[2], v2 + h * c[3], f, zr, fa)
            x1 += h / 6.0 * (a[0] + 2 * b[0] + 2 * c[0] + d[0])
            v1 += h / 6.0 * (a[1] + 2 * b[1] + 2 * c[1] + d[1])
            x2 += h / 6.0 * (a[2] + 2 * b[2] + 2 * c[2] + d[2])
            v2 += h / 6.0 * (a[3] + 2 * b[3] + 2 * c[3] + d[3])
    return out


def asymmetric_law(p: QuarterCarParams, ratio: float) -> StrutLaw:
    """The extra damping of a rebound/compression ratio, k2 the mean (the effect's convention)."""
    k_c = 2.0 * p.k2 / (1.0 + ratio)

    def law(x1, v1, x2, v2):
        vrel = v1 - v2
        return ((k_c if vrel > 0.0 else ratio * k_c) - p.k2) * vrel

    return law


def bump_law(p: QuarterCarParams, compression: float, extension: float, ratio: float) -> StrutLaw:
    def law(x1, v1, x2, v2):
        s = x1 - x2
        if s > compression:
            return ratio * p.c2 * (s - compression)
        if s < -extension:
            return ratio * p.c2 * (s + extension)
        return 0.0

    return law


@dataclass
class Case:
    name: str
    effect: str
    records: list[Dataset]  # [fit, validation], measured (noisy)
    truths: list[np.ndarray]  # noise-free outputs of the same records
    truth: dict


def _inputs(seed: int, actuator: bool, road_scale: float, duration: float = DURATION) -> Dataset:
    d = synth.generate("none", 0.0, seed, duration, RATE, NORMAL, noise=0.0).data
    road = d.road_height * road_scale
    fa = np.zeros(d.n)
    if actuator:  # an actuator force: low-passed noise, RMS 150 N (a rig's or an active strut's)
        rng = np.random.default_rng(seed + 1000)
        from scipy import signal

        b, a = signal.butter(2, 8.0, fs=RATE)
        fa = signal.lfilter(b, a, rng.standard_normal(d.n))
        fa = np.round(150.0 * fa / np.std(fa), 2)
    return d.with_signals(road_height=road, actuator_force=fa)


def _measured(d: Dataset, y: np.ndarray, seed: int) -> Dataset:
    rng = np.random.default_rng(seed + 7)
    sd = 0.01 * np.sqrt(np.mean(y**2, axis=0))
    noisy = y + rng.standard_normal(y.shape) * sd
    return d.with_signals(x1=noisy[:, 0], x2=noisy[:, 1])


def _sigma_tire(d: Dataset) -> float:
    z = E.linear_states(NORMAL, d.dt, d.inputs)
    return float(np.std(E.tire_force(NORMAL, z, d.road_height)))


def _sigma_strut(d: Dataset) -> tuple[float, float]:
    z = E.linear_states(NORMAL, d.dt, d.inputs)
    x = E.physical_states(NORMAL, z, d.road_height)
    return float(np.std(E.strut_force(NORMAL, z, d.road_height))), float(np.std(x[:, 0] - x[:, 2]))


def make_case(name: str, duration: float = DURATION) -> Case:
    """The data of one edge case (see CASES), two records of ``duration`` s."""
    p, dt = NORMAL, 1.0 / RATE
    actuator = name == "input_gain_sign"
    road_scale = 3.0 if name == "liftoff_large" else 1.0
    ins = [_inputs(s, actuator, road_scale, duration) for s in (21, 22)]
    sig_f, sig_s = _sigma_strut(ins[0])
    truth: dict = {}

    def simulate(d: Dataset) -> np.ndarray:
        u = d.inputs
        if name.startswith("delay_"):
            tau = {"delay_24ms": 0.024, "delay_minus_30ms": -0.030, "delay_90ms": 0.090}[name]
            truth["delay"] = tau
            return truth_simulate(p, dt, u, {}, delay=tau)
        if name == "friction_coulomb":
            truth.update(friction_force=0.3 * sig_f, v0=1e-4)
            return truth_simulate(p, dt, u, {"friction": 0.3 * sig_f, "v0": 1e-4})
        if name == "progressive_doubling":  # 1 + b2 + b3 = 2 at q = q_s, tangent stiffness > 0
            truth.update(quadratic=0.5, cubic=0.5)
            qs = (p.m1 + p.m2) * E.G / p.c1

            def tire(x1: float, zr: float) -> float:
                q = (zr - x1) / qs
                return p.c1 * qs * 0.5 * q * q * (1.0 + q)

            return rk4(p, dt, u, tire_extra=tire)
        if name == "liftoff_small":
            load = 0.5 * _sigma_tire(ins[0])
            truth["static_load"] = load
            return truth_simulate(p, dt, u, {"static_load": load})
        if name == "liftoff_large":
            load = (p.m1 + p.m2) * E.G  # the car's own static load, a rough road (3 × class A)
            truth["static_load"] = load
            return truth_simulate(p, dt, u, {"static_load": load})
        if name == "asymmetry_3":
            truth["ratio"] = 3.0
            return rk4(p, dt, u, asymmetric_law(p, 3.0))
        if name == "bump_stop":
            truth.update(compression=1.5 * sig_s, ratio=10.0)
            return rk4(p, dt, u, bump_law(p, 1.5 * sig_s, 1.0, 10.0))
        if name == "input_gain_sign":
            truth["actuator_force_gain"] = -1.0
            flipped = u.copy()
            flipped[:, 2] *= -1.0
            return truth_simulate(p, dt, flipped, {})
        if name == "sensor_gain_x2":
            truth["x2_gain"] = 1.08
            return truth_simulate(p, dt, u, {}) * np.array([1.0, 1.08])
        raise KeyError(name)

    truths = [simulate(d) for d in ins]
    records = [_measured(d, y, 30 + k) for k, (d, y) in enumerate(zip(ins, truths, strict=True))]
    effect = CASES[name]
    return Case(name, effect, records, truths, truth)


CASES = {
    "delay_24ms": "sensor_delay",
    "delay_minus_30ms": "sensor_delay",
    "delay_90ms": "sensor_delay",
    "friction_coulomb": "damper_friction",
    "progressive_doubling": "progressive_stiffness",
    "liftoff_small": "tire_liftoff",
    "liftoff_large": "tire_liftoff",
    "asymmetry_3": "damper_asymmetry",
    "bump_stop": "bump_stop",
    "input_gain_sign": "input_gain",
    "sensor_gain_x2": "sensor_gain",
}


@dataclass
class Outcome:
    true_fit: dict[str, float]
    recal_fit: dict[str, float]
    extended_fit: dict[str, float]
    theta: np.ndarray
    uncertainty: dict[str, float]
    departure_z: float
    describe: dict
    seconds: float


def fit_case(case: Case) -> Outcome:
    """The effect alone fitted on the first record (constants recalibrated first), scored on the
    second from rest over the whole record."""
    t0 = time.perf_counter()
    fit_data, val = case.records
    outputs = ["x1", "x2"]
    prob = fit.Problem(NORMAL, fit_data, outputs)
    _, recal = fit.recalibrate(prob)
    eff = E.get_effect(case.effect)
    m = fit.fit_candidate(prob, eff, recal)
    theta, unc = fit.effect_estimates(prob, m)
    y_ext = prob.predict(m, val)
    y_rec = prob.predict(recal, val)

    def fp(y: np.ndarray) -> dict[str, float]:
        return {o: stats.fit_percent(getattr(val, o), y[:, j]) for j, o in enumerate(outputs)}

    return Outcome(fp(case.truths[1]), fp(y_rec), fp(y_ext), theta, unc,
                   eff.departure_z(fit_data, theta, unc), eff.describe(fit_data, theta),
                   time.perf_counter() - t0)


def _main() -> None:
    print("| case | effect | truth | fitted | true model x1 / x2 (%) | recalibrated x1 / x2 | "
          "extended x1 / x2 | z | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in CASES:
        case = make_case(name)
        o = fit_case(case)
        truth = ", ".join(f"{k} {v:.4g}" for k, v in case.truth.items())
        fits = " | ".join(f"{f['x1']:.2f} / {f['x2']:.2f}" for f in (o.true_fit, o.recal_fit, o.extended_fit))
        print(f"| {name} | {case.effect} | {truth} | {o.describe} | {fits} | {o.departure_z:.0f} | "
              f"{o.seconds:.1f} |", flush=True)


if __name__ == "__main__":
    _main()



# --- the tests ---------------------------------------------------------------------------------

TEST_DURATION = 15.0
FAST = ["delay_24ms", "delay_minus_30ms", "delay_90ms", "input_gain_sign", "sensor_gain_x2", "asymmetry_3",
        "bump_stop", "liftoff_small"]
SLOW = ["friction_coulomb", "progressive_doubling", "liftoff_large"]  # an RK4 truth or a fit of ~1 min


def _check(name: str) -> None:
    case = make_case(name, TEST_DURATION)
    o = fit_case(case)
    print(f"{name}: true {o.true_fit}, recalibrated {o.recal_fit}, extended {o.extended_fit}, {o.describe}")
    for out in ("x1", "x2"):
        assert o.extended_fit[out] >= o.true_fit[out] - 1.0, (name, out, o.extended_fit, o.true_fit)
    assert min(o.recal_fit.values()) < min(o.true_fit.values()) - 1.0  # the effect is visible at all
    assert o.departure_z > 2.0
    theta = dict(zip([q.name for q in E.get_effect(case.effect).parameters(case.records[0])], o.theta,
                     strict=True))
    if "delay" in case.truth:
        assert theta["delay"] == pytest.approx(case.truth["delay"], abs=1e-3)
    if "static_load" in case.truth:
        assert theta["static_load"] == pytest.approx(case.truth["static_load"], rel=0.15)
    for key in ("actuator_force_gain", "x2_gain"):
        if key in case.truth:
            assert theta[key] == pytest.approx(case.truth[key], abs=0.02)
    if "ratio" in case.truth and case.effect == "damper_asymmetry":
        assert theta["rebound_compression_ratio"] == pytest.approx(3.0, rel=0.1)


@pytest.mark.parametrize("name", FAST)
def test_an_effect_at_the_edge_of_its_range_is_fitted_to_the_true_models_fit(name):
    _check(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", SLOW)
def test_slow_edges_are_fitted_to_the_true_models_fit(name):
    _check(name)
