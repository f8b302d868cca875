"""The compiled ground truth (testing/truth.py) against the plain-Python RK4 of
tests/test_effects_edges.py, a second oracle written apart from it: the same car, the same
substeps, so the two agree to rounding (the laws are summed in another order)."""

from __future__ import annotations

import numpy as np
import pytest
from test_effects_edges import asymmetric_law, bump_law, rk4

from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing.truth import truth_simulate

NORMAL = load_model_params("normal")
DT, SUB = 0.005, 8


@pytest.fixture(scope="module")
def inputs() -> np.ndarray:
    """4 s of a random wheel force, road height and actuator force, held per sample."""
    rng = np.random.default_rng(7)
    n = int(4.0 / DT)
    return np.column_stack([800.0 * rng.standard_normal(n), np.cumsum(2e-4 * rng.standard_normal(n)),
                            100.0 * rng.standard_normal(n)])


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _travel(u: np.ndarray) -> float:
    lin = rk4(NORMAL, DT, u, sub=SUB)
    return float(np.std(lin[:, 0] - lin[:, 1]))


@pytest.mark.parametrize("case", ["linear", "asymmetric_damper", "bump_and_rebound_stops",
                                  "progressive_tire"])
def test_compiled_truth_equals_a_plain_python_rk4(inputs, case):
    p, u = NORMAL, inputs
    if case == "linear":
        eff, expect = {}, rk4(p, DT, u, sub=SUB)
    elif case == "asymmetric_damper":
        k_c = 2.0 * p.k2 / (1.0 + 3.0)
        eff = {"k2_compression": k_c, "k2_rebound": 3.0 * k_c}
        expect = rk4(p, DT, u, asymmetric_law(p, 3.0), SUB)
    elif case == "bump_and_rebound_stops":
        s = _travel(u)
        eff = {"bump_clearance": s, "rebound_clearance": 1.5 * s, "bump_stiffness": 10.0 * p.c2}
        expect = rk4(p, DT, u, bump_law(p, s, 1.5 * s, 10.0), SUB)
    else:
        qs = 0.01

        def tire(x1: float, zr: float) -> float:
            q = (zr - x1) / qs
            return p.c1 * qs * 0.5 * q * q

        eff, expect = {"b2": 0.5, "qs": qs}, rk4(p, DT, u, sub=SUB, tire_extra=tire)
    got = truth_simulate(p, DT, u, eff, sub=SUB)
    if case != "linear":  # the law acts: a truth that ignored it would fail below
        assert _relative(rk4(p, DT, u, sub=SUB), expect) > 1e-3
    assert _relative(got, expect) < 1e-9


def test_an_unknown_effect_key_is_refused(inputs):
    with pytest.raises(ValueError, match="unknown effect keys .'frction'"):
        truth_simulate(NORMAL, DT, inputs[:10], {"frction": 1.0})
