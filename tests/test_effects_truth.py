"""Every new or widened effect's simulation against an independent per-sample truth (classical RK4
of the continuous equations: truth_simulate where it has the law, else the RK4 of
tests/test_effects_edges.py), to the accuracy tests/test_diagnose_method.py asks of the others:
fit % of the effect's own contribution (model − linear against truth − linear) above 90 (85 for
the held Coulomb friction)."""

from __future__ import annotations

import numpy as np
import pytest
from test_effects_edges import asymmetric_law, bump_law, rk4

from tire_start_ros.analysis import effects as E
from tire_start_ros.analysis import stats
from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth
from tire_start_ros.testing.truth import truth_simulate

NORMAL = load_model_params("normal")


@pytest.fixture(scope="module")
def fine() -> Dataset:
    """5 s at 1 kHz of the generator's drive, no noise."""
    return synth.generate("none", 0.0, 13, 5.0, 1000.0, NORMAL, noise=0.0).data


def _agreement(truth: np.ndarray, model: np.ndarray, linear: np.ndarray) -> float:
    return min(stats.fit_percent(truth[:, i] - linear[:, i], model[:, i] - linear[:, i]) for i in range(2))


def _strut(d: Dataset) -> tuple[float, float]:
    z = E.linear_states(NORMAL, d.dt, d.inputs)
    x = E.physical_states(NORMAL, z, d.road_height)
    return float(np.std(E.strut_force(NORMAL, z, d.road_height))), float(np.std(x[:, 0] - x[:, 2]))


@pytest.mark.parametrize("case", ["damper_asymmetry", "bump_stop", "coulomb_friction", "progressive_doubling",
                                  "input_gain", "sensor_gain", "flat_spot_shape"])
def test_effect_simulation_matches_an_independent_rk4(fine, case):
    d, p = fine, NORMAL
    u = d.inputs
    lin = E.linear_outputs(p, d.dt, u)
    sig_f, sig_s = _strut(d)
    if case == "damper_asymmetry":
        truth = rk4(p, d.dt, u, asymmetric_law(p, 3.0), sub=4)
        model = E.get_effect(case).simulate(p, d, np.array([3.0]))
    elif case == "bump_stop":
        truth = rk4(p, d.dt, u, bump_law(p, 1.0 * sig_s, 1.5 * sig_s, 10.0), sub=4)
        model = E.get_effect(case).simulate(p, d, np.array([1.0 * sig_s, 1.5 * sig_s, 10.0]))
    elif case == "coulomb_friction":  # v0 = 1e-4 m/s: the lower bound, Coulomb for this model
        truth = truth_simulate(p, d.dt, u, {"friction": 0.3 * sig_f, "v0": 1e-4})
        eff = E.get_effect("damper_friction")
        model = eff.simulate(p, d, np.array([0.3 * sig_f, 1e-4]), eff.prepare(d, p))
    elif case == "progressive_doubling":  # twice the linear force at q = q_s
        qs = (p.m1 + p.m2) * E.G / p.c1

        def tire(x1: float, zr: float) -> float:
            q = (zr - x1) / qs
            return p.c1 * qs * 0.5 * q * q * (1.0 + q)

        truth = rk4(p, d.dt, u, sub=4, tire_extra=tire)
        model = E.get_effect("progressive_stiffness").simulate(p, d, np.array([0.5, 0.5]))
    elif case == "input_gain":  # the road 0.9 as large, the force reversed
        scaled = u * np.array([-1.0, 0.9, 1.0])
        truth = truth_simulate(p, d.dt, scaled, {})
        model = E.get_effect(case).simulate(p, d, np.array([-1.0, 0.9]), E.get_effect(case).prepare(d, p))
    elif case == "sensor_gain":
        truth = truth_simulate(p, d.dt, u, {}) * np.array([0.92, 1.08])
        model = E.get_effect(case).simulate(p, d, np.array([0.92, 1.08]), E.get_effect(case).prepare(d, p))
    else:  # a narrow dip, a fade of exponent 2, a phase of 1 rad: the truth steps it on a substep grid
        eff = E.get_effect("flat_spot")
        rise = E.warmup_trajectory(d)["rise"]
        sub = 4
        grid = Dataset(np.arange(d.n * sub) * d.dt / sub, *(np.zeros(d.n * sub),) * 3, None, None,
                       np.repeat(d.ambient_c, sub), np.repeat(d.speed, sub))
        theta = np.array([1e-3, 10.0, 0.5, 2.0, 1.0])
        dip = E.flat_spot_profile(grid, np.repeat(rise, sub), 1e-3, 10.0, oversample=1, width_factor=0.5,
                                  fade_exponent=2.0, phase=1.0).reshape(d.n, sub)
        truth = truth_simulate(p, d.dt, u, {}, road_sub=dip, sub=sub)
        model = eff.simulate(p, d, theta, eff.prepare(d, p))
        # the shape parameters matter: tire/'s default shape is far from this one
        default = eff.simulate(p, d, np.array([1e-3, 10.0, 1.0, 1.0, 0.0]), eff.prepare(d, p))
        assert _agreement(truth, default, lin) < 50.0
    assert np.max(np.abs(truth - lin)) > 1e-3 * np.max(np.abs(lin))  # the effect does something
    agreement = _agreement(truth, model, lin)
    print(f"{case}: {agreement:.2f} % of its contribution")
    assert agreement > (85.0 if case == "coulomb_friction" else 90.0)


