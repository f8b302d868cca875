"""The compiled modal recursion (model/compiled_modal.py) against the blocked state recursion.

The blocked form (model/recursion.py: ``simulate_recursion``) shares no code with the modal one:
Markov parameters and block-start states, no eigen-decomposition. Both evaluate
s[n+1] = Phi s[n] + Gamma u[n], y[n] = C s[n], so they must agree to rounding, from rest and from
a state, with oscillating and with real (overdamped) modes, for any number of inputs and outputs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.recursion import modal_recursion, simulate_recursion
from tire_start_ros.model.state_space import continuous, discretize

SEED_NORMAL = QuarterCarParams(wheel_mass=30.0, body_mass=400.0, tire_stiffness=2.0e5,
                               suspension_stiffness=2.0e4, tire_damping=500.0, suspension_damping=1500.0)


def _modal(p: QuarterCarParams, dt: float):
    _, _, modal = continuous(p)
    assert modal is not None
    V, lam, Vinv, VinvB = modal
    return V, Vinv, np.exp(lam * dt), (np.expm1(lam * dt) / lam)[:, None] * VinvB


@pytest.mark.parametrize("scale_k", [1.0, 40.0])  # 40x damping: every mode real (overdamped)
@pytest.mark.parametrize("with_state", [False, True])
@pytest.mark.parametrize("outputs", [2, 4])
def test_modal_equals_blocked_recursion(scale_k: float, with_state: bool, outputs: int) -> None:
    rng = np.random.default_rng(int(scale_k) * 10 + with_state * 2 + outputs)
    p = replace(SEED_NORMAL, tire_damping=SEED_NORMAL.tire_damping * scale_k,
                suspension_damping=SEED_NORMAL.suspension_damping * scale_k)
    dt = 1e-3
    n = 3001
    u = np.column_stack([500.0 * rng.standard_normal(n), 0.01 * rng.standard_normal(n),
                         100.0 * rng.standard_normal(n)])
    C = np.eye(4) if outputs == 4 else np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    s0 = rng.standard_normal(4) * 1e-3 if with_state else None
    V, Vinv, mu, gamma = _modal(p, dt)
    if scale_k > 1.0:
        assert np.all(np.abs(mu.imag) < 1e-12), "the test's overdamped case must have real modes"
    y, s_end = modal_recursion(V, Vinv, mu, gamma, C, u, s0)
    Phi, Gamma = discretize(p, dt)
    y_ref, s_ref = simulate_recursion(Phi, Gamma, C, u, s0)
    scale = np.max(np.abs(y_ref), axis=0)
    assert np.all(scale > 0)
    assert np.max(np.abs(y - y_ref) / scale) < 1e-9
    assert np.allclose(s_end, s_ref, rtol=1e-8, atol=1e-12 * np.max(np.abs(s_ref)))
    assert y[0] == pytest.approx(C @ (np.zeros(4) if s0 is None else s0), abs=1e-15)  # y[0] is C s0


def test_empty_input_keeps_the_state() -> None:
    V, Vinv, mu, gamma = _modal(SEED_NORMAL, 1e-3)
    s0 = np.array([1e-3, -2e-3, 3e-3, 0.5])
    y, s_end = modal_recursion(V, Vinv, mu, gamma, np.eye(4), np.zeros((0, 3)), s0)
    assert y.shape == (0, 4)
    assert np.array_equal(s_end, s0)
