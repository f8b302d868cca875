"""Continuous state-space form of contract §1 and its exact zero-order-hold discretisation.

State z = [x1, w, x2, v2] with w = v1 - (k1/m1) zr. Writing the wheel velocity this way removes
the road velocity zr' from the equations: with a held (piecewise constant) road height, zr' is a
train of impulses and v1 jumps by (k1/m1)*dzr at each step, while w stays continuous. The inputs
are u = [F, zr, Fa]; the outputs x1 and x2 are states, so there is no direct feedthrough.

    x1' = w + (k1/m1) zr
    m1 w' = -(c1+c2) x1 - (k1+k2) w + c2 x2 + k2 v2 + F - Fa + (c1 - (k1+k2) k1/m1) zr
    x2' = v2
    m2 v2' = c2 x1 + k2 w - c2 x2 - k2 v2 + Fa + (k2 k1/m1) zr
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import expm

from tire_start_ros.model.params import QuarterCarParams

N_STATES = 4
N_INPUTS = 3
X1, W, X2, V2 = range(4)


def state_matrices(p: QuarterCarParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) with C selecting [x1, x2]."""
    A, B = system_matrices(p.m1, p.m2, p.c1, p.c2, p.k1, p.k2)
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return A, B, C


def system_matrices(m1: Any, m2: Any, c1: Any, c2: Any, k1: Any, k2: Any) -> tuple[np.ndarray, np.ndarray]:
    """A (..., 4, 4) and B (..., 4, 3) of the equations above, for floats or arrays of constants
    (a stack: one pair per entry, e.g. c1, k1 per coefficient segment)."""
    shape = np.broadcast(m1, m2, c1, c2, k1, k2).shape
    r = k1 / m1
    A = np.zeros((*shape, 4, 4))
    A[..., 0, 1] = 1.0
    A[..., 1, 0] = -(c1 + c2) / m1
    A[..., 1, 1] = -(k1 + k2) / m1
    A[..., 1, 2] = c2 / m1
    A[..., 1, 3] = k2 / m1
    A[..., 2, 3] = 1.0
    A[..., 3, 0] = c2 / m2
    A[..., 3, 1] = k2 / m2
    A[..., 3, 2] = -c2 / m2
    A[..., 3, 3] = -k2 / m2
    B = np.zeros((*shape, 4, 3))
    B[..., 0, 1] = r
    B[..., 1, 0] = 1.0 / m1
    B[..., 1, 1] = (c1 - (k1 + k2) * r) / m1
    B[..., 1, 2] = -1.0 / m1
    B[..., 3, 1] = k2 * r / m2
    B[..., 3, 2] = 1.0 / m2
    return A, B


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation for inputs held constant over each step (zero-order hold).

    Phi = exp(A dt), Gamma = int_0^dt exp(A s) ds B, both from one exponential of the block
    matrix [[A, B], [0, 0]] * dt (Van Loan), which needs no inverse of A.
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def midpoint_discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The seed's midpoint rectangles written as a recursion: Gamma = exp(A dt/2) B dt.

    Summing x(t_n) = sum_{k<n} K(t_n - t_{k+1/2}) u_k dt with K(t) = C exp(A t) B gives
    s_{k+1} = exp(A dt) s_k + exp(A dt/2) B dt u_k. Gamma differs from the exact ZOH Gamma by
    O(dt^3) per step, so the midpoint sum is second-order accurate.
    """
    return expm(A * dt), expm(A * (dt / 2)) @ B * dt


def physical_state(z: np.ndarray, p: QuarterCarParams, road_height: float) -> np.ndarray:
    """[x1, v1, x2, v2] from the internal state [x1, w, x2, v2] at the given road height."""
    x = np.array(z, dtype=float)
    x[W] = z[W] + p.k1 / p.m1 * road_height
    return x


def internal_state(x: np.ndarray, p: QuarterCarParams, road_height: float) -> np.ndarray:
    """Inverse of :func:`physical_state`."""
    z = np.array(x, dtype=float)
    z[W] = x[W] - p.k1 / p.m1 * road_height
    return z


# --- the one discretisation of the stepper and the simulator ------------------------------------

# Eigenvector matrices worse conditioned than this fall back to the block exponential.
MODAL_CONDITION_LIMIT = 1e6
_CACHE_SIZE = 4096
Modal = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # (V, lambda, V^-1, V^-1 B)
_modal_cache: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray, Modal | None]] = {}
_discrete_cache: dict[tuple, tuple[np.ndarray, ...]] = {}  # (constants, dt[, hold]) -> matrices


def params_key(p: QuarterCarParams) -> tuple[float, ...]:
    return (p.m1, p.m2, p.c1, p.c2, p.k1, p.k2)


def modal_form(A: np.ndarray, B: np.ndarray) -> Modal | None:
    """(V, lambda, V^-1, V^-1 B) of A = V diag(lambda) V^-1, or None where that is not safe.

    Then Phi(dt) = V diag(e^(lambda dt)) V^-1 and Gamma(dt) = V diag((e^(lambda dt) - 1)/lambda)
    V^-1 B exactly, a few microseconds for any dt instead of a 7x7 matrix exponential. Repeated
    poles (ill-conditioned V) or a pole at 0 use :func:`zoh_discretize`.
    """
    lam, V = np.linalg.eig(A)
    if np.min(np.abs(lam)) < 1e-9 * max(1.0, np.max(np.abs(lam))):  # a pole at 0
        return None
    try:
        Vinv = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return None
    if np.any(ill_conditioned(V, Vinv)):
        return None
    return V, lam, Vinv, Vinv @ B


def ill_conditioned(V: np.ndarray, Vinv: np.ndarray) -> np.ndarray:
    """cond₂(V) > MODAL_CONDITION_LIMIT for each matrix of a stack (..., 4, 4), given its inverse.

    ‖V‖_F·‖V⁻¹‖_F bounds cond₂(V) = σ_max/σ_min from above, so where that product is below the
    limit the matrix passes without the SVD :func:`numpy.linalg.cond` takes (a fit asks tens of
    thousands of times, nearly always for well-conditioned modes); only the others are decided by
    the exact condition number, so the answer is that of ``np.linalg.cond(V) > limit``."""
    bound_sq = np.sum(np.abs(V) ** 2, axis=(-2, -1)) * np.sum(np.abs(Vinv) ** 2, axis=(-2, -1))
    out = np.zeros(bound_sq.shape, dtype=bool)
    doubt = ~(bound_sq < MODAL_CONDITION_LIMIT**2 * (1.0 - 1e-9))
    if np.any(doubt):
        out[doubt] = np.linalg.cond(V[doubt]) > MODAL_CONDITION_LIMIT
    return out


def continuous(p: QuarterCarParams) -> tuple[np.ndarray, np.ndarray, Modal | None]:
    """(A, B, modal form or None) of these constants, cached (a fit asks for the same ones often)."""
    key = params_key(p)
    hit = _modal_cache.get(key)
    if hit is None:
        if len(_modal_cache) >= _CACHE_SIZE:
            _modal_cache.pop(next(iter(_modal_cache)))
        A, B, _ = state_matrices(p)
        hit = _modal_cache[key] = (A, B, modal_form(A, B))
    return hit


def prefetch_continuous(params: list[QuarterCarParams]) -> None:
    """Put the modal forms of many constants into :func:`continuous`'s cache at once.

    One batched LAPACK call for all of them instead of one call per set (a coefficient segment
    each: the analysis asks for tens of thousands). Each matrix is still decomposed alone by the
    same routine, so the numbers are those of :func:`modal_form`; matrices with only real
    eigenvalues (which :func:`numpy.linalg.eig` returns as real arrays) are finished as real ones.
    Anything unusual (a failed decomposition) is left to :func:`continuous`.
    """
    todo: dict[tuple[float, ...], QuarterCarParams] = {}
    for q in params:
        key = params_key(q)
        if key not in _modal_cache and key not in todo:
            todo[key] = q
    if len(todo) < 2 or len(todo) > _CACHE_SIZE // 2:
        return
    AB = [state_matrices(q)[:2] for q in todo.values()]
    try:
        lam, V = np.linalg.eig(np.stack([a for a, _ in AB]))
    except np.linalg.LinAlgError:
        return
    real = np.all(lam.imag == 0.0, axis=1) & np.all(V.imag == 0.0, axis=(1, 2))
    forms: dict[int, Modal | None] = {}
    for is_real in (True, False):
        group = np.flatnonzero(real == is_real)
        if len(group) == 0:
            continue
        lam_g, V_g = (lam[group].real, V[group].real) if is_real else (lam[group], V[group])
        absl = np.abs(lam_g)
        tiny = np.min(absl, axis=1) < 1e-9 * np.maximum(1.0, np.max(absl, axis=1))
        try:
            Vinv_g = np.linalg.inv(V_g)
            safe = ~tiny & ~ill_conditioned(V_g, Vinv_g)
            V_s, lam_s, Vinv = V_g[safe], lam_g[safe], Vinv_g[safe]
            VinvB = Vinv @ np.stack([AB[i][1] for i in group[safe]]) if len(V_s) else V_s
        except np.linalg.LinAlgError:
            continue
        forms.update((int(i), None) for i in group[~safe])
        forms.update((int(i), (V_s[j], lam_s[j], Vinv[j], VinvB[j])) for j, i in enumerate(group[safe]))
    for i, key in enumerate(todo):
        if i in forms:
            if len(_modal_cache) >= _CACHE_SIZE:
                _modal_cache.pop(next(iter(_modal_cache)))
            _modal_cache[key] = (AB[i][0], AB[i][1], forms[i])


def batched_modal_forms(p: QuarterCarParams, c1: np.ndarray, k1: np.ndarray) -> Modal | None:
    """Stacks (V, lambda, V^-1, V^-1 B), complex, of the constants ``p`` with the tire's c1[j], k1[j]
    (S segments of a record), or None when any of them is not safe for the modal form (then the
    caller takes the per-segment path, which falls back to the block exponential where needed).

    The matrices are :func:`system_matrices`' (those of :func:`state_matrices`); one batched LAPACK
    call decomposes them all, as :func:`prefetch_continuous` does, with the same safety test as
    :func:`modal_form`."""
    A, B = system_matrices(p.m1, p.m2, c1, p.c2, k1, p.k2)
    try:
        lam, V = np.linalg.eig(A)
        absl = np.abs(lam)
        if np.any(np.min(absl, axis=1) < 1e-9 * np.maximum(1.0, np.max(absl, axis=1))):
            return None
        V = V.astype(complex, copy=False)
        lam = lam.astype(complex, copy=False)
        Vinv = np.linalg.inv(V)
        if np.any(ill_conditioned(V, Vinv)):
            return None
    except np.linalg.LinAlgError:
        return None
    return V, lam, Vinv, Vinv @ B


def discretize(p: QuarterCarParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of the exact zero-order-hold step of length dt (cached; do not modify them).

    The modal form where it is safe, else the Van Loan block exponential: the stepper's per-sample
    step and the whole-record simulator both take their matrices from here.
    """
    key = (params_key(p), float(dt))
    hit = _discrete_cache.get(key)
    return hit if hit is not None else _store(key, _zoh_matrices(p, dt))