def test_the_flat_spot_profile_keeps_tires_law_at_its_defaults(fine):
    rise = E.warmup_trajectory(fine)["rise"]
    a = E.flat_spot_profile(fine, rise, 1e-3, 10.0)
    b = E.flat_spot_profile(fine, rise, 1e-3, 10.0, width_factor=1.0 + 1e-12)  # the general branch
    assert np.max(np.abs(a - b)) < 1e-9 and np.min(a) < -1e-4


def test_a_combination_of_new_effects_simulates_in_one_pass(fine):
    """Asymmetric damping + a sensor gain + a negative delay of each output: one simulation with
    all the terms, equal to the terms added by hand, different from each alone."""
    from tire_start_ros.model.simulator import simulate_record

    d, p = fine, NORMAL
    # the delay of each output's own (the variant the diagnosis fits beside the common delay)
    parts = [E.get_effect("damper_asymmetry"), E.get_effect("sensor_gain"),
             E.SensorDelayEffect(per_output=True)]
    both = E.combined(parts)
    assert [q.name for q in both.parameters(d)] == [
        "damper_asymmetry.rebound_compression_ratio", "sensor_gain.x1_gain", "sensor_gain.x2_gain",
        "sensor_delay.delay", "sensor_delay.delay_difference"]
    ctx = both.prepare(d, p)
    theta = np.array([2.5, 1.0, 1.05, -0.012, 0.004])
    y = both.simulate(p, d, theta, ctx)
    thetas = [theta[:1], theta[1:3], theta[3:]]
    terms = sum((e.terms(p, d, th) for e, th in zip(parts[1:], thetas[1:], strict=True)),
                parts[0].terms(p, d, thetas[0]))
    assert np.array_equal(y, simulate_record(p, d.dt, d.inputs, terms))
    for k, part in enumerate(parts):
        alone = part.simulate(p, d, thetas[k], ctx["parts"][k])
        assert np.max(np.abs(alone - y)) > 1e-3 * np.max(np.abs(y))


def test_a_warmup_trajectory_serves_only_the_record_it_was_computed_for():
    """The warm-up effect keeps trajectories per record in its fit context. Keyed by the record's
    id alone (until session 20), a record allocated where a freed one had lived got the freed
    one's trajectory."""
    from dataclasses import replace

    effect = E.TireWarmupEffect()
    cold = synth.generate("none", 0.0, 1, 20.0, 100.0, NORMAL).data
    ctx: dict = {}
    first = replace(cold)
    freed, before = id(first), effect._trajectory(first, 1.0, ctx)["temperature"].copy()
    del first
    effect._trajectory(replace(cold), 1.0, ctx)  # the context's last record now: the first is freed
    warmer, kept = np.asarray(cold.ambient_c) + 30.0, []
    for _ in range(200):  # fresh records of a warmer drive, until one takes the freed address
        other = replace(cold, ambient_c=warmer)
        if id(other) == freed:
            break
        kept.append(other)
    else:
        pytest.skip("no freed address was reused in 200 allocations")
    got = effect._trajectory(other, 1.0, ctx)["temperature"]
    assert np.mean(got) > np.mean(before) + 20.0  # its own warmer drive, not the first record's
