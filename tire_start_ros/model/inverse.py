"""Inverse use of the seed's eq. 8: recover the force from measured displacements.

Forward, eq. 8 reads x = A F with A[n, k] = K(t_n - t_{k+1/2}) dt for k < n (zero diagonal:
x(t_n) depends on F_0 .. F_{n-1} only). Row 0 is identically zero and carries no information, so
the inverse uses rows x_1 .. x_{N-1} against F_0 .. F_{N-1}. Shifted by one sample this is lower
triangular with diagonal K(dt/2) dt, which is tiny: K_1(0) = 0 because X1/F has relative degree 2
(K_1(t) ~ t / m1 near 0), K_2(t) ~ t^2 (degree 3). Force content near the Nyquist frequency, far
above the wheel-hop mode, reaches x only through such small values, so a plain solve amplifies the
noise by cond(A): measured ~9.3e3 for x1 (adverse preset, dt = 1 ms, N = 200..1600, nearly
independent of N: the midpoint-sampled K_1 has its sampling zero at z = -1) and, for x2, ~1e5
plus one singular value at rounding level (~1e-22 relative: the midpoint-sampled K_2 has a
sampling zero at z = -5.8, outside the unit circle). With 1 % noise that is
far too much, hence Tikhonov regularisation,

    F_lambda = argmin ||W (A F - x)||^2 + lambda^2 ||L F||^2,

with L = I (order 0) or a first/second difference (order 1/2) and lambda chosen automatically by
generalised cross-validation (GCV, default) or the corner of the L-curve. W scales each output by
its noise level (or its RMS), so stacking x1 with x2 of very different size stays fair.

The last force sample F_{N-1} acts on no row at all and the last few act only through the tiny
leading kernel values: they are set by the penalty (zero for order 0, smooth extrapolation for
order 1/2), not by the data. Nothing is cut off; the returned force has the length of x.

Cost: dense SVDs, O(N^3) time and O(N^2) memory (measured on a shared 2-core machine: N = 800
about 0.5 s, N = 2000 about 20 s). N > MAX_SAMPLES is refused with a ValueError.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.linalg import solveh_banded
from scipy.optimize import minimize_scalar

from tire_start_ros.model.kernels import Kernel
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.toeplitz import toeplitz_matrix

Criterion = Literal["gcv", "lcurve"]
MAX_SAMPLES = 3000
"""Above this the O(N^3) SVDs take minutes: refused."""


@dataclass(frozen=True)
class ForceEstimate:
    """The recovered force and how it was chosen.

    ``force`` (N,) at t_k = k dt held per sample (the input convention of ``simulate``);
    ``lam`` the regularisation parameter; ``residual_norm`` ||W (A F - x)||; ``solution_norm``
    ||L F||; ``lambdas`` with ``criterion`` (GCV function or L-curve curvature), ``residuals`` and
    ``solution_norms`` on the scanned grid, for plotting; ``outputs`` the outputs used;
    ``condition_number`` of the weighted stacked A (computed on demand).
    """

    force: np.ndarray
    lam: float
    method: str
    order: int
    residual_norm: float
    solution_norm: float
    lambdas: np.ndarray
    criterion: np.ndarray
    residuals: np.ndarray
    solution_norms: np.ndarray
    outputs: tuple[str, ...]
    singular_values: np.ndarray = field(repr=False)
    """Singular values of the standard-form matrix kept for the filter (numerical rank)."""
    system_matrix: np.ndarray = field(repr=False)
    """The weighted, stacked A (rows 1..N-1 of each output) that was inverted."""

    @property
    def condition_number(self) -> float:
        """sigma_max / sigma_min of the weighted, stacked A, before regularisation (one SVD).

        Taken over F_0 .. F_{N-2}: the column of F_{N-1} is identically zero (no row sees it).
        """
        s = np.linalg.svd(self.system_matrix[:, :-1], compute_uv=False)
        return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def difference_operator(n: int, order: int) -> np.ndarray:
    """L of shape (n - order, n): identity, first or second forward difference."""
    if order not in (0, 1, 2):
        raise ValueError(f"order must be 0, 1 or 2 (penalty on F, F' or F''), got {order}")
    L = np.eye(n)
    for _ in range(order):
        L = L[1:] - L[:-1]
    return L


def _null_space_basis(n: int, order: int) -> np.ndarray:
    """Orthonormal basis of the null space of L: constants (order 1), + linear ramps (order 2)."""
    if order == 0:
        return np.zeros((n, 0))
    t = np.linspace(-1.0, 1.0, n)
    W = np.vander(t, order, increasing=True)
    return np.linalg.qr(W)[0]


def _difference_pinv(L: np.ndarray, order: int) -> np.ndarray:
    """L^+ = L^T (L L^T)^-1 for a full-row-rank difference operator; L L^T is banded, so O(N^2)."""
    LLt = L @ L.T
    bands = np.zeros((order + 1, LLt.shape[0]))
    for d in range(order + 1):  # upper banded storage for solveh_banded
        bands[order - d, d:] = np.diagonal(LLt, d)
    return solveh_banded(bands, L).T


def _stack_system(
    params: QuarterCarParams, dt: float, outputs: dict[str, np.ndarray],
    noise_std: dict[str, float | None],
) -> tuple[np.ndarray, np.ndarray, int]:
    n_values = {len(v) for v in outputs.values()}
    if len(n_values) != 1:
        raise ValueError(f"x1 and x2 must have the same length, got {sorted(n_values)}")
    n = n_values.pop()
    if n < 3:
        raise ValueError(f"need at least 3 samples, got {n}")
    if n > MAX_SAMPLES:
        raise ValueError(
            f"recover_force: N = {n} samples needs an O(N^3) SVD of a {n} x {n} matrix "
            f"(limit N = {MAX_SAMPLES}, already about a minute); split the record into windows "
            "or decimate it"
        )
    kernel = Kernel(params)
    rows, rhs = [], []
    for name, x in outputs.items():
        scale = noise_std.get(name)
        if scale is None:
            scale = float(np.sqrt(np.mean(x**2)))
        if not (scale > 0 and np.isfinite(scale)):
            raise ValueError(f"{name}: cannot weight by a zero or non-finite scale ({scale})")
        A = toeplitz_matrix(params, dt, n, name, "force", kernel)
        rows.append(A[1:] / scale)  # row 0 is zero: x(0) depends on no force sample
        rhs.append(x[1:] / scale)
    return np.vstack(rows), np.concatenate(rhs), n


def _filter(s: np.ndarray, lam: float) -> np.ndarray:
    s2 = s * s
    return s2 / (s2 + lam * lam)


def recover_force(
    params: QuarterCarParams,
    dt: float,
    x1: np.ndarray | None = None,
    x2: np.ndarray | None = None,
    method: Criterion = "gcv",
    order: int = 1,
    lam: float | None = None,
    noise_std: tuple[float | None, float | None] = (None, None),
    n_lambdas: int = 200,
) -> ForceEstimate:
    """Tikhonov solution of eq. 8 for F given x1 and/or x2 sampled at t_n = n dt (n = 0..N-1).

    ``method`` picks lambda by GCV or L-curve corner unless ``lam`` fixes it (``lam=0`` is the
    unregularised pseudo-inverse). ``order`` 0/1/2 penalises F, its first or second difference.
    Default 1: a static load is not penalised, whereas order 0 pulls F towards zero (measured
    ~8 % RMS error on a 1 kN step against ~2.5 % for order 1). ``noise_std`` (per output, metres)
    weights the stacked rows; default is each output's RMS.
    """
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt}")
    if method not in ("gcv", "lcurve"):
        raise ValueError(f"unknown method {method!r} (choose 'gcv' or 'lcurve')")
    given = {
        name: np.asarray(v, dtype=float).ravel()
        for name, v in (("x1", x1), ("x2", x2)) if v is not None
    }
    if not given:
        raise ValueError("give at least one measured output, x1 or x2")
    for name, v in given.items():
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} contains NaN or Inf")
    A, b, n = _stack_system(params, dt, given, dict(zip(("x1", "x2"), noise_std, strict=True)))
    L = difference_operator(n, order)

    # Standard form (Elden): F = L_A^+ y + F0 with F0 in null(L) fitted by least squares,
    # so min ||A F - b||^2 + lam^2 ||L F||^2 becomes min ||Abar y - bbar||^2 + lam^2 ||y||^2.
    Wn = _null_space_basis(n, order)
    if order == 0:
        LA_pinv, F0 = np.eye(n), np.zeros(n)
    else:
        AW = A @ Wn
        T = np.linalg.pinv(AW)  # (p, m)
        L_pinv = _difference_pinv(L, order)  # (n, n - p)
        LA_pinv = L_pinv - Wn @ (T @ (A @ L_pinv))
        F0 = Wn @ (T @ b)
    Abar = A @ LA_pinv
    bbar = b - A @ F0
    U, s, Vt = np.linalg.svd(Abar, full_matrices=False)
    # Drop numerically zero singular values (for order > 0 the directions of A null(L), which
    # F0 already fits): left in, they would add a spurious unit to the GCV degrees of freedom.
    keep = s > s[0] * max(Abar.shape) * np.finfo(float).eps
    U, s, Vt = U[:, keep], s[keep], Vt[keep]
    beta = U.T @ bbar
    outside = max(float(bbar @ bbar - beta @ beta), 0.0)  # part of b no solution can reach
    xi = beta / s
    p = Wn.shape[1]
    m = len(b)

    def residual_sq(lmb: float) -> float:
        return float(np.sum(((1 - _filter(s, lmb)) * beta) ** 2) + outside)

    def seminorm(lmb: float) -> float:
        return float(np.linalg.norm(_filter(s, lmb) * xi))

    def gcv(lmb: float) -> float:
        dof = m - p - float(np.sum(_filter(s, lmb)))
        return residual_sq(lmb) / dof**2

    def neg_curvature(lmb: float) -> float:
        # Curvature of (log rho, log eta), Hansen's lcfun formulas (regtools).
        f = _filter(s, lmb)
        cf = 1 - f
        eta, rho = seminorm(lmb), np.sqrt(residual_sq(lmb))
        f1 = -2 * f * cf / lmb
        f2 = -f1 * (3 - 4 * f) / lmb
        phi, psi = np.sum(f * f1 * xi**2), np.sum(cf * f1 * beta**2)
        dphi = np.sum((f1**2 + f * f2) * xi**2)
        dpsi = np.sum((-(f1**2) + cf * f2) * beta**2)
        deta, drho = phi / eta, -psi / rho
        ddeta = dphi / eta - deta * deta / eta
        ddrho = -dpsi / rho - drho * drho / rho
        dle, dlr = deta / eta, drho / rho
        ddle, ddlr = ddeta / eta - dle**2, ddrho / rho - dlr**2
        return float(-(dlr * ddle - ddlr * dle) / (dlr**2 + dle**2) ** 1.5)

    # Scan from the largest singular value down to where rounding (eps * sigma_max) dominates.
    lo = max(float(s[-1]), 1e-14 * float(s[0]))
    lambdas = np.logspace(np.log10(lo), np.log10(float(s[0])), n_lambdas)
    crit_fun = gcv if method == "gcv" else neg_curvature
    values = np.array([crit_fun(lmb) for lmb in lambdas])
    if lam is None:
        i = int(np.argmin(values))
        a, c = lambdas[max(i - 1, 0)], lambdas[min(i + 1, n_lambdas - 1)]
        res = minimize_scalar(
            lambda u: crit_fun(10.0**u), bounds=(np.log10(a), np.log10(c)), method="bounded"
        )
        lam = float(10.0**res.x) if res.fun <= values[i] else float(lambdas[i])
    elif not (lam >= 0 and np.isfinite(lam)):
        raise ValueError(f"lam must be a finite number >= 0, got {lam}")
    y = Vt.T @ (_filter(s, lam) * xi) if lam > 0 else Vt.T @ xi
    F = LA_pinv @ y + F0
    criterion = values if method == "gcv" else -values
    return ForceEstimate(
        force=F,
        lam=float(lam),
        method=method,
        order=order,
        residual_norm=float(np.linalg.norm(A @ F - b)),
        solution_norm=float(np.linalg.norm(L @ F)),
        lambdas=lambdas,
        criterion=criterion,
        residuals=np.sqrt([residual_sq(lmb) for lmb in lambdas]),
        solution_norms=np.array([seminorm(lmb) for lmb in lambdas]),
        outputs=tuple(given),
        singular_values=s,
        system_matrix=A,
    )