def _zoh_matrices(p: QuarterCarParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
    A, B, modal = continuous(p)
    return zoh_discretize(A, B, dt) if modal is None else modal_matrices(modal, dt)


def modal_matrices(modal: Modal, dt: float, first_order: bool = False) -> tuple[np.ndarray, ...]:
    """(Phi, Gamma) of a step dt from a modal form (V, lambda, V^-1, V^-1 B), or with
    ``first_order`` (Phi, Gamma0, Gamma1) of inputs linear over it (:func:`first_order_weights`).
    Stacks of modal forms (:func:`batched_modal_forms`) give stacks of matrices."""
    V, lam, Vinv, VinvB = modal

    def cols(d: np.ndarray) -> np.ndarray:  # V diag(d): d scales V's columns
        return V * d[..., None, :]

    Phi = (cols(np.exp(lam * dt)) @ Vinv).real
    if not first_order:
        return Phi, (cols(np.expm1(lam * dt) / lam) @ VinvB).real
    g, w1 = first_order_weights(lam, dt)
    return Phi, (cols(g - w1) @ VinvB).real, (cols(w1) @ VinvB).real


def _store(key: tuple, matrices: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """Put read-only ``matrices`` into the discretisations' cache (the oldest out when full)."""
    if len(_discrete_cache) >= _CACHE_SIZE:
        _discrete_cache.pop(next(iter(_discrete_cache)))
    for a in matrices:
        a.setflags(write=False)
    _discrete_cache[key] = matrices
    return matrices


def first_order_weights(lam: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Per mode λ: (g, w1) with g = ∫₀^dt e^{λσ} dσ = (e^{λdt} − 1)/λ, the weight of a held input,
    and w1 = ∫₀^dt e^{λ(dt−s)} s/dt ds = (e^{λdt} − 1 − λdt)/(λ² dt), the weight of the step's end
    value of an input linear over the step (its start value's weight is g − w1). A series where
    λdt is small (the closed form loses digits there)."""
    a = lam * dt
    g = np.expm1(a) / lam
    small = np.abs(a) < 1e-3
    safe = np.where(small, 1.0, a)
    w1 = np.where(small, dt * (0.5 + a / 6.0 + a * a / 24.0 + a**3 / 120.0),
                  (np.expm1(safe) - safe) / (lam * safe))
    return g, w1


def discretize_first_order(p: QuarterCarParams, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi, Gamma0, Gamma1) of the exact step of length dt for inputs linear over it (first-order
    hold): x(t + dt) = Phi x(t) + Gamma0 u(t) + Gamma1 u(t + dt); Gamma0 + Gamma1 = Gamma of
    :func:`discretize`. Cached like it (do not modify them)."""
    key = (params_key(p), float(dt), "first_order")
    hit = _discrete_cache.get(key)
    return hit if hit is not None else _store(key, _first_order_matrices(p, dt))


def _first_order_matrices(p: QuarterCarParams, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A, B, modal = continuous(p)
    if modal is not None:
        return modal_matrices(modal, dt, first_order=True)
    # Van Loan: the exponential of [[A, B, 0], [0, 0, I/dt], [0, 0, 0]]·dt holds Phi, Gamma, Gamma1
    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A * dt
    M[:n, n : n + m] = B * dt
    M[n : n + m, n + m :] = np.eye(m)
    E = expm(M)
    return E[:n, :n], E[:n, n : n + m] - E[:n, n + m :], E[:n, n + m :]


Rows = tuple[tuple[float, ...], ...]


def step_rows(p: QuarterCarParams, dt: float) -> Rows:
    """The rows of [Phi | Gamma] as plain floats: what :func:`zoh_step` takes."""
    Phi, Gamma = discretize(p, dt)
    return tuple(tuple(float(v) for v in row) for row in np.hstack([Phi, Gamma]))


def zoh_step(rows: Rows, z: tuple[float, ...] | list[float], u: tuple[float, float, float]
             ) -> tuple[float, float, float, float]:
    """One exact step z <- Phi z + Gamma u on plain floats (a 4x4 product in Python costs less
    than numpy's call overhead at this size): the step of the stepper and of the simulator's loop."""
    z0, z1, z2, z3 = z
    u0, u1, u2 = u
    r0, r1, r2, r3 = rows
    return (
        r0[0] * z0 + r0[1] * z1 + r0[2] * z2 + r0[3] * z3 + r0[4] * u0 + r0[5] * u1 + r0[6] * u2,
        r1[0] * z0 + r1[1] * z1 + r1[2] * z2 + r1[3] * z3 + r1[4] * u0 + r1[5] * u1 + r1[6] * u2,
        r2[0] * z0 + r2[1] * z1 + r2[2] * z2 + r2[3] * z3 + r2[4] * u0 + r2[5] * u1 + r2[6] * u2,
        r3[0] * z0 + r3[1] * z1 + r3[2] * z2 + r3[3] * z3 + r3[4] * u0 + r3[5] * u1 + r3[6] * u2,
    )


# --- the forces, one definition (the node's outputs, the simulator's terms, the analysis) -------


def tire_force(p: QuarterCarParams, x1: Any, v1: Any, zr: Any) -> Any:
    """Dynamic road force on the wheel, c1 (zr − x1) − k1 x1' (N, up +; floats or arrays).

    From the static equilibrium (displacements are), so the static load is not in it; the road
    velocity's impulse k1 zr' is in v1's jump at a road step, not here."""
    return p.c1 * (zr - x1) - p.k1 * v1


def strut_force(p: QuarterCarParams, x1: Any, v1: Any, x2: Any, v2: Any) -> Any:
    """Spring + damper force on the body, c2 (x1 − x2) + k2 (x1' − x2') (N; floats or arrays)."""
    return p.c2 * (x1 - x2) + p.k2 * (v1 - v2)
