"""The whole-record simulator (model/simulator.py) against the node's stepper driven sample by sample,
and effects combined in one pass against independent references."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from tire_start_ros.analysis import stats
from tire_start_ros.analysis.effects import (
    DamperFrictionEffect,
    FlatSpotEffect,
    combined,
    get_effect,
    linear_outputs,
    linear_states,
    strut_force,
)
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.simulator import simulate_record
from tire_start_ros.model.stepper import StateSpaceStepper
from tire_start_ros.model.terms import (
    ROAD,
    STRUT,
    Coefficients,
    Contact,
    ExtraInput,
    OutputDelay,
    OutputScale,
    StateForce,
    Terms,
)
from tire_start_ros.testing import synth
from tire_start_ros.testing.truth import truth_simulate

NORMAL = load_model_params("normal")


@pytest.fixture(scope="module")
def record():
    """10 s at 1 kHz of the generator's drive (road, force, speed, ambient), no noise."""
    return synth.generate("none", 0.0, 11, 10.0, 1000.0, NORMAL, noise=0.0).data


def _stepper_run(p, dt, u, coefficients=None, strut_law=None) -> np.ndarray:
    """The node's stepper driven sample by sample: new c1, k1 at segment starts (set_params), the
    strut force of ``strut_law`` evaluated on the state with this sample's inputs and held."""
    s = StateSpaceStepper(p)
    segs = {a: q for a, _, q in coefficients.segments(p, len(u))} if coefficients is not None else {}
    out = np.empty((len(u), 2))
    for n, (f, zr, fa) in enumerate(u.tolist()):
        if n in segs:
            s.set_params(segs[n])
        x1, _, x2, _ = s.physical
        out[n] = x1, x2
        s.set_inputs(f, zr, fa)
        if strut_law is not None:
            s.set_inputs(f, zr, fa + strut_law(*s.physical, zr))
        s.advance(dt)
    return out


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_the_linear_fast_path_equals_the_stepper(record):
    u = record.inputs
    y = simulate_record(NORMAL, record.dt, u)
    assert _rel(y, _stepper_run(NORMAL, record.dt, u)) < 1e-10
    assert np.array_equal(y, linear_outputs(NORMAL, record.dt, u))


