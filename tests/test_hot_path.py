"""The fit's hot path (issue 15, goal 5): shortcuts that must give the answers of the plain forms.

A diagnosis simulates tens of thousands of times; these shortcuts take Python overhead out of each
simulation. Each is checked here against the plain computation it replaces.
"""

from __future__ import annotations

import numpy as np
import pytest

from tire_start_ros.core.errors import ParameterError
from tire_start_ros.model.params import MAX_RATE, QuarterCarParams
from tire_start_ros.model.state_space import MODAL_CONDITION_LIMIT, ill_conditioned
from tire_start_ros.model.terms import Coefficients


def test_condition_shortcut_decides_as_the_condition_number():
    """The Frobenius bound passes only matrices whose exact condition number is below the limit;
    the others are decided by np.linalg.cond, on stacks and single matrices, real and complex."""
    rng = np.random.default_rng(0)
    mats = []
    for scale in np.logspace(-1, 9, 60):  # from well to badly conditioned
        u, _ = np.linalg.qr(rng.standard_normal((4, 4)))
        v, _ = np.linalg.qr(rng.standard_normal((4, 4)))
        mats.append(u @ np.diag([1.0, 0.5, 0.3, 1.0 / scale]) @ v)
    stack = np.stack(mats)
    want = np.linalg.cond(stack) > MODAL_CONDITION_LIMIT
    assert want.any() and not want.all()
    inv = np.linalg.inv(stack)
    np.testing.assert_array_equal(ill_conditioned(stack, inv), want)
    np.testing.assert_array_equal(ill_conditioned(stack.astype(complex) * 1j, inv / 1j), want)
    for m, w in zip(mats, want, strict=True):
        assert bool(ill_conditioned(m, np.linalg.inv(m))) == bool(w)


def test_segment_means_are_the_means_of_the_scaled_factors_and_kept_per_length():
    rng = np.random.default_rng(1)
    n = 5000
    f_c, f_k = 1.0 + rng.random(n), rng.random(n)
    coeff = Coefficients((0, 17, 900, 901, 4000, 6000), f_c, f_k)
    p = QuarterCarParams(25.0, 700.0, 1.5e5, 2.2e4, 10.0, 2000.0)
    bounds, c1, k1 = coeff.segment_values(p, n)
    assert bounds == [0, 17, 900, 901, 4000, n]
    for j, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        assert c1[j] == pytest.approx(np.mean(p.c1 * f_c[a:b]), rel=1e-13)
        assert k1[j] == pytest.approx(np.mean(p.k1 * f_k[a:b]), rel=1e-13)
    q = p.with_tire(3.0e5, 20.0)  # other constants, the same factors: twice the values
    np.testing.assert_allclose(coeff.segment_values(q, n)[1], 2 * c1, rtol=1e-15)
    short = coeff.segment_values(p, 950)  # another length: its own segments
    assert short[0] == [0, 17, 900, 901, 950]
    assert short[1][-1] == pytest.approx(np.mean(p.c1 * f_c[901:950]), rel=1e-13)
    with pytest.raises(ValueError, match="coefficient factor has 5000 samples, the record 6000"):
        coeff.segment_values(p, 6000)


def test_constants_fast_check_refuses_what_the_full_checks_refuse():
    ok = QuarterCarParams(25.0, 700.0, 1.5e5, 2.2e4, 10.0, 2000.0)
    assert ok.tire_stiffness == 1.5e5
    assert type(QuarterCarParams(np.float64(25.0), 700, 1.5e5, 2.2e4, 10.0, 2000.0).wheel_mass) is float
    for bad, reason in [
        ((25.0, 700.0, float("nan"), 2.2e4, 10.0, 2000.0), "tire_stiffness: must be finite"),
        ((0.0, 700.0, 1.5e5, 2.2e4, 10.0, 2000.0), "wheel_mass: must be > 0"),
        ((25.0, 700.0, 1.5e5, 2.2e4, -1.0, 2000.0), "tire_damping: must be >= 0"),
        ((25.0, 700.0, 1.5e5, 2.2e4, 10.0, 2e16), "suspension_damping: 2e\\+16 is beyond"),
        ((1e-9, 700.0, 1.5e5, 2.2e4, 10.0, 2000.0), "give a mode of"),
        ((1e5, 700.0, 1.5e5, 2.2e4, 10.0, 1.01 * MAX_RATE * 700.0), "body_mass, suspension_damping"),
        ((25.0, 700.0, True, 2.2e4, 10.0, 2000.0), "tire_stiffness: expected a number"),
    ]:
        with pytest.raises(ParameterError, match=reason):
            QuarterCarParams(*bad)
    # just inside the rate limit passes (the shortcut defers to the exact test there)
    QuarterCarParams(1e5, 700.0, 1.5e5, 2.2e4, 0.0, 0.999999999999 * MAX_RATE * 700.0 - 1e-3)
