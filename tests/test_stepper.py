"""Exact stepping with coefficients that change between samples (what the warm-up needs)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.convolution import RecursiveConvolution, simulate_convolution
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulate import simulate
from tire_start_ros.model.stepper import StateSpaceStepper


def physical_rhs(p: QuarterCarParams, u: np.ndarray):
    """Contract §1 in physical coordinates, road height constant over the interval."""
    F, zr, Fa = u

    def rhs(_t, x):
        x1, v1, x2, v2 = x
        a1 = (-p.c1 * (x1 - zr) - p.k1 * v1 - p.c2 * (x1 - x2) - p.k2 * (v1 - v2) + F - Fa) / p.m1
        a2 = (-p.c2 * (x2 - x1) - p.k2 * (v2 - v1) + Fa) / p.m2
        return [v1, a1, v2, a2]

    return rhs


def test_state_is_carried_across_a_coefficient_change():
    cold, warm = load_model_params("adverse"), load_model_params("normal")
    rng = np.random.default_rng(11)
    dt, n, switch = 1e-3, 160, 80
    u = np.column_stack([rng.normal(0, 800, n), np.zeros(n), rng.normal(0, 100, n)])
    stepper = StateSpaceStepper(cold)
    x_ref = np.zeros(4)
    got, ref = [], []
    for k in range(n):
        p = cold if k < switch else warm
        stepper.set_params(p)
        stepper.set_inputs(*u[k])
        stepper.advance(dt)
        got.append(stepper.state)
        sol = solve_ivp(physical_rhs(p, u[k]), (0, dt), x_ref, method="DOP853", rtol=1e-12, atol=1e-18)
        x_ref = sol.y[:, -1]
        ref.append(x_ref)
    got, ref = np.array(got), np.array(ref)
    assert np.max(np.abs(got - ref)) < 1e-8 * np.max(np.abs(ref))

    # The convolution form cannot do this: swapping the kernel at the switch re-weights the whole
    # past input with the new coefficients, and the answer after the switch is visibly wrong.
    swapped = simulate_convolution(warm, dt, u)[switch + 1 :, 0]
    true_x1 = ref[switch:-1, 0]
    assert np.max(np.abs(swapped - true_x1)) > 0.05 * np.max(np.abs(true_x1))


def test_wheel_velocity_is_continuous_when_tire_damping_changes_on_a_raised_road():
    cold, warm = load_model_params("adverse"), load_model_params("normal")
    stepper = StateSpaceStepper(cold)
    stepper.set_inputs(0.0, 0.02, 0.0)  # 2 cm road step: v1 jumps by k1/m1 * 0.02
    stepper.advance(5e-3)
    before = stepper.state
    stepper.set_params(warm)
    assert np.array_equal(stepper.state, before)
    assert stepper.state[1] != 0.0


def test_stepper_equals_the_vectorised_state_space_for_constant_coefficients(preset_params):
    rng = np.random.default_rng(5)
    u = rng.normal(size=(500, 3)) * [300.0, 0.003, 30.0]
    y = simulate(preset_params, 1e-3, u, "state-space")
    stepper = StateSpaceStepper(preset_params)
    out = []
    for k in range(len(u)):
        out.append(stepper.state[[0, 2]])  # output at t_k, before u_k acts
        stepper.set_inputs(*u[k])
        stepper.advance(1e-3)
    assert np.max(np.abs(np.array(out) - y)) < 1e-12 * np.max(np.abs(y))


def test_uneven_steps_equal_fine_uniform_steps():
    p = load_model_params("adverse")
    a, b = StateSpaceStepper(p), StateSpaceStepper(p)
    a.set_inputs(1000.0)
    b.set_inputs(1000.0)
    for dt in (1e-3, 3e-3, 0.5e-3, 2.5e-3):
        a.advance(dt)
    for _ in range(70):
        b.advance(1e-4)
    assert np.allclose(a.state, b.state, rtol=1e-10, atol=1e-16)


def test_recursive_convolution_per_sample_equals_the_vectorised_sum():
    p = load_model_params("normal")
    u = np.random.default_rng(2).normal(size=(300, 3)) * [100.0, 0.001, 10.0]
    rc = RecursiveConvolution(p, 1e-3)
    per_sample = np.array([rc.push(row) for row in u])
    assert np.allclose(per_sample, simulate(p, 1e-3, u, "convolution"), rtol=1e-12, atol=1e-18)


def test_advance_refuses_a_negative_or_nan_step():
    s = StateSpaceStepper(load_model_params("adverse"))
    for dt in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="dt"):
            s.advance(dt)
    assert np.all(s.state == 0.0)


@pytest.mark.parametrize("dt", [1e-5, 1.0003e-3, 0.05, 2.0])
def test_any_dt_discretisation_equals_the_block_exponential(preset_params, dt):
    """Jittery stamps make every dt new: the modal formula must equal Van Loan's exponential."""
    from tire_start_ros.model.state_space import continuous, zoh_discretize

    A, B, modal = continuous(preset_params)
    assert modal is not None
    Phi, Gamma = zoh_discretize(A, B, dt)
    ref = np.hstack([Phi, Gamma])
    got = np.array(StateSpaceStepper(preset_params)._discretization(dt))
    assert np.max(np.abs(got - ref) / np.abs(ref).max(axis=1, keepdims=True)) < 1e-11


def test_nearly_repeated_poles_use_the_block_exponential():
    from test_model_methods import nearly_repeated_pole_params  # tests/ is on sys.path (pytest)

    from tire_start_ros.model.state_space import continuous

    stepper = StateSpaceStepper(nearly_repeated_pole_params())
    assert continuous(stepper.params)[2] is None
    stepper.set_inputs(1.0)
    stepper.advance(0.3)
    assert np.all(np.isfinite(stepper.state))