def test_piecewise_coefficients_keep_positions_and_velocities_like_set_params(record):
    """c1, k1 changing over segments while the road moves: the fast path carries the state across
    each change exactly as StateSpaceStepper.set_params does (v1 continuous)."""
    n = record.n
    k = np.arange(n)
    coeff = Coefficients(tuple(range(0, n, 700)), 1.0 + 0.3 * np.sin(k / 900.0), 1.0 + 40.0 * (k > n // 2))
    u = record.inputs
    y = simulate_record(NORMAL, record.dt, u, Terms(coeff))
    ref = _stepper_run(NORMAL, record.dt, u, coeff)
    assert _rel(y, ref) < 1e-10
    assert _rel(y, linear_outputs(NORMAL, record.dt, u)) > 1e-2  # the coefficients did something
    # the per-sample loop (a zero force forces it) carries them the same way
    assert _rel(simulate_record(NORMAL, record.dt, u, Terms(coeff, forces=(ZeroStrutForce(),))), ref) < 1e-10


def test_the_sensor_delay_is_the_exact_state_between_samples(record):
    """y(t_n) = x(t_n − τ): a copy of the stepper advanced from t_j by dt − f under sample j's
    inputs (τ = m·dt + f), on the fast path and in the per-sample loop."""
    u = record.inputs[:2000]
    dt, tau = record.dt, 2.7e-3
    m = int(tau // dt)
    f = tau - m * dt
    s = StateSpaceStepper(NORMAL)
    between = []
    for row in u.tolist():
        s.set_inputs(*row)
        probe = copy.copy(s)
        probe.advance(dt - f)
        between.append(probe.state[[0, 2]])
        s.advance(dt)
    expected = np.zeros((len(u), 2))
    expected[m + 1 :] = np.array(between)[: len(u) - m - 1]
    fast = simulate_record(NORMAL, dt, u, Terms(outputs=(OutputDelay(tau),)))
    loop = simulate_record(NORMAL, dt, u, Terms(forces=(ZeroStrutForce(),), outputs=(OutputDelay(tau),)))
    assert _rel(fast, expected) < 1e-10 and _rel(loop, expected) < 1e-10
    assert _rel(fast, simulate_record(NORMAL, dt, u)) > 1e-2


class ZeroStrutForce(StateForce):
    """A strut force of zero: runs the per-sample loop on the linear model."""

    channel = STRUT

    def law(self, params, h):
        return lambda x1, v1, x2, v2, zr: 0.0


def test_output_scale_and_terms_add_up(record):
    u = record.inputs[:1000]
    y = simulate_record(NORMAL, record.dt, u)
    scaled = simulate_record(NORMAL, record.dt, u, Terms(outputs=(OutputScale(1, 2.0, 0.5),)))
    assert np.allclose(scaled[:, 1], 2.0 * y[:, 1] + 0.5) and np.array_equal(scaled[:, 0], y[:, 0])
    a = Terms(Coefficients((0, 500), np.full(1000, 1.1)), inputs=(ExtraInput(ROAD, np.full(1000, 1e-3)),))
    b = Terms(Coefficients((0, 250), np.full(1000, 2.0)), contact=Contact(500.0))
    both = a + b
    assert both.coefficients.starts == (0, 250, 500)
    assert np.allclose(both.coefficients.c1_factor, 2.2) and len(both.inputs) == 1 and both.per_sample
    with pytest.raises(ValueError, match="two contact"):
        both + Terms(contact=Contact(1.0))


def test_damper_friction_and_flat_spot_together_in_one_pass(record):
    """Two effects combined without new integrator code: the combination equals the node's stepper
    driven sample by sample (the same held friction, the same road dip) to 1e-10, converges to an
    independent RK4 of the continuous equations, and differs from each effect alone."""
    d, p = record, NORMAL
    z = linear_states(p, d.dt, d.inputs)
    ff, v0 = 0.15 * float(np.std(strut_force(p, z, d.road_height))), 0.01
    friction, flat = DamperFrictionEffect(), FlatSpotEffect()
    both = combined([friction, flat])
    assert both.id == "damper_friction+flat_spot"
    assert [q.name for q in both.parameters(d)] == [
        "damper_friction.friction_force", "damper_friction.smoothing_velocity", "flat_spot.amplitude",
        "flat_spot.recovery_rise", "flat_spot.width_factor", "flat_spot.fade_exponent", "flat_spot.phase"]
    ctx = both.prepare(d, p)
    assert both.bounds(ctx, d) == friction.bounds(ctx["parts"][0], d) + flat.bounds(ctx["parts"][1], d)
    starts = both.starts(ctx, d)  # each effect's grid with the other at its first start
    assert len(starts) == len(friction.starts(ctx["parts"][0], d)) + len(flat.starts(ctx["parts"][1], d)) - 1
    assert all(len(th) == 7 for th in starts)
    theta = np.array([ff, v0, 1e-3, 10.0, 1.0, 1.0, 0.0])
    y = both.simulate(p, d, theta, ctx)

    dip = flat.road(d, theta[2:], ctx["parts"][1])
    u = d.inputs.copy()
    u[:, 1] += dip
    mu = p.m1 * p.m2 / (p.m1 + p.m2)

    def held_friction(x1, v1, x2, v2, zr):
        vrel = v1 - v2
        return float(np.clip(ff * math.tanh(vrel / v0), -mu * abs(vrel) / d.dt, mu * abs(vrel) / d.dt))

    assert _rel(y, _stepper_run(p, d.dt, u, strut_law=held_friction)) < 1e-10

    lin = linear_outputs(p, d.dt, d.inputs)
    sub = 8
    truth = truth_simulate(p, d.dt, d.inputs, {"friction": ff, "v0": v0},
                           road_sub=np.repeat(dip[:, None], sub, 1), sub=sub)
    agreement = min(stats.fit_percent(truth[:, i] - lin[:, i], y[:, i] - lin[:, i]) for i in range(2))
    print(f"combined friction + flat spot against RK4: {agreement:.2f} % of their contribution")
    assert agreement > 85.0  # the friction is held per sample (as alone: test_diagnose_method)
    alone_friction = friction.simulate(p, d, theta[:2], ctx["parts"][0])
    alone_flat = flat.simulate(p, d, theta[2:], ctx["parts"][1])
    for alone in (alone_friction, alone_flat):
        assert _rel(y, alone) > 1e-3
    # and the combination is not the sum of the two alone (friction sees the dip's motion)
    assert _rel(y - lin, (alone_friction - lin) + (alone_flat - lin)) > 1e-4


def test_every_effect_at_neutral_adds_nothing_the_node_does_not(record):
    """The default neutral parameters: no term (warm-up and flat spot: the node's, tested in
    test_one_code_path.py)."""
    lin = linear_outputs(NORMAL, record.dt, record.inputs)
    for eid in ("speed_damping", "progressive_stiffness", "tire_liftoff", "sensor_delay", "damper_friction"):
        eff = get_effect(eid)
        y = eff.simulate(NORMAL, record, eff.neutral(record), eff.prepare(record, NORMAL))
        assert _rel(y, lin) < 1e-10, eid


def test_an_overdamped_model_with_a_coefficient_change_simulates():
    """All four modes real (a trial the fit may visit) and a state carried across a c1 change: the
    modal recursion's start-state term is real too (it raised a casting error before)."""
    from tire_start_ros.model.params import QuarterCarParams
    from tire_start_ros.model.simulator import simulate_record
    from tire_start_ros.model.terms import Coefficients, Terms

    p = QuarterCarParams(1.0, 2.0, 2500.0, 900.0, 2000.0, 3000.0)  # heavily overdamped
    import numpy as np

    rng = np.random.default_rng(0)
    u = np.column_stack([rng.normal(0, 10, 400), np.zeros(400), rng.normal(0, 10, 400)])
    factor = np.r_[np.ones(200), 1.1 * np.ones(200)]
    y = simulate_record(p, 0.002, u, Terms(Coefficients((0, 200), factor, None)))
    assert y.dtype == float and np.all(np.isfinite(y)) and np.any(y[200:] != 0.0)


@pytest.mark.parametrize("hold", ["zero_order", "first_order"])
@pytest.mark.parametrize("overdamped", [False, True])
def test_all_segments_in_one_pass_equal_the_segments_one_by_one(record, monkeypatch, hold, overdamped):
    """The batched linear path (every segment's modes from one LAPACK call, one compiled pass) and
    the per-segment path give the same outputs, with the road moving, for held and linear inputs,
    with complex modes and with all-real ones (an overdamped car: numpy returns those as real),
    with a sensor delay either way (each sample's partial step by its own segment's matrices) and
    in the per-sample loop."""
    import tire_start_ros.model.simulator as sim
    from tire_start_ros.model.params import QuarterCarParams

    p = QuarterCarParams(1.0, 2.0, 2500.0, 900.0, 2000.0, 3000.0) if overdamped else NORMAL
    n = 3000
    u = record.inputs[:n]
    k = np.arange(n)
    coeff = Coefficients(tuple(range(0, n, 130)), 1.0 + 0.3 * np.sin(k / 400.0), 1.0 + 5.0 * (k > n // 2))
    delayed = (OutputDelay(0.0237),)  # 4.74 steps: whole steps and a partial one
    advanced = (OutputDelay(-0.0131),)
    for terms in (Terms(coeff), Terms(coeff, outputs=delayed), Terms(coeff, outputs=advanced),
                  Terms(coeff, forces=(ZeroStrutForce(),)),  # the loop
                  Terms(coeff, forces=(ZeroStrutForce(),), outputs=delayed)):
        batched = simulate_record(p, record.dt, u, terms, hold)
        monkeypatch.setattr(sim, "BATCHED_FROM", 10**9)
        one_by_one = simulate_record(p, record.dt, u, terms, hold)
        monkeypatch.undo()
        assert _rel(batched, one_by_one) < 1e-12
        assert _rel(batched, linear_outputs(p, record.dt, u, hold)) > 1e-3  # the segments did something


def test_the_batched_modal_forms_refuse_what_the_one_by_one_form_refuses(monkeypatch):
    """A segment whose modal form is not safe (here a pole near 0: c1 = 1 N/m under k1 = 1e5 N·s/m)
    makes the whole record take the per-segment path, which uses the block exponential for it."""
    import tire_start_ros.model.simulator as sim
    from tire_start_ros.model.params import QuarterCarParams
    from tire_start_ros.model.state_space import batched_modal_forms, modal_form, state_matrices

    p = QuarterCarParams(1.0, 2.0, 2500.0, 900.0, 10.0, 30.0)
    c1, k1 = np.array([2500.0, 1.0, 9000.0]), np.array([10.0, 1e5, 20.0])
    one_by_one = [modal_form(*state_matrices(p.with_tire(float(a), float(b)))[:2]) is not None
                  for a, b in zip(c1, k1, strict=True)]
    assert one_by_one == [True, False, True]
    assert batched_modal_forms(p, c1, k1) is None
    assert batched_modal_forms(p, c1[[0, 2]], k1[[0, 2]]) is not None
    n = 900
    rng = np.random.default_rng(3)
    u = np.column_stack([rng.normal(0, 10, n), np.zeros(n), np.zeros(n)])
    terms = Terms(Coefficients((0, 300, 600), np.repeat(c1 / p.c1, 300), np.repeat(k1 / p.k1, 300)))
    y = simulate_record(p, 0.002, u, terms)
    monkeypatch.setattr(sim, "BATCHED_FROM", 10**9)
    assert np.array_equal(y, simulate_record(p, 0.002, u, terms)) and np.all(np.isfinite(y))
