"""The three forward methods against scipy.signal.lsim, against each other, and against physics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model import laplace
from tire_start_ros.model.accuracy import errors_for_dt, lsim_zoh
from tire_start_ros.model.kernels import Kernel
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulate import METHODS, input_matrix, simulate
from tire_start_ros.model.state_space import state_matrices


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def inputs(kind: str, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    if kind == "step":
        return input_matrix(n, force=1000.0)
    if kind == "impulse":  # a 1 ms rectangular pulse of 1 kN at t = 10 ms
        f = np.zeros(n)
        f[int(0.01 / dt) : int(0.011 / dt)] = 1000.0
        return input_matrix(n, force=f)
    # random on all three inputs, smoothed so the midpoint rule sees a resolved signal
    raw = rng.standard_normal((n, 3)) * [1000.0, 0.01, 200.0]
    b, a = signal.butter(2, 0.05)
    return signal.lfilter(b, a, raw, axis=0)


@pytest.mark.parametrize("kind", ["step", "impulse", "random"])
@pytest.mark.parametrize("method", METHODS)
def test_methods_agree_with_lsim_on_a_fine_grid(preset_params, method, kind):
    dt, n = 2e-5, 3000  # fine: 1200 samples per wheel-hop period of the adverse tire
    u = inputs(kind, n, dt, np.random.default_rng(7))
    y = simulate(preset_params, dt, u, method)
    tol = 1e-10 if method == "state-space" else 2e-4  # midpoint error is O(dt^2)
    assert rel_err(y, lsim_zoh(preset_params, dt, u)) < tol


def test_convolution_equals_toeplitz_to_1e_10(preset_params):
    rng = np.random.default_rng(3)
    u = rng.standard_normal((2500, 3)) * [500.0, 0.005, 50.0]
    yt = simulate(preset_params, 1e-4, u, "toeplitz")
    yc = simulate(preset_params, 1e-4, u, "convolution")
    assert rel_err(yc, yt) < 1e-10


def test_error_shrinks_at_the_expected_order():
    params = load_model_params("adverse")
    coarse = errors_for_dt(params, 4e-4, smooth=False)
    fine = errors_for_dt(params, 2e-4, smooth=False)
    # held input: midpoint rectangles are second order, ZOH stepping is exact
    assert 3.5 < coarse["convolution"] / fine["convolution"] < 4.5
    assert fine["state-space"] < 1e-10
    coarse = errors_for_dt(params, 4e-4, smooth=True)
    fine = errors_for_dt(params, 2e-4, smooth=True)
    # a smooth input held per sample: the hold itself is first order for both
    for m in ("state-space", "convolution"):
        assert 1.6 < coarse[m] / fine[m] < 2.4


@pytest.mark.parametrize("method", ["state-space", "convolution"])
def test_static_deflection_is_force_over_tire_stiffness(preset_params, method):
    # 60 s lets the lightly damped quanser body mode settle; the Toeplitz form equals the
    # convolution form to 1e-10 (above), so it is not rebuilt here at 600k samples.
    dt = 1e-4
    y = simulate(preset_params, dt, input_matrix(int(60.0 / dt), force=100.0), method)
    static = 100.0 / preset_params.tire_stiffness
    # both masses end at F/c1: the suspension spring carries no static load from F
    assert y[-1, 0] == pytest.approx(static, rel=1e-3)
    assert y[-1, 1] == pytest.approx(static, rel=1e-3)


def test_poles_are_the_eigenvalues_of_the_state_matrix(preset_params):
    A, _, _ = state_matrices(preset_params)
    eig = np.linalg.eigvals(A)
    s = laplace.poles(preset_params)
    for z in s:
        assert np.min(np.abs(eig - z)) < 1e-9 * abs(z)
    mode_hz = sorted(m.natural_frequency_hz for m in laplace.modes(preset_params))
    eig_hz = sorted({round(abs(e) / (2 * np.pi), 9) for e in eig})
    assert mode_hz == pytest.approx(eig_hz, rel=1e-9)


def test_transfer_functions_match_the_state_space(preset_params):
    A, B, C = state_matrices(preset_params)
    for (out, inp) in [(o, i) for o in laplace.OUTPUTS for i in laplace.INPUTS]:
        num, den = laplace.transfer_function(preset_params, out, inp)
        i, j = laplace.OUTPUTS.index(out), laplace.INPUTS.index(inp)
        for s in (0.3j, 7.0 + 2j, 200j):
            g_tf = np.polyval(num, s) / np.polyval(den, s)
            g_ss = (C @ np.linalg.solve(s * np.eye(4) - A, B))[i, j]
            assert g_tf == pytest.approx(g_ss, rel=1e-9)


def test_seed_equations_5_and_6():
    # x1/F and x2/F are exactly the seed's eqs. 5 and 6
    p = load_model_params("adverse")
    num1, den = laplace.transfer_function(p, "x1", "force")
    num2, _ = laplace.transfer_function(p, "x2", "force")
    assert num1 == pytest.approx([p.m2, p.k2, p.c2])
    assert num2 == pytest.approx([p.k2, p.c2])
    s = 3.0 + 1.0j
    B = (p.m1 * s**2 + (p.k1 + p.k2) * s + p.c1 + p.c2) * (p.m2 * s**2 + p.k2 * s + p.c2) - (
        p.k2 * s + p.c2
    ) ** 2
    assert np.polyval(den, s) == pytest.approx(B, rel=1e-12)


def test_residue_kernel_equals_matrix_exponential_kernel(preset_params):
    t = np.linspace(0.0, 0.5, 101)
    a = Kernel(preset_params)(t)
    b = Kernel(preset_params, force_matrix_form=True)(t)
    assert Kernel(preset_params).form == "residue"
    assert np.max(np.abs(a - b)) < 1e-9 * np.max(np.abs(b))
    # K_1(0) = 0 and K_1'(0) = 1/m1: the transfer function has relative degree 2
    assert abs(a[0, 0, 0]) < 1e-12 * np.max(np.abs(a[:, 0, 0]))


def nearly_repeated_pole_params() -> QuarterCarParams:
    """Bisect the suspension damping to the edge where a complex pair turns into two real poles."""
    def make(k2: float) -> QuarterCarParams:
        return QuarterCarParams(1.0, 1.0, 1.0, 1.0, 0.0, k2)

    def complex_pairs(k2: float) -> int:
        return int(np.sum(np.abs(laplace.poles(make(k2)).imag) > 0))

    lo, hi = 0.1, 10.0
    n_lo = complex_pairs(lo)
    assert complex_pairs(hi) < n_lo
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if complex_pairs(mid) == n_lo:
            lo = mid
        else:
            hi = mid
    return make(lo)


def test_nearly_repeated_poles_are_handled_without_dividing_by_zero():
    p = nearly_repeated_pole_params()
    assert not laplace.poles_are_distinct(laplace.poles(p))
    with pytest.raises(ValueError, match="repeated"):
        laplace.residues(p)
    kernel = Kernel(p)
    assert kernel.form == "matrix"
    assert np.all(np.isfinite(kernel(np.linspace(0, 5, 50))))
    dt, n = 1e-2, 1500
    u = inputs("random", n, dt, np.random.default_rng(1))
    ref = lsim_zoh(p, dt, u)
    assert rel_err(simulate(p, dt, u, "state-space"), ref) < 1e-10
    yt = simulate(p, dt, u, "toeplitz")
    assert rel_err(simulate(p, dt, u, "convolution"), yt) < 1e-10
    assert rel_err(yt, ref) < 1e-3


def test_bad_inputs_are_refused():
    p = load_model_params("adverse")
    with pytest.raises(ValueError, match="NaN"):
        simulate(p, 1e-3, input_matrix(10, force=np.nan))
    with pytest.raises(ValueError, match="dt"):
        simulate(p, 0.0, input_matrix(10, force=1.0))
    with pytest.raises(ValueError, match="method"):
        simulate(p, 1e-3, input_matrix(10, force=1.0), "euler")  # type: ignore[arg-type]
