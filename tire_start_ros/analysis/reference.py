"""A black-box linear reference model (contract §5 ``reference``): what a linear model of any
structure reaches on the same data, with no physics in it.

Model (discrete time, inputs held per sample): x[n+1] = A x[n] + B u[n],
y[n] = C x[n] + D u[n] + offsets, simulated from rest (x0 = 0), as the physical model is.

Method:

1. **Subspace estimate of A and C**: PO-MOESP (Verhaegen, "Identification of the deterministic
   part of MIMO state space models given in innovations form from input-output data",
   Automatica 30(1), 1994; Van Overschee & De Moor, *Subspace Identification for Linear Systems*,
   Kluwer 1996, ch. 4; the family of N4SID). The L of the LQ factorisation of the block-Hankel
   matrix [U_f; U_p; Y_p; Y_f] (from the Cholesky factor of its Gram matrix), past inputs and
   outputs as instruments; the SVD of the part of Y_f they explain gives the extended
   observability matrix, C is its first block row and A follows from its shift invariance by least
   squares. One SVD serves every order. Unstable poles are reflected inside the unit circle.
2. **B, D and the offsets by output error**: given A and C the pure simulation from rest is linear
   in B, D and the offsets, so they are the exact least-squares output-error solution (Ljung,
   *System Identification*, 2nd ed. 1999, §10.6; separable least squares, §10.1).
3. **Output-error refinement** (Ljung §4.2 OE structure, §10.2): the poles and C refined by
   Levenberg-Marquardt on the simulation error, with B, D and the offsets eliminated by step 2 at
   every point (variable projection, Golub & Pereyra, SIAM J. Numer. Anal. 10, 1973; Kaufman's
   Jacobian, BIT 15, 1975; analytic sensitivities by filtering). A is block-diagonal: real poles
   λ = ±exp(−exp(θ)), and second-order sections in observer form for z² − σz + π whose poles are
   exp(s1,2) with s1,2 the roots of s² + βs + κ, β = e^θ0, κ = e^θ1: |λ| < 1 by construction (the
   stability guard), poles near 1 (oversampled data) well conditioned, and one smooth
   parametrisation whether the two poles are real or complex (the subspace step often returns a
   lightly damped pair as two real poles). One C entry of each block is fixed (the gauge: a
   block's state scale is free otherwise). Only improving steps are taken.
4. **Order by validation**: steps 1-3 (10 iterations) on the first (1 − selection_fraction) of the
   data for orders 1, 2, ...; each simulated from the start of the record (x0 = 0) and scored
   (mean fit % over the outputs, contract §5) on the rest. The lowest order within
   ``ORDER_TOLERANCE`` points of the best wins; the search stops ``ORDER_PATIENCE`` orders past
   it. When an order's refined model is worse on the estimation data than the order below
   (a local minimum), the order below plus one real pole is refined too and the better kept.
   Then steps 1-3 at the chosen order on all the data (from the better of a fresh subspace
   estimate and the selection's model).

Assumptions (marked as such):

* ASSUMPTION: the system starts from rest at the start of the record, as the physical model does:
  no initial state is estimated (x0 = 0), so initial-state effects are not fitted away.
* ASSUMPTION: open loop: the inputs do not depend on the output noise (the subspace instruments
  and output error need it).
* The noise is additive at the outputs, of any colour, independent of the inputs: output error,
  not prediction error (fitted and scored in pure simulation).
* Internally the inputs are scaled by their RMS (not centred: from rest, an input's mean
  matters) and the outputs centred and scaled by their standard deviation; the returned model is
  in the caller's units. An all-zero input column is dropped (its B and D columns are zero).

Limits (measured, see tests/test_reference.py): the output-error criterion has local minima; with
strong output noise in the band of a lightly damped slow mode (AR(1) noise of pole 0.99 at 800 Hz
on the 0.9 Hz body mode) the reference stays 4-20 points below the true system. Inputs strongly
correlated in the fit data (the rig's run1: road and actuator force at 0.91) cannot be told
apart; the notes say so, and the fit on other data is then no bound.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

COLLINEAR_INPUTS = 0.8  # |correlation| of two inputs above which the notes warn (see _input_notes)
ORDER_TOLERANCE = 0.5  # points of mean validation fit %: a higher order must beat a lower one by more
MAX_HORIZON = 20  # block rows of the past and of the future Hankel matrices
MIN_SAMPLES = 30  # below this, no order can be estimated and validated
REFINE_ITERATIONS = 40  # Levenberg-Marquardt iterations of the final output-error refinement
SELECT_ITERATIONS = 10  # ... of each order's refinement during the order selection
ORDER_PATIENCE = 3  # the search stops after this many orders in a row that do not beat the best
ROW_BLOCK = 256  # rows per block of the tall products (see _tdot)
MIN_DECAY = 1e-6  # every pole has |λ| < exp(−MIN_DECAY): a time constant below 1e6 samples (beyond
# that a pole is an integrator over any record here; it keeps the spectral radius clearly < 1
# even where the eigenvalues of a near-double pole carry round-off)
POLE_MAX = math.exp(-MIN_DECAY)
POLE_MIN = 1e-6  # smallest |λ| of a real pole at the start


@dataclass
class ReferenceModel:
    """A discrete-time linear state-space model in the caller's units, simulated from rest."""

    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n, m)
    C: np.ndarray  # (p, n)
    D: np.ndarray  # (p, m)
    dt: float
    order: int
    method: str
    offsets: np.ndarray  # (p,) added to every output sample
    inputs_used: tuple[int, ...] = ()  # the input columns the model responds to (others: zero B, D)
    selection: dict[int, float] = field(default_factory=dict)  # order -> mean validation fit % (selection)
    notes: list[str] = field(default_factory=list)  # what limits the reference (e.g. correlated inputs)

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """(N, m) inputs -> (N, p) outputs, pure simulation from rest (x0 = 0), offsets added."""
        u = _as_2d(np.asarray(u, dtype=float), "u")
        if u.shape[1] != self.B.shape[1]:
            raise ValueError(f"u has {u.shape[1]} columns, the model {self.B.shape[1]} inputs")
        return _simulate_state_space(self.A, self.B, self.C, self.D, u) + self.offsets

    def describe(self) -> str:
        m, p = len(self.inputs_used) or self.B.shape[1], self.C.shape[0]
        return (
            f"state-space, order {self.order}, {self.method}, {m} input{'s' * (m != 1)}, "
            f"{p} output{'s' * (p != 1)}"
        )

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.A)))) if self.order else 0.0


