"""The effects' ranges, the interface the diagnosis reads (magnitude, departure_z, describe), the
signed sensor delay of the simulator, and every effect at its null reproducing the linear model."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tire_start_ros.analysis import effects as E
from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulator import simulate_record
from tire_start_ros.model.terms import STRUT, OutputDelay, StateForce, Terms
from tire_start_ros.testing import synth
from tire_start_ros.testing.truth import truth_simulate

NORMAL = load_model_params("normal")
# A desktop rig (assumption, the order of a Quanser-style active-suspension rig): static load ≈ 30 N.
RIG = QuarterCarParams(1.0, 2.0, 2500.0, 900.0, 5.0, 8.0)


@pytest.fixture(scope="module")
def record() -> Dataset:
    return synth.generate("none", 0.0, 5, 20.0, 200.0, NORMAL, noise=0.0).data


class ZeroForce(StateForce):
    """Runs the per-sample loop on the linear model."""

    channel = STRUT

    def law(self, params, h):
        return lambda x1, v1, x2, v2, zr: 0.0


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# --- the signed delay of the simulator ------------------------------------------------------------


@pytest.mark.parametrize("tau", [0.0235, -0.0315, -0.010, 0.090])
def test_delays_of_either_sign_are_exact_against_a_fine_grid(record, tau):
    """y(t_n) = x(t_n − τ) of held inputs: the same model simulated on a grid 10× finer (inputs
    repeated) read at t_n − τ; for τ < 0 the samples whose future is beyond the record hold the
    last state the record defines, x(t_{N−1} + f). Fast path and per-sample loop alike."""
    sub, n = 10, 1500
    u, dt = record.inputs[:n], record.dt
    fine = simulate_record(NORMAL, dt / sub, np.repeat(u, sub, axis=0))
    shift = int(round(tau / dt * sub))
    idx = np.arange(n) * sub - shift
    if tau < 0:  # hold beyond t_{N−1} + f
        lead = -tau
        f_steps = int(round((lead - math.floor(lead / dt + 1e-9) * dt) / dt * sub))
        idx = np.minimum(idx, (n - 1) * sub + f_steps)
    expected = np.where((idx >= 0)[:, None], fine[np.clip(idx, 0, None)], 0.0)
    fast = simulate_record(NORMAL, dt, u, Terms(outputs=(OutputDelay(tau),)))
    loop = simulate_record(NORMAL, dt, u, Terms(forces=(ZeroForce(),), outputs=(OutputDelay(tau),)))
    assert _rel(fast, expected) < 1e-9
    assert _rel(loop, expected) < 1e-9
    assert _rel(fast, simulate_record(NORMAL, dt, u)) > 1e-2  # the delay did something


def test_each_output_its_own_delay_is_exact_against_a_fine_grid(record):
    """OutputDelay(τ, output): only that sensor lags (x1 23.5 ms late, x2 10 ms early here), the
    other output as without it; fast path and per-sample loop alike."""
    sub, n, dt = 10, 1500, record.dt
    u = record.inputs[:n]
    fine = simulate_record(NORMAL, dt / sub, np.repeat(u, sub, axis=0))
    terms = (OutputDelay(0.0235, 0), OutputDelay(-0.010, 1))
    expected = np.zeros((n, 2))
    for col, tau in ((0, 0.0235), (1, -0.010)):
        idx = np.arange(n) * sub - int(round(tau / dt * sub))
        expected[:, col] = np.where(idx >= 0, fine[np.clip(idx, 0, len(fine) - 1), col], 0.0)
    fast = simulate_record(NORMAL, dt, u, Terms(outputs=terms))
    loop = simulate_record(NORMAL, dt, u, Terms(forces=(ZeroForce(),), outputs=terms))
    inner = slice(0, n - 3)  # x2's lead holds the last samples at the record's end
    assert _rel(fast[inner], expected[inner]) < 1e-9
    assert _rel(loop[inner], expected[inner]) < 1e-9
    common = simulate_record(NORMAL, dt, u, Terms(outputs=(OutputDelay(0.0235),)))
    assert np.array_equal(fast[:, 0], common[:, 0]) and not np.allclose(fast[:, 1], common[:, 1])

def test_the_sensor_delay_effect_against_the_rk4_truth_both_signs(record):
    eff = E.get_effect("sensor_delay")
    for tau in (-0.03, 0.024):
        truth = truth_simulate(NORMAL, record.dt, record.inputs, {}, delay=tau)
        model = eff.simulate(NORMAL, record, np.array([tau]))
        assert _rel(model[:-10], truth[:-10]) < 2e-3, tau  # the truth interpolates its substeps linearly


# --- ranges that fit physics ----------------------------------------------------------------------


def test_delay_range_scan_and_seed(record):
    eff = E.get_effect("sensor_delay")
    assert eff.bounds({}, record) == [(-0.1, 0.1)]
    per_output = eff.variants(record)[1]  # the mean delay and the difference x2 - x1
    assert per_output.bounds({}, record) == [(-0.1, 0.1)] * 2
    assert eff.variants(record.with_signals(x2=None)) == (eff,)  # one output: one delay
    short = record.slice(0, 300)  # 1.5 s: 5 % of the record
    assert eff.bounds({}, short)[0] == pytest.approx((-0.075, 0.075))
    # the seed: a 24 ms delay on data the linear model otherwise explains, found to a fraction of a sample
    y = truth_simulate(NORMAL, record.dt, record.inputs, {}, delay=0.024)
    d = record.with_signals(x1=y[:, 0], x2=y[:, 1])
    ctx = eff.prepare(d, NORMAL)
    assert ctx["seed"] == pytest.approx(0.024, abs=0.5 * record.dt)
    starts = [float(s[0]) for s in eff.starts(ctx, d)]
    assert starts[0] == ctx["seed"] and 0.0 in starts
    assert min(starts) == pytest.approx(-0.1) and max(starts) == pytest.approx(0.1)
    y = truth_simulate(NORMAL, record.dt, record.inputs, {}, delay=-0.03)
    d = record.with_signals(x1=y[:, 0], x2=y[:, 1])
    assert eff.prepare(d, NORMAL)["seed"] == pytest.approx(-0.03, abs=0.5 * record.dt)
    # one sensor alone late (found from outside: x1 8 ms late, x2 on time): its own seed finds it,
    # and a start puts the whole lag on that output (tau = 12 ms, difference -24 ms: x1 24, x2 0)
    y = truth_simulate(NORMAL, record.dt, record.inputs, {}, delay=0.024)
    d = record.with_signals(x1=y[:, 0], x2=record.x2)
    ctx = per_output.prepare(d, NORMAL)
    assert ctx["output_seeds"][0] == pytest.approx(0.024, abs=0.5 * record.dt)
    assert ctx["output_seeds"][1] == pytest.approx(0.0, abs=0.5 * record.dt)
    alone = [s for s in per_output.starts(ctx, d) if s[1] != 0.0]
    assert any(per_output.output_delays(d, s) == pytest.approx((ctx["output_seeds"][0], 0.0)) for s in alone)


def _bounds(eid: str, data: Dataset, params: QuarterCarParams) -> list[tuple[float, float]]:
    eff = E.get_effect(eid)
    return eff.bounds(eff.prepare(data, params), data)


def test_liftoff_bounds_hold_a_car_and_a_rig_whatever_the_excitation(record):
    for params, load in ((NORMAL, 4000.0), (NORMAL, (NORMAL.m1 + NORMAL.m2) * E.G), (RIG, 30.0)):
        for road in (0.01, 1.0, 30.0):
            d = record.with_signals(road_height=record.road_height * road, force=record.force * road)
            (lo, hi), = _bounds("tire_liftoff", d, params)
            assert lo <= load <= hi, (params.m2, road, lo, hi)


def test_friction_progressive_warmup_and_gain_ranges(record):
    (f_lo, f_hi), (v_lo, v_hi) = _bounds("damper_friction", record, NORMAL)
    assert f_lo == 0.0 and v_lo <= 1e-4 < v_hi  # Coulomb inside
    ctx = E.get_effect("damper_friction").prepare(record, NORMAL)
    assert v_hi == pytest.approx(ctx["rms_velocity"]) and f_hi == pytest.approx(5.0 * ctx["sigma"])
    (b2_lo, b2_hi), (b3_lo, b3_hi) = _bounds("progressive_stiffness", record, NORMAL)
    assert b2_hi + 0.0 >= 1.0 and b2_hi + b3_hi >= 1.0  # a doubling at the static deflection
    assert E.ProgressiveStiffnessEffect().params[0].magnitude
    (s_lo, s_hi), _ = _bounds("tire_warmup", record, NORMAL)
    assert -E.coefficients.SCALE_LIMIT <= s_lo <= -1.0 < 0.0 < 1.0 < s_hi <= 3.0
    # the all-pneumatic tire: a law whose net change is half the pressure's, the other way, is −2
    p = np.linspace(2.0e5, 2.3e5, 50)
    law = 0.01 - 0.5 * (p / p.mean() - 1.0)
    assert E.coefficients.pneumatic_scale({"dc1": law, "pressure": p}) == pytest.approx(-2.0)
    assert E.coefficients.pneumatic_scale({"dc1": np.zeros(50), "pressure": p}) == 0.0
    for eid in ("input_gain", "sensor_gain"):
        eff = E.get_effect(eid)
        ctx = eff.prepare(record, NORMAL)
        assert all(lo < -1.0 and hi > 1.0 for lo, hi in eff.bounds(ctx, record))
        starts = eff.starts(ctx, record)
        n = len(eff.parameters(record))
        assert np.array_equal(starts[0], np.ones(n))
        for j in range(n):  # each gain at −1 with the others at 1
            assert any(th[j] == -1.0 and np.all(np.delete(th, j) == 1.0) for th in starts)
    # all-zero inputs have no gain (the generator's actuator force is zero)
    names = [q.name for q in E.get_effect("input_gain").parameters(record)]
    assert names == ["force_gain", "road_height_gain"]
    assert [q.name for q in E.get_effect("sensor_gain").parameters(record)] == ["x1_gain", "x2_gain"]
    (r_lo, r_hi), = _bounds("damper_asymmetry", record, NORMAL)
    assert r_lo < 1.0 / 4.0 and r_hi > 4.0  # passenger cars 2–4, and either way round
    (c_lo, c_hi), (e_lo, e_hi), (k_lo, k_hi) = _bounds("bump_stop", record, NORMAL)
    assert c_lo == e_lo == k_lo == 0.0 and k_hi >= 20.0 and c_hi > 0.0


# --- the interface the diagnosis reads ----------------------------------------------------------------


def test_departure_z_describe_and_combinations(record):
    delay = E.get_effect("sensor_delay")
    assert delay.departure_z(record, np.array([0.024]), {"delay": 0.002}) == pytest.approx(12.0)
    assert delay.departure_z(record, np.array([0.024]), {"delay": math.nan}) == 0.0
    assert delay.describe(record, np.array([0.0241])) == {"delay_ms": 24.1}
    per_output = delay.variants(record)[1]
    unc = {"delay": 0.002, "delay_difference": 0.004}
    assert per_output.departure_z(record, np.array([0.004, -0.008]), unc) == pytest.approx(2.0)  # x1 alone
    assert per_output.describe(record, np.array([0.004, -0.008])) == {
        "delay_ms": 4.0, "x1_delay_ms": 8.0, "x2_delay_ms": 0.0}
    one = record
    friction = E.get_effect("damper_friction")  # the smoothing velocity is no magnitude
    unc = {"friction_force": 10.0, "smoothing_velocity": 1e-6}
    assert friction.departure_z(record, np.array([30.0, 0.5]), unc) == pytest.approx(3.0)
    lift = E.get_effect("tire_liftoff")  # neutral is an infinite load: z in 1/F
    assert lift.departure_z(record, np.array([800.0]), {"static_load": 100.0}) == pytest.approx(8.0)
    gain = E.get_effect("input_gain")
    th = np.array([1.0, -1.02])
    assert gain.departure_z(record, th, {"force_gain": 0.01, "road_height_gain": 0.1}) == pytest.approx(20.2)
    assert gain.describe(record, th)["input"] == "road_height" and gain.describe(record, th)["gain"] == -1.02
    # Both forces: each gain trades with the constants' common scale, their ratio does not; its
    # departure from 1, with σ from the covariance, counts too (an outside record: 1.10 ± 0.11 and
    # 0.936 ± 0.093, each under 1σ from 1, the ratio 1.176 the truth's).
    both_forces = replace(record, actuator_force=300.0 * np.sin(2.0 * np.pi * record.t))
    assert [q.name for q in gain.parameters(both_forces)] == ["force_gain", "road_height_gain",
                                                             "actuator_force_gain"]
    th3, sig = np.array([1.10, 1.0, 0.936]), np.array([0.11, 0.01, 0.093])
    unc3 = dict(zip(["force_gain", "road_height_gain", "actuator_force_gain"], sig, strict=True))
    corr = np.array([[1.0, 0.0, 0.998], [0.0, 1.0, 0.0], [0.998, 0.0, 1.0]])
    cov = corr * np.outer(sig, sig)
    assert gain.departure_z(both_forces, th3, unc3) == pytest.approx(0.1 / 0.11)  # no covariance: each alone
    z = gain.departure_z(both_forces, th3, unc3, cov)
    grad = np.array([1 / 0.936, 0.0, -1.10 / 0.936**2])
    assert z == pytest.approx((1.10 / 0.936 - 1.0) / np.sqrt(grad @ cov @ grad)) and z > 2.0
    assert gain.describe(both_forces, th3)["force_to_actuator_gain_ratio"] == pytest.approx(1.1752, abs=1e-4)
    uncorrelated = np.diag(sig**2)  # the same gains, each free of the other: the ratio is no better known
    assert gain.departure_z(both_forces, th3, unc3, uncorrelated) < 2.0
    sg = E.get_effect("sensor_gain")
    assert sg.describe(record, np.array([1.0, 0.92])) == {"output": "x2", "gain": 0.92,
                                                          "gains": {"x1": 1.0, "x2": 0.92}}
    flat = E.get_effect("flat_spot")  # null: no dip; neutral: the node's
    assert flat.null(record)[0] == 0.0 and flat.neutral(record)[0] > 0.0
    both = E.combined([delay, gain])
    assert [q.name for q in both.parameters(one)] == [
        "sensor_delay.delay", "input_gain.force_gain", "input_gain.road_height_gain"]
    assert all(q.magnitude for q in both.parameters(one))
    unc = {"sensor_delay.delay": 0.001, "input_gain.force_gain": 0.01, "input_gain.road_height_gain": 0.1}
    assert both.departure_z(one, np.array([0.003, 1.0, 1.0]), unc) == pytest.approx(3.0)
    assert both.departure_z(one, np.array([0.0, 1.5, 1.0]), unc) == pytest.approx(50.0)
    assert both.describe(one, np.array([0.003, 1.0, 1.0]))["sensor_delay"] == {"delay_ms": 3.0}
    assert len(E.combined([per_output, gain]).parameters(record)) == 4  # the delays' difference too
    assert both.per_sample is False and E.combined([delay, friction]).per_sample is True


def test_every_effect_at_its_null_reproduces_the_linear_model(record):
    lin = E.linear_outputs(NORMAL, record.dt, record.inputs)
    for eff in E.EFFECTS:
        assert eff.unavailable(record) is None, eff.id
        ctx = eff.prepare(record, NORMAL)
        null = eff.null(record)
        assert len(null) == len(eff.parameters(record)) == len(eff.bounds(ctx, record)), eff.id
        y = eff.simulate(NORMAL, record, null, ctx)
        assert _rel(y, lin) < 1e-10, eff.id
        for th in eff.starts(ctx, record):  # every start inside the bounds
            assert len(th) == len(null), eff.id
            for v, (lo, hi) in zip(th, eff.bounds(ctx, record), strict=True):
                assert lo <= v <= hi, (eff.id, th)
    assert E.ALL_CAUSES[-1] == "unexplained" and E.ALL_CAUSES[2:-1] == E.EFFECT_IDS
    for eid in ("damper_asymmetry", "bump_stop", "input_gain", "sensor_gain"):
        assert eid in E.EFFECT_IDS
