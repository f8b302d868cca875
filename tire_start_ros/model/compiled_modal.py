"""The modal recursion of the linear fast path compiled with numba (one pass, no temporaries).

:func:`~tire_start_ros.model.recursion.modal_recursion` computes, per mode j of
Phi = V diag(mu) V^-1, the first-order filter q_j[n+1] = mu_j q_j[n] + g_j[n] with the modal drive
g[n] = (V^-1 Gamma) u[n], then y[n] = Re(C V q[n]). In numpy that is three passes over (N, 4)
complex arrays (an einsum, ``lfilter`` per mode, an einsum); the analysis calls it tens of
thousands of times per diagnosis (every coefficient segment of every trial), where those passes
were most of its time (issue 15). Here it is one loop over the samples with the modes in registers.
Loaded only by the first call (numba's import costs ~0.45 s); ``cache=True`` as in
:mod:`~tire_start_ros.model.compiled_loop`.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _filter_span(u: np.ndarray, start: int, stop: int, modal_gamma: np.ndarray, mu: np.ndarray,
                 out_map: np.ndarray, q: np.ndarray, y: np.ndarray) -> None:
    """The recursion over samples [start, stop): y[n] = Re(out_map q), then q <- mu q + modal_gamma u[n]
    (q updated in place): the one loop of both filters below."""
    m = u.shape[1]
    ns = mu.shape[0]
    p = out_map.shape[0]
    for i in range(start, stop):
        for r in range(p):
            acc = 0.0
            for j in range(ns):
                acc += (out_map[r, j] * q[j]).real
            y[i, r] = acc
        for j in range(ns):
            g = 0.0j
            for k in range(m):
                g += modal_gamma[j, k] * u[i, k]
            q[j] = mu[j] * q[j] + g


@numba.njit(cache=True)
def modal_filter(u: np.ndarray, modal_gamma: np.ndarray, mu: np.ndarray, q0: np.ndarray,
                 out_map: np.ndarray, y: np.ndarray) -> np.ndarray:
    """y[n] = Re(out_map q[n]) for q[0] = q0, q[n+1] = mu q[n] + modal_gamma u[n]; returns q[N].

    u (N, m) real, modal_gamma (ns, m) and out_map (p, ns) complex, y (N, p) real, written."""
    q = q0.copy()
    _filter_span(u, 0, u.shape[0], modal_gamma, mu, out_map, q, y)
    return q


@numba.njit(cache=True)
def segmented_modal_filter(u: np.ndarray, bounds: np.ndarray, modal_gamma: np.ndarray, mu: np.ndarray,
                           out_map: np.ndarray, V: np.ndarray, Vinv: np.ndarray, jump: np.ndarray,
                           y: np.ndarray) -> np.ndarray:
    """:func:`modal_filter` over a record whose coefficients change at ``bounds`` (S + 1 sample
    indices), from rest; returns the real state z at the end.

    Segment j has its own modes (mu[j], modal_gamma[j], out_map[j], V[j], Vinv[j]); at its start the
    real state z = Re(V[j-1] q) of the segment before is carried over with ``jump[j]`` added to the
    state w (index 1: positions and velocities continuous, see simulator._linear) and taken into
    segment j's modes, q = Vinv[j] z."""
    ns = mu.shape[1]
    z = np.zeros(ns)
    q = np.zeros(ns, np.complex128)
    for s in range(len(bounds) - 1):
        if s > 0:
            for r in range(ns):
                acc = 0.0j
                for c in range(ns):
                    acc += V[s - 1, r, c] * q[c]
                z[r] = acc.real
            z[1] += jump[s]
            for r in range(ns):
                acc = 0.0j
                for c in range(ns):
                    acc += Vinv[s, r, c] * z[c]
                q[r] = acc
        _filter_span(u, bounds[s], bounds[s + 1], modal_gamma[s], mu[s], out_map[s], q, y)
    last = len(bounds) - 2
    for r in range(ns):
        acc = 0.0j
        for c in range(ns):
            acc += V[last, r, c] * q[c]
        z[r] = acc.real
    return z


@numba.njit(cache=True)
def partial_steps(out: np.ndarray, targets: np.ndarray, rows: np.ndarray, model_of: np.ndarray,
                  Phi: np.ndarray, Gamma0: np.ndarray, Gamma1: np.ndarray, z: np.ndarray, u: np.ndarray,
                  u_next: np.ndarray, linear: bool, frac: float) -> None:
    """out[targets[i]] = Phi[g] z[r] + Gamma0[g] u[r] (+ Gamma1[g] (u[r] + (u_next[r] − u[r])·frac)
    when ``linear``) with r = rows[i], g = model_of[r]: the sensor delay's fractional step of every
    sample by the matrices of its own step model (Phi (M, p, 4), Gamma0 and Gamma1 (M, p, m): the p
    output rows only). Per sample in Python (a product per model) it cost more than the simulation."""
    p = Phi.shape[1]
    ns = Phi.shape[2]
    m = Gamma0.shape[2]
    for i in range(len(targets)):
        r = rows[i]
        g = model_of[r]
        for k in range(p):
            acc = 0.0
            for j in range(ns):
                acc += Phi[g, k, j] * z[r, j]
            for j in range(m):
                acc += Gamma0[g, k, j] * u[r, j]
            if linear:
                for j in range(m):
                    acc += Gamma1[g, k, j] * (u[r, j] + (u_next[r, j] - u[r, j]) * frac)
            out[targets[i], k] = acc