# ---------------------------------------------------------------------------------------------
# products of tall matrices, in row blocks


def _tdot(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Xᵀ Y for tall X, Y, summed over row blocks of ``ROW_BLOCK``.

    Why: on a loaded machine (more busy processes than cores) one large multi-threaded BLAS call
    was measured 100x slower than the same product in small blocks, which BLAS runs on one thread.
    """
    out = np.zeros((X.shape[1], Y.shape[1]))
    for i in range(0, len(X), ROW_BLOCK):
        out += X[i : i + ROW_BLOCK].T @ Y[i : i + ROW_BLOCK]
    return out


def _rdot(X: np.ndarray, M: np.ndarray) -> np.ndarray:
    """X M for tall X, in row blocks (see :func:`_tdot`)."""
    out = np.empty((len(X),) + M.shape[1:])
    for i in range(0, len(X), ROW_BLOCK):
        out[i : i + ROW_BLOCK] = X[i : i + ROW_BLOCK] @ M
    return out


def _lower_factor(Zt: np.ndarray) -> np.ndarray:
    """L with L Lᵀ = Zᵀ Z (the L of the LQ factorisation of Z = Ztᵀ, up to column signs), from the
    Cholesky factor of the Gram matrix; a jitter of 1e-12 of its trace where it is singular
    (only the leading singular directions are used)."""
    G = _tdot(Zt, Zt)
    jitter = 0.0
    for _ in range(6):
        try:
            return np.linalg.cholesky(G + jitter * np.eye(len(G)))
        except np.linalg.LinAlgError:
            jitter = max(jitter * 100.0, 1e-12 * float(np.trace(G)) / len(G))
    return np.linalg.qr(Zt, mode="r").T


# ---------------------------------------------------------------------------------------------
# simulation


def _simulate_state_space(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, u: np.ndarray
                          ) -> np.ndarray:
    """y = C x + D u from x0 = 0: through the eigenvectors of A and one first-order filter per mode
    (C speed) when A is well diagonalisable, else a plain loop."""
    n = A.shape[0]
    y = u @ D.T
    if n == 0:
        return y
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        g = np.linalg.solve(V, B.astype(complex)) @ u.T  # (n, N) modal inputs
        CV = C @ V
        for k in range(n):
            xi = lfilter([0.0, 1.0], [1.0, -lam[k]], g[k])
            y += np.real(np.outer(xi, CV[:, k]))
        return y
    x = np.zeros(n)
    out = np.empty((len(u), C.shape[0]))
    for i in range(len(u)):
        out[i] = C @ x
        x = A @ x + B @ u[i]
    return y + out


# ---------------------------------------------------------------------------------------------
# parametrisation: A block-diagonal, real poles and second-order sections, |λ| < 1 by construction


@dataclass
class _Modes:
    """The structure of the block-diagonal form: which blocks are real poles (with their sign)
    or second-order sections, and which output's C entry is fixed in each (the gauge)."""

    kinds: list[str]  # "real" (1 state) or "section" (2 states, real or complex poles)
    signs: list[float]  # sign of a real pole (1 for a section)
    ref_output: list[int]  # the output whose C row is fixed ([1] or [1, 0]) in that block
    p: int
    feedthrough: bool = True  # D estimated (else D = 0)

    @property
    def n(self) -> int:
        return sum(1 if k == "real" else 2 for k in self.kinds)


@dataclass
class _Block:
    """One block decoded from θ. A real pole: x' = λ x + b u. A section: the observer form
    A = [[σ, 1], [−π, 0]] of z² − σ z + π, with σ = e^{s1} + e^{s2}, π = e^{s1+s2}, s1,2 the roots of
    s² + β s + κ (β = e^{θ0}, κ = e^{θ1} > 0: both roots stable, real or complex, one smooth
    parametrisation across the two; poles near 1 stay well conditioned)."""

    kind: str
    lam: float = 0.0  # real pole
    rate: float = 0.0  # ∂λ/∂θ0 (real pole)
    sigma: float = 0.0
    pi: float = 0.0
    dsigma: tuple[float, float] = (0.0, 0.0)  # ∂σ/∂θ0, ∂σ/∂θ1
    dpi: tuple[float, float] = (0.0, 0.0)
    C: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (p, 1) or (p, 2)


def _cosh_sqrt(x: float) -> tuple[float, float]:
    """f(x) = cosh(√x) (cos(√−x) for x < 0) and f'(x): entire in x, smooth where the section's
    poles turn from real to complex."""
    if abs(x) < 1e-8:
        return 1.0 + x / 2.0, 0.5 + x / 12.0
    if x > 0:
        r = math.sqrt(x)
        return math.cosh(r), math.sinh(r) / (2.0 * r)
    r = math.sqrt(-x)
    return math.cos(r), math.sin(r) / (2.0 * r)


def _section_poles(t0: float, t1: float) -> tuple[float, float, tuple[float, float], tuple[float, float]]:
    """σ, π and their derivatives by θ0, θ1 of a section with poles exp(s − MIN_DECAY), s the roots
    of s² + βs + κ, β = e^θ0, κ = e^θ1."""
    beta = math.exp(min(max(t0, -28.0), 4.0))  # decay per sample up to e⁴ (λ ≈ 0 beyond)
    kappa = math.exp(min(max(t1, -56.0), 8.0))  # |s|² up to e⁸ (any angle, fast decay)
    x = beta * beta / 4.0 - kappa
    f, df = _cosh_sqrt(x)
    e = math.exp(-beta / 2.0 - MIN_DECAY)
    sigma, pi = 2.0 * e * f, e * e
    ds_db = -sigma / 2.0 + 2.0 * e * df * beta / 2.0
    ds_dk = -2.0 * e * df
    return sigma, pi, (ds_db * beta, ds_dk * kappa), (-pi * beta, 0.0)


def _decode(modes: _Modes, theta: np.ndarray) -> list[_Block]:
    i = 0
    blocks: list[_Block] = []
    for kind, s in zip(modes.kinds, modes.signs, strict=True):
        if kind == "section":
            sigma, pi, ds, dp = _section_poles(theta[i], theta[i + 1])
            blocks.append(_Block(kind, sigma=sigma, pi=pi, dsigma=ds, dpi=dp))
            i += 2
        else:
            rate = math.exp(min(max(theta[i], -40.0), 5.0))  # decay per sample beyond MIN_DECAY
            lam = s * math.exp(-MIN_DECAY - rate)
            blocks.append(_Block(kind, lam=lam, rate=-lam * rate))
            i += 1
    for blk, ref in zip(blocks, modes.ref_output, strict=True):
        d = 2 if blk.kind == "section" else 1
        C = np.zeros((modes.p, d))
        C[ref, 0] = 1.0
        for o in range(modes.p):
            if o != ref:
                C[o] = theta[i : i + d]
                i += d
        blk.C = C
    return blocks


def _encode(lam: np.ndarray, CV: np.ndarray) -> tuple[_Modes, np.ndarray]:
    """Blocks and θ from all the poles of an estimate and C·V (its modal output matrix): complex
    pairs and pairs of positive real poles become sections, the rest real poles."""
    p = CV.shape[0]
    n = len(lam)
    used = [False] * n
    groups: list[tuple[int, ...]] = []
    for k in range(n):
        if not used[k] and lam[k].imag > 0:
            mates = [j for j in range(n) if not used[j] and j != k and lam[j].imag < 0]
            if mates:
                mate = min(mates, key=lambda j: abs(lam[j] - np.conj(lam[k])))
                used[k] = used[mate] = True
                groups.append((k, mate))
    positive = sorted((k for k in range(n) if not used[k] and lam[k].real > 0), key=lambda k: -lam[k].real)
    for a, b in zip(positive[0::2], positive[1::2], strict=False):
        used[a] = used[b] = True
        groups.append((a, b))
    groups += [(k,) for k in range(n) if not used[k]]
    kinds, signs, refs, poles, cfree = [], [], [], [], []
    for g in groups:
        if len(g) == 2:
            l1, l2 = complex(lam[g[0]]), complex(lam[g[1]])
            s1, s2 = np.log(l1) + MIN_DECAY, np.log(l2) + MIN_DECAY
            beta = max(-(s1 + s2).real, 1e-12)
            kappa = max((s1 * s2).real, 1e-24)
            sigma, pi, _, _ = _section_poles(math.log(beta), math.log(kappa))
            E = np.array([[1.0, 1.0], [-l2, -l1]])
            Cs = np.real(np.column_stack([CV[:, g[0]], CV[:, g[1]]]) @ np.linalg.pinv(E))
            # gauge: C_ref·(αI + βA) = [1, 0], with A the section's observer form
            A = np.array([[sigma, 1.0], [-pi, 0.0]])
            dets = [abs(c1 * c1 - sigma * c1 * c2 + pi * c2 * c2) / max(c1 * c1 + c2 * c2, 1e-300)
                    for c1, c2 in Cs]
            ref = int(np.argmax(dets))
            c1, c2 = Cs[ref]
            M = np.array([[c1, c1 * sigma - c2 * pi], [c2, c1]])
            try:
                ab = np.linalg.solve(M, [1.0, 0.0])
                Cs = Cs @ (ab[0] * np.eye(2) + ab[1] * A)
            except np.linalg.LinAlgError:
                Cs = np.eye(p, 2)
            kinds.append("section")
            signs.append(1.0)
            refs.append(ref)
            poles += [math.log(beta), math.log(kappa)]
            cfree += [v for o in range(p) if o != ref for v in Cs[o]]
        else:
            lk = float(lam[g[0]].real)
            r = min(max(abs(lk), POLE_MIN), POLE_MAX)
            gamma = CV[:, g[0]].real
            ref = int(np.argmax(np.abs(gamma)))
            gn = gamma / gamma[ref] if gamma[ref] != 0 else np.eye(p)[ref]
            kinds.append("real")
            signs.append(1.0 if lk >= 0 else -1.0)
            refs.append(ref)
            poles.append(math.log(max(-math.log(r) - MIN_DECAY, 1e-16)))
            cfree += [float(gn[o]) for o in range(p) if o != ref]
    return _Modes(kinds, signs, refs, p), np.array(poles + cfree, dtype=float)


def _pseudo_inverse(G: np.ndarray) -> np.ndarray:
    """(FᵀF)⁺ of a Gram matrix, column-scaled: by Cholesky when well conditioned, else by an
    eigen-solve dropping directions below 1e-13 of the largest (collinear modes: minimum-norm β).
    Why Cholesky first: a small eigen-solve was measured 300x slower on a loaded machine."""
    scale = np.sqrt(np.maximum(np.diag(G), 0.0))
    scale[scale == 0] = 1.0
    Gs = G / np.outer(scale, scale)
    Gs[np.diag_indices_from(Gs)] = np.where(np.diag(G) > 0, np.diag(Gs), 1.0)  # an unused β: 0
    try:
        L = np.linalg.cholesky(Gs)
        if np.min(np.diag(L)) ** 2 > 1e-11 * np.max(np.diag(L)) ** 2:
            Linv = np.linalg.solve(L, np.eye(len(G)))  # (a triangular solve: 300x slower under load)
            return (Linv.T @ Linv) / np.outer(scale, scale)
    except np.linalg.LinAlgError:
        pass
    ev, V = np.linalg.eigh(Gs)
    inv = np.where(ev > 1e-13 * max(ev[-1], 1e-300), 1.0 / np.where(ev > 0, ev, 1.0), 0.0)
    return (V * inv) @ V.T / np.outer(scale, scale)


def _shift(x: np.ndarray) -> np.ndarray:
    """x delayed by one sample (q⁻¹ x), from rest."""
    out = np.empty_like(x)
    out[0] = 0.0
    out[1:] = x[:-1]
    return out


class _Projection:
    """The model at one point θ (poles and C) with B, D and offsets (β) solved by least squares.

    The simulation from rest is ŷ_o = W T_o β: W (N, Q) holds each block's response to each input
    (a real pole: q⁻¹/(1 − λq⁻¹) u; a section: r1 = q⁻¹/D(q) u and r1 − q⁻¹ r1, D = 1 − σq⁻¹ + πq⁻²),
    the inputs (for D) and a constant (the offsets); T_o (Q, K) holds the block's C row of
    output o. Every product over the N samples is a Gram matrix of W (and, for the Jacobian, of the
    sensitivity series), so the normal equations cost one pass over the data.
    """

    def __init__(self, modes: _Modes, theta: np.ndarray, u: np.ndarray, y: np.ndarray):
        N, m = u.shape
        p = modes.p
        self.modes, self.theta, self.u, self.y = modes, theta, u, y
        self.blocks = _decode(modes, theta)
        Q = modes.n * m + m + 1
        K = modes.n * m + p * m + p
        W = np.empty((N, Q))
        T = np.zeros((p, Q, K))
        self.r: list[np.ndarray] = []  # (N, m) each block's filtered inputs (w, or r1 for a section)
        q = 0  # W column = β column for the blocks' part
        for blk in self.blocks:
            if blk.kind == "section":
                r1 = lfilter([0.0, 1.0], [1.0, -blk.sigma, blk.pi], u, axis=0)
                W[:, q : q + 2 * m : 2] = r1
                W[:, q + 1 : q + 2 * m : 2] = r1 - _shift(r1)
                for j in range(m):
                    a, b = q + 2 * j, q + 2 * j + 1
                    c1, c2 = blk.C[:, 0], blk.C[:, 1]
                    # y_o = n1 r1 + n0 r2 = (n1 + n0) r1 − n0 (r1 − r2), with
                    # n1 = c1 b1 + c2 b2, n0 = c1 b2 − c2 (π b1 + σ b2)
                    T[:, a, a] = c1 - c2 * blk.pi
                    T[:, a, b] = c1 + c2 - c2 * blk.sigma
                    T[:, b, a] = c2 * blk.pi
                    T[:, b, b] = c2 * blk.sigma - c1
                q += 2 * m
                self.r.append(r1)
            else:
                w = lfilter([0.0, 1.0], [1.0, -blk.lam], u, axis=0)
                W[:, q : q + m] = w
                for j in range(m):
                    T[:, q + j, q + j] = blk.C[:, 0]
                q += m
                self.r.append(w)
        W[:, q : q + m] = u
        W[:, q + m] = 1.0
        for o in range(p):
            for j in range(m if modes.feedthrough else 0):
                T[o, q + j, q + o * m + j] = 1.0  # D[o, j]
            T[o, q + m, q + p * m + o] = 1.0  # offset o
        self.W, self.T = W, T
        WtW = _tdot(W, W)
        Wty = _tdot(W, y)
        G = np.einsum("oqk,qr,orl->kl", T, WtW, T)
        Fty = np.einsum("oqk,qo->k", T, Wty)
        self.Ginv = _pseudo_inverse(G)
        self.beta = self.Ginv @ Fty
        self.coef = np.einsum("oqk,k->qo", T, self.beta)  # (Q, p): ŷ = W coef
        self.residual = y - _rdot(W, self.coef)
        self.sse = float(np.sum(self.residual**2))

    def normal_equations(self) -> tuple[np.ndarray, np.ndarray]:
        """(JᵀJ, Jᵀr) of Kaufman's variable-projection Jacobian J = −(I − P) ∂ŷ/∂θ (P the
        projection on the columns of F; Pr = 0 at the least-squares β). ∂/∂λ of q⁻¹/(1 − λq⁻¹) is
        that filter applied twice; ∂/∂σ of 1/D is q⁻¹/D², ∂/∂π is −q⁻²/D²."""
        modes, m, p = self.modes, self.u.shape[1], self.modes.p
        series: list[np.ndarray] = []
        tau: list[tuple[int, int, int, float]] = []  # (θ index, output, series column, coefficient)
        i_pole, i_c, q = 0, sum(1 if k == "real" else 2 for k in modes.kinds), 0
        for blk, r, ref in zip(self.blocks, self.r, modes.ref_output, strict=True):
            c = len(series)
            if blk.kind == "section":
                b1, b2 = self.beta[q : q + 2 * m : 2], self.beta[q + 1 : q + 2 * m : 2]
                q += 2 * m
                r2 = _shift(r)
                xa = r @ b1 + r2 @ b2  # the block's two states
                xb = r @ b2 - r2 @ (blk.pi * b1 + blk.sigma * b2)
                f1 = lfilter([0.0, 1.0], [1.0, -blk.sigma, blk.pi], np.column_stack([xa, xb]), axis=0)
                f2 = _shift(f1)
                series += [f1[:, 0], f1[:, 1], r2 @ b2, f2[:, 0], f2[:, 1], r2 @ b1, xa, xb]
                for o in range(p):
                    c1, c2 = blk.C[o]
                    d_sigma = ((c, c1), (c + 1, c2), (c + 2, -c2))
                    d_pi = ((c + 3, -c1), (c + 4, -c2), (c + 5, -c2))
                    for t in range(2):
                        tau += [(i_pole + t, o, col, blk.dsigma[t] * v) for col, v in d_sigma]
                        tau += [(i_pole + t, o, col, blk.dpi[t] * v) for col, v in d_pi]
                    if o != ref:
                        tau += [(i_c, o, c + 6, 1.0), (i_c + 1, o, c + 7, 1.0)]
                        i_c += 2
                i_pole += 2
            else:
                b = self.beta[q : q + m]
                q += m
                z = r @ b
                dz = lfilter([0.0, 1.0], [1.0, -blk.lam], z)
                series += [dz * blk.rate, z]
                for o in range(p):
                    tau.append((i_pole, o, c, float(blk.C[o, 0])))
                    if o != ref:
                        tau.append((i_c, o, c + 1, 1.0))
                        i_c += 1
                i_pole += 1
        S = np.column_stack(series)
        R = S.shape[1]
        tau_arr = np.zeros((p, len(self.theta), R))
        for k, o, col, v in tau:
            tau_arr[o, k, col] += v
        gram = _tdot(np.concatenate([self.W, S], axis=1), np.concatenate([S, self.residual], axis=1))
        Q = self.W.shape[1]
        WtS, StS, Ste = gram[:Q, :R], gram[Q:, :R], gram[Q:, R:]
        dd = np.einsum("okr,rs,ols->kl", tau_arr, StS, tau_arr)
        Ftd = np.einsum("oqk,qr,olr->kl", self.T, WtS, tau_arr)  # (K, n_theta)
        H = dd - Ftd.T @ self.Ginv @ Ftd
        grad = -np.einsum("okr,ro->k", tau_arr, Ste)
        return 0.5 * (H + H.T), grad


def _state_space(modes: _Modes, theta: np.ndarray, beta: np.ndarray, m: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Real block-diagonal (A, B, C, D, offsets) of the parameters (normalised units)."""
    n, p = modes.n, modes.p
    A, B, C = np.zeros((n, n)), np.zeros((n, m)), np.zeros((p, n))
    row = col = 0
    for blk in _decode(modes, theta):
        if blk.kind == "section":
            A[row : row + 2, row : row + 2] = [[blk.sigma, 1.0], [-blk.pi, 0.0]]
            B[row, :], B[row + 1, :] = beta[col : col + 2 * m : 2], beta[col + 1 : col + 2 * m : 2]
            col += 2 * m
            C[:, row : row + 2] = blk.C
            row += 2
        else:
            A[row, row] = blk.lam
            B[row, :] = beta[col : col + m]
            col += m
            C[:, row] = blk.C[:, 0]
            row += 1
    D = beta[col : col + p * m].reshape(p, m)
    offsets = beta[col + p * m : col + p * m + p]
    return A, B, C, D, offsets


# ---------------------------------------------------------------------------------------------
# subspace step (PO-MOESP)


def _hankel(x: np.ndarray, start: int, rows: int, cols: int) -> np.ndarray:
    """Block-Hankel matrix transposed: (cols, rows·dim), block row i = x[start+i : start+i+cols]."""
    return np.concatenate([x[start + i : start + i + cols] for i in range(rows)], axis=1)


def _observability(u: np.ndarray, y: np.ndarray, s: int) -> np.ndarray:
    """Left singular vectors of the PO-MOESP matrix L32 (columns: the observability directions)."""
    N, m = u.shape
    p = y.shape[1]
    cols = N - 2 * s + 1
    Zt = np.concatenate(
        [_hankel(u, s, s, cols), _hankel(u, 0, s, cols), _hankel(y, 0, s, cols), _hankel(y, s, s, cols)],
        axis=1,
    )
    L = _lower_factor(Zt)
    f_u, past = s * m, s * (m + p)
    L32 = L[f_u + past :, f_u : f_u + past]
    U, _, _ = np.linalg.svd(L32, full_matrices=False)
    return U


def _poles_and_cv(Uo: np.ndarray, n: int, p: int) -> tuple[np.ndarray, np.ndarray]:
    """All n poles of the order-n estimate, unstable ones reflected inside the unit circle, and
    C·V (the output matrix in modal coordinates)."""
    G = Uo[:, :n]
    C = G[:p]
    A, *_ = np.linalg.lstsq(G[:-p], G[p:], rcond=None)
    lam, V = np.linalg.eig(A)
    lam = np.array([complex(v) for v in lam])
    big = np.abs(lam) >= POLE_MAX
    lam[big] = lam[big] / np.abs(lam[big]) ** 2  # reflected: the same |H| shape
    big = np.abs(lam) >= POLE_MAX
    lam[big] = lam[big] / np.abs(lam[big]) * POLE_MAX
    return lam, C @ V


# ---------------------------------------------------------------------------------------------
# identification


@dataclass
class _Fit:
    modes: _Modes
    theta: np.ndarray
    beta: np.ndarray
    sse: float
    refined: bool = False  # improved by the output-error refinement


def _as_2d(a: np.ndarray, what: str) -> np.ndarray:
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"{what} must be (N, columns), got shape {a.shape}")
    return a


def _initial(Uo: np.ndarray, n: int, u: np.ndarray, y: np.ndarray) -> _Fit:
    """Steps 1-2: poles and C from the subspace, B, D, offsets by output-error least squares."""
    lam, CV = _poles_and_cv(Uo, n, y.shape[1])
    modes, theta = _encode(lam, CV)
    pr = _Projection(modes, theta, u, y)
    return _Fit(modes, theta, pr.beta, pr.sse)


def _relinear(fit: _Fit, u: np.ndarray, y: np.ndarray) -> _Fit:
    """The same poles and C, with B, D and offsets re-solved on other data."""
    pr = _Projection(fit.modes, fit.theta, u, y)
    return _Fit(fit.modes, fit.theta, pr.beta, pr.sse, fit.refined)


def _nested(fit: _Fit, u: np.ndarray, y: np.ndarray) -> _Fit:
    """The order-(n−1) model with one more real pole (at 0.5, C row [1, 0, ...]): a start for order
    n that simulates at least as well as order n−1 (the least-squares B may leave it unused), so
    the estimation error does not grow with the order when the subspace start is poor."""
    m0 = fit.modes
    modes = _Modes(m0.kinds + ["real"], m0.signs + [1.0], m0.ref_output + [0], m0.p, m0.feedthrough)
    n_poles = sum(1 if k == "real" else 2 for k in m0.kinds)
    theta = np.concatenate([fit.theta[:n_poles], [math.log(-math.log(0.5))], fit.theta[n_poles:],
                            np.zeros(m0.p - 1)])
    pr = _Projection(modes, theta, u, y)
    return _Fit(modes, theta, pr.beta, pr.sse, fit.refined)


def _mean_fit(y: np.ndarray, yhat: np.ndarray) -> float:
    """Mean over the outputs of the contract §5 fit % (:func:`stats.fit_percent`), with sums
    instead of its vector norm (a BLAS call, slow on a loaded machine: see _tdot)."""
    e = np.sqrt(np.sum((y - yhat) ** 2, axis=0))
    d = np.sqrt(np.sum((y - y.mean(axis=0)) ** 2, axis=0))
    fits = 100.0 * (1.0 - e / np.where(d > 0, d, np.nan))
    return float(np.mean(fits)) if np.all(np.isfinite(fits)) else -math.inf


def _refine(fit: _Fit, u: np.ndarray, y: np.ndarray, deadline: float | None, iterations: int,
            rel_tol: float = 1e-7) -> _Fit:
    """Step 3: output-error refinement by variable projection, Levenberg-Marquardt with
    Marquardt's diagonal scaling on the small normal equations (p·n unknowns). Only improving
    steps are taken, so stopping early (``deadline``) keeps the best model so far."""
    modes = fit.modes
    theta = fit.theta.copy()
    pr = _Projection(modes, theta, u, y)
    best = _Fit(modes, theta, pr.beta, pr.sse, fit.refined)
    mu = 1e-3
    for _ in range(iterations):
        if deadline is not None and time.perf_counter() > deadline:
            break
        H, g = pr.normal_equations()
        d = np.maximum(np.diag(H), 1e-12 * max(float(np.max(np.diag(H))), 1e-300))
        improved = False
        for _ in range(8):
            try:
                step = -np.linalg.solve(H + mu * np.diag(d), g)
            except np.linalg.LinAlgError:
                mu *= 10.0
                continue
            cand = _Projection(modes, theta + step, u, y)
            if np.isfinite(cand.sse) and cand.sse < pr.sse:
                improved = True
                rel = (pr.sse - cand.sse) / max(pr.sse, 1e-300)
                theta, pr = theta + step, cand
                mu = max(mu / 3.0, 1e-9)
                break
            mu *= 4.0
        if not improved:
            break
        best = _Fit(modes, theta, pr.beta, pr.sse, refined=True)
        if rel < rel_tol:
            break
    return best


def _check(u: np.ndarray, y: np.ndarray, dt: float, max_order: int, selection_fraction: float
           ) -> tuple[np.ndarray, np.ndarray, list[int]]:
    u = _as_2d(np.asarray(u, dtype=float), "u")
    y = _as_2d(np.asarray(y, dtype=float), "y")
    if len(u) != len(y):
        raise ValueError(f"u has {len(u)} samples, y {len(y)}: they must be on the same time grid")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    if max_order < 1:
        raise ValueError(f"max_order must be at least 1, got {max_order}")
    if not 0.0 < selection_fraction < 1.0:
        raise ValueError(f"selection_fraction must be in (0, 1), got {selection_fraction}")
    for what, a in (("u", u), ("y", y)):
        bad = int(np.count_nonzero(~np.isfinite(a)))
        if bad:
            raise ValueError(f"{what} has {bad} NaN/Inf samples")
    if y.shape[1] == 0:
        raise ValueError("y has no output column: nothing to fit")
    for o in range(y.shape[1]):
        if np.ptp(y[:, o]) == 0.0:
            raise ValueError(f"output column {o} of y is constant: nothing to fit")
    used = [j for j in range(u.shape[1]) if np.any(u[:, j] != 0.0)]
    if not used:
        raise ValueError("every input column of u is zero (or u has none): the model has nothing to "
                         "respond to")
    if len(u) < MIN_SAMPLES:
        raise ValueError(f"too short to identify a reference model: {len(u)} samples "
                         f"(need at least {MIN_SAMPLES})")
    return u, y, used


def _horizon(n_samples: int, m: int, p: int, max_order: int) -> int:
    """Block rows s: up to MAX_HORIZON (and > max_order), with at least twice as many Hankel
    columns as rows."""
    s = min(max(max_order + 1, 10), MAX_HORIZON)
    s_data = (n_samples + 1) // (2 + 4 * (m + p))
    return max(min(s, s_data), 0)


def identify(
    u: np.ndarray,
    y: np.ndarray,
    dt: float,
    *,
    max_order: int = 10,
    selection_fraction: float = 0.3,
    time_budget_s: float | None = None,
) -> ReferenceModel:
    """The black-box reference fitted to ``u`` (N, m) -> ``y`` (N, p) (module docstring).

    Raises ValueError with a plain message for data it cannot use. ``time_budget_s`` bounds the
    output-error refinement (it stops early, keeping the best model so far); the subspace step
    and the order selection always run.
    """
    t_start = time.perf_counter()
    deadline = None if time_budget_s is None else t_start + time_budget_s
    u_all, y_all, used = _check(u, y, dt, max_order, selection_fraction)
    m_all, p = u_all.shape[1], y_all.shape[1]
    uu = u_all[:, used]
    u_scale = np.sqrt(np.mean(uu**2, axis=0))
    y_mean, y_std = y_all.mean(axis=0), y_all.std(axis=0)
    un = uu / u_scale
    yn = (y_all - y_mean) / y_std
    m = un.shape[1]
    N = len(un)

    n_est = int(round((1.0 - selection_fraction) * N))
    if N - n_est < 10 or n_est < MIN_SAMPLES:
        raise ValueError(
            f"too short to identify a reference model: {N} samples give {n_est} to estimate and "
            f"{N - n_est} to choose the order on (need at least {MIN_SAMPLES} to estimate and 10 to choose)"
        )
    s = _horizon(n_est, m, p, max_order)
    top = min(max_order, s - 1, s * p)
    if top < 1:
        raise ValueError(
            f"too short to identify a reference model: {n_est} estimation samples with {m} inputs "
            f"and {p} outputs (need at least {2 * (2 + 4 * (m + p)) - 1})"
        )

    # order selection: estimate on the first part, simulate the whole record from rest, score the rest
    u_e, y_e = un[:n_est], yn[:n_est]
    Uo = _observability(u_e - u_e.mean(axis=0), y_e - y_e.mean(axis=0), s)
    selection: dict[int, float] = {}
    fits: dict[int, _Fit] = {}
    for n in range(1, top + 1):
        try:
            f = _refine(_initial(Uo, n, u_e, y_e), u_e, y_e, deadline, SELECT_ITERATIONS)
            if n - 1 in fits and f.sse > fits[n - 1].sse:  # worse than order n−1: a local minimum
                g = _refine(_nested(fits[n - 1], u_e, y_e), u_e, y_e, deadline, SELECT_ITERATIONS)
                f = g if g.sse < f.sse else f
        except (np.linalg.LinAlgError, ValueError, ArithmeticError):
            continue
        yhat = _simulate_modal(f, un)
        selection[n] = _mean_fit(y_all[n_est:], yhat[n_est:] * y_std + y_mean)
        fits[n] = f
        if n - _chosen_order(selection) >= ORDER_PATIENCE:
            break  # a plateau: higher orders cost time and do not help
    if not selection or not np.isfinite(max(selection.values())):
        raise ValueError("no order gave a usable reference model (every estimate failed)")
    order = _chosen_order(selection)

    # the chosen order on all the data: from a fresh subspace estimate or from the selection's
    # model (whichever simulates better), then the output-error refinement
    starts = [_relinear(fits[order], un, yn)]
    try:
        Uo = _observability(un - un.mean(axis=0), yn - yn.mean(axis=0), _horizon(N, m, p, max_order))
        starts.append(_initial(Uo, order, un, yn))
    except (np.linalg.LinAlgError, ValueError, ArithmeticError):
        pass
    fit0 = min(starts, key=lambda f: f.sse)
    fit = _refine(fit0, un, yn, deadline, REFINE_ITERATIONS)

    A, Bn, Cn, Dn, dn = _state_space(fit.modes, fit.theta, fit.beta, m)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise ValueError("the reference estimate is unstable (spectral radius >= 1); not used")
    B = np.zeros((order, m_all))
    D = np.zeros((p, m_all))
    B[:, used] = Bn / u_scale
    D[:, used] = (Dn / u_scale) * y_std[:, None]
    C = Cn * y_std[:, None]
    offsets = y_mean + dn * y_std
    method = ("MOESP subspace + output-error" if fit.refined
              else "MOESP subspace, B/D by output-error least squares")
    notes = [f"input column {j} is zero throughout: not used" for j in range(m_all) if j not in used]
    notes += _input_notes(uu, used)
    return ReferenceModel(A=A, B=B, C=C, D=D, dt=float(dt), order=order, method=method, offsets=offsets,
                          inputs_used=tuple(used), selection=selection, notes=notes)


def _input_notes(u: np.ndarray, used: list[int]) -> list[str]:
    """A warning per pair of inputs that move together in the fit data.

    Why: a black box cannot tell apart the effects of inputs that are strongly correlated in its
    fit data (nothing in it says which input a response belongs to); on data where they move
    independently its fit is then not an upper bound of what a linear model can reach (measured
    on the Quanser rig: road and actuator force correlated at 0.91 in run1, 0.03 in run3). Only
    the instantaneous correlation is tested, a cheap sign, not a proof of identifiability.
    """
    notes = []
    for a in range(len(used)):
        for b in range(a + 1, len(used)):
            x, z = u[:, a] - u[:, a].mean(), u[:, b] - u[:, b].mean()
            den = math.sqrt(float(np.sum(x * x) * np.sum(z * z)))
            r = float(np.sum(x * z)) / den if den > 0 else 0.0
            if abs(r) > COLLINEAR_INPUTS:
                notes.append(
                    f"input columns {used[a]} and {used[b]} are correlated at {r:+.2f} in the fit data: "
                    "the black box cannot separate their effects, so on data where they move "
                    "independently its fit is no bound for a linear model"
                )
    return notes


def _chosen_order(selection: dict[int, float]) -> int:
    """The lowest order within ORDER_TOLERANCE points of the best validation fit."""
    best = max(selection.values())
    return min(n for n, v in selection.items() if v >= best - ORDER_TOLERANCE)


def _simulate_modal(fit: _Fit, u: np.ndarray) -> np.ndarray:
    """(N, p) normalised outputs of a fit over normalised inputs u, from rest."""
    pr = _Projection(fit.modes, fit.theta, u, np.zeros((len(u), fit.modes.p)))
    return _rdot(pr.W, np.einsum("oqk,k->qo", pr.T, fit.beta))
