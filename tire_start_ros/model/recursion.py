"""Fast evaluation of a linear recursion s[n+1] = Phi s[n] + Gamma u[n], y[n] = C s[n].

A Python loop over samples costs microseconds per step (this is what ``scipy.signal.lsim`` does).
Here the samples are cut into blocks of L: inside a block the forced response is a small
lower-triangular Toeplitz product of Markov parameters C Phi^(i-1) Gamma (one BLAS call for all
blocks), and only the block-start states are carried sequentially (N/L small steps). No
eigen-decomposition is used, so repeated poles and defective Phi are handled like any other.
:func:`modal_recursion` is the faster form where the modes are distinct and well conditioned.
"""

from __future__ import annotations

import numpy as np

DEFAULT_BLOCK = 64


def simulate_recursion(
    Phi: np.ndarray,
    Gamma: np.ndarray,
    C: np.ndarray,
    u: np.ndarray,
    s0: np.ndarray | None = None,
    block: int = DEFAULT_BLOCK,
) -> tuple[np.ndarray, np.ndarray]:
    """Outputs y (N, p) and the final state s[N] for inputs u (N, m), starting from s0.

    y[n] depends on u[0..n-1] only (the contract's causality, as ``scipy.signal.dlsim``).
    """
    u = np.asarray(u, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    N, m = u.shape
    ns = Phi.shape[0]
    p = C.shape[0]
    s = np.zeros(ns) if s0 is None else np.asarray(s0, dtype=float).copy()
    if N == 0:
        return np.zeros((0, p)), s
    L = int(min(block, N))
    nb = -(-N // L)
    U = np.zeros((nb * L, m))
    U[:N] = u
    U = U.reshape(nb, L, m)

    # Powers Phi^i for i = 0..L.
    powers = np.empty((L + 1, ns, ns))
    powers[0] = np.eye(ns)
    for i in range(1, L + 1):
        powers[i] = Phi @ powers[i - 1]
    obs = C @ powers[:L]  # (L, p, ns): C Phi^i
    markov = obs @ Gamma  # (L, p, m): C Phi^i Gamma
    # Forced response inside a block: y[i] = sum_{j<i} C Phi^(i-1-j) Gamma u[j].
    T = np.zeros((L, p, L, m))
    for i in range(1, L):
        T[i, :, :i, :] = markov[i - 1 :: -1].transpose(1, 0, 2)[:, :i, :]
    forced = U.reshape(nb, L * m) @ T.reshape(L * p, L * m).T  # (nb, L*p)
    # State carried from block to block: s_{k+L} = Phi^L s_k + sum_j Phi^(L-1-j) Gamma u[k+j].
    R = powers[L - 1 :: -1][:L] @ Gamma  # (L, ns, m), R[j] = Phi^(L-1-j) Gamma
    drive = U.reshape(nb, L * m) @ R.transpose(0, 2, 1).reshape(L * m, ns)  # (nb, ns)
    PhiL = powers[L]
    starts = np.empty((nb, ns))
    for b in range(nb):
        starts[b] = s
        s = PhiL @ s + drive[b]
    free = np.einsum("ipn,bn->bip", obs, starts)  # (nb, L, p)
    y = (free + forced.reshape(nb, L, p)).reshape(nb * L, p)[:N]
    if nb * L != N:  # the padded tail must not move the final state: recompute it exactly
        s = starts[-1]
        for j in range(N - (nb - 1) * L):
            s = Phi @ s + Gamma @ u[(nb - 1) * L + j]
    return y, s


def modal_recursion(
    V: np.ndarray,
    Vinv: np.ndarray,
    mu: np.ndarray,
    modal_gamma: np.ndarray,
    C: np.ndarray,
    u: np.ndarray,
    s0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The same recursion in modal form, Phi = V diag(mu) V^-1 (``Vinv`` = V^-1), ``modal_gamma``
    = V^-1 Gamma.

    One first-order complex filter per mode, compiled (:func:`~tire_start_ros.model.compiled_modal.
    modal_filter`: one pass over the samples): about 20x faster than the blocked form at the
    analysis's sizes. The caller checks that V is well conditioned
    (:func:`tire_start_ros.model.state_space.modal_form`); y[n] depends on u[0..n-1] only.
    """
    from tire_start_ros.model.compiled_modal import modal_filter  # numba: loaded by the first call

    u = np.ascontiguousarray(u, dtype=float)
    if len(u) == 0:
        s_end = np.zeros(V.shape[0]) if s0 is None else np.asarray(s0, float).copy()
        return np.zeros((0, C.shape[0])), s_end
    ns = V.shape[0]
    q0 = np.zeros(ns, complex) if s0 is None else (Vinv @ np.asarray(s0, float)).astype(complex)
    y = np.empty((len(u), C.shape[0]))
    q_end = modal_filter(u, np.ascontiguousarray(modal_gamma, complex), np.asarray(mu, complex), q0,
                         np.ascontiguousarray(C @ V, complex), y)
    return y, np.real(V @ q_end)
