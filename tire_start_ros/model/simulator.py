"""One simulator of a whole record: the linear quarter car of contract §1 plus terms (model/terms.py).

``simulate_record(params, dt, inputs, terms)`` -> outputs (N, 2) = [x1, x2] at t_n = n·dt, from
rest, inputs held per sample (contract §1's causality). It picks the evaluation from the terms:

* linear terms only (extra inputs, piecewise-constant coefficients, a sensor delay): the fast path,
  the exact ZOH recursion in modal form (:func:`~tire_start_ros.model.recursion.modal_recursion`),
  one call per coefficient segment, the state carried across a change of c1, k1 with positions and
  velocities continuous (as :meth:`StateSpaceStepper.set_params`);
* a force of the state or a contact: the per-sample loop, the exact ZOH step of the stepper
  (:func:`~tire_start_ros.model.state_space.zoh_step`, the same matrices from
  :func:`~tire_start_ros.model.state_space.discretize`) with every force held over its (sub)step.

Both use the one discretisation and the one step of the node's stepper, and the forces of
:mod:`~tire_start_ros.model.state_space`. The delay is exact for held inputs:
x(t_n − τ) = Φ(dt − f) z_{n−m−1} + Γ(dt − f) u_{n−m−1} with τ = m·dt + f; a negative delay (the
outputs lead) x(t_n + |τ|) = Φ(f) z_{n+m} + Γ(f) u_{n+m} with |τ| = m·dt + f, the last samples
whose future lies beyond the record held at the last state the record defines.
"""

from __future__ import annotations

import math

import numpy as np

from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.recursion import modal_recursion, simulate_recursion
from tire_start_ros.model.state_space import (
    Rows,
    W,
    continuous,
    discretize,
    step_rows,
    strut_force,
    tire_force,
    zoh_step,
)
from tire_start_ros.model.terms import NO_TERMS, STRUT, WHEEL, Coefficients, Contact, OutputScale, Terms

C_OUT = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
EYE4 = np.eye(4)
Segment = tuple[int, int, QuarterCarParams]

__all__ = ["C_OUT", "STRUT", "WHEEL", "linear_outputs", "linear_states", "physical_states",
           "simulate_record", "strut_force", "tire_force"]


# --- the linear fast path ------------------------------------------------------------------------


def _block(p: QuarterCarParams, dt: float, u: np.ndarray, C: np.ndarray, s0: np.ndarray | None
           ) -> tuple[np.ndarray, np.ndarray]:
    """C z_n (N, p) and z_N of the exact ZOH recursion with constant coefficients, from s0."""
    A, B, modal = continuous(p)
    if modal is None or len(u) == 0:
        Phi, Gamma = discretize(p, dt)
        return simulate_recursion(Phi, Gamma, C, u, s0)
    V, lam, Vinv, VinvB = modal
    mu = np.exp(lam * dt)
    return modal_recursion(V, Vinv, mu, (np.expm1(lam * dt) / lam)[:, None] * VinvB, C, u, s0)


def _linear(segments: list[Segment], dt: float, u: np.ndarray, C: np.ndarray) -> np.ndarray:
    """C z_n over the record, segment by segment, v1 = w + (k1/m1) zr continuous across a change."""
    out = np.empty((len(u), C.shape[0]))
    s = np.zeros(4)
    r_prev = None
    for a, b, q in segments:
        r = q.k1 / q.m1
        if r_prev is not None:
            s[W] += (r_prev - r) * u[a - 1, 1]
        out[a:b], s = _block(q, dt, u[a:b], C, s)
        r_prev = r
    return out


def linear_states(p: QuarterCarParams, dt: float, u: np.ndarray) -> np.ndarray:
    """Internal states z_n = [x1, w, x2, v2] (N, 4) of the constant-coefficient model, from rest."""
    return _block(p, float(dt), np.asarray(u, float), EYE4, None)[0]


def linear_outputs(p: QuarterCarParams, dt: float, u: np.ndarray) -> np.ndarray:
    """[x1, x2] (N, 2) of the constant-coefficient model, from rest (the diagnosis's baseline)."""
    return _block(p, float(dt), np.asarray(u, float), C_OUT, None)[0]


def physical_states(p: QuarterCarParams, z: np.ndarray, zr: np.ndarray) -> np.ndarray:
    """[x1, v1, x2, v2] (N, 4) from internal states and the road height held from t_n."""
    x = np.array(z, dtype=float)
    x[:, W] = z[:, W] + p.k1 / p.m1 * np.asarray(zr, float)
    return x


# --- the sensor delay ------------------------------------------------------------------------------


def _delayed(z: np.ndarray, u: np.ndarray, groups: list[tuple[np.ndarray, QuarterCarParams]],
             h: float, delay: float) -> np.ndarray:
    """[x1, x2] at t_j − delay from the states z_j and held inputs u_j on a grid of step h.

    ``groups``: (mask of samples, constants of their step), so each sample's fractional step uses
    the matrices of its own segment (and mode). A negative delay: :func:`_advanced`."""
    if delay < 0.0:
        return _advanced(z, u, groups, h, -delay)
    n = len(z)
    m = int(math.floor(delay / h))
    f = delay - m * h
    out = np.zeros((n, 2))
    if f <= 1e-12 * h:  # a whole number of steps
        if m < n:
            out[m:] = z[: n - m][:, [0, 2]]
        return out
    src = np.arange(n) - m - 1
    for mask, q in groups:
        Phi, Gamma = discretize(q, h - f)
        take = np.flatnonzero(mask[np.clip(src, 0, None)] & (src >= 0))
        zz = z[src[take]] @ Phi.T + u[src[take]] @ Gamma.T
        out[take] = zz[:, [0, 2]]
    return out


def _advanced(z: np.ndarray, u: np.ndarray, groups: list[tuple[np.ndarray, QuarterCarParams]],
              h: float, lead: float) -> np.ndarray:
    """[x1, x2] at t_j + lead (lead > 0: the outputs lead the inputs), exact for held inputs:
    Φ(f) z_{j+m} + Γ(f) u_{j+m} with lead = m·h + f. The record ends at t_{N−1} + h under the last
    input; samples whose t_j + lead lies beyond the last state it defines (t_{N−1} + f) are held at
    it (no extrapolation: the inputs beyond the record are unknown)."""
    n = len(z)
    m = int(math.floor(lead / h))
    f = lead - m * h
    out = np.zeros((n, 2))
    if n == 0:
        return out
    if f <= 1e-12 * h:  # a whole number of steps
        if m < n:
            out[: n - m] = z[m:][:, [0, 2]]
            out[n - m :] = z[-1, [0, 2]]
        else:
            out[:] = z[-1, [0, 2]]
        return out
    src = np.arange(n) + m
    valid = src <= n - 1
    for mask, q in groups:
        Phi, Gamma = discretize(q, f)
        take = np.flatnonzero(valid & mask[np.clip(src, 0, n - 1)])
        zz = z[src[take]] @ Phi.T + u[src[take]] @ Gamma.T
        out[take] = zz[:, [0, 2]]
    last = n - 1 - m
    if last < 0:
        out[:] = z[-1, [0, 2]]
    else:
        out[last + 1 :] = out[last]
    return out


def _segment_groups(segments: list[Segment], n: int, sub: int = 1
                    ) -> list[tuple[np.ndarray, QuarterCarParams]]:
    groups = []
    for a, b, q in segments:
        mask = np.zeros(n, dtype=bool)
        mask[a * sub : b * sub] = True
        groups.append((mask, q))
    return groups


# --- the per-sample loop ---------------------------------------------------------------------------


def _loop(params: QuarterCarParams, dt: float, u: np.ndarray, segments: list[Segment], terms: Terms
          ) -> np.ndarray:
    """[x1, x2] of the model with forces of the state (and a contact), step by exact step."""
    contact_term: Contact | None = terms.contact
    sub = max([1, *(int(f.substeps(params, dt)) for f in terms.forces)])
    h = dt / sub
    n = len(u)
    delay = terms.delay
    keep = delay != 0.0
    # Laws held at their value at the step's start, by channel; smooth ones at the mid-step state.
    wheel = tuple(f.law(params, h) for f in terms.forces if f.channel == WHEEL and not f.midpoint
                  and not f.through_tire)
    strut = tuple(f.law(params, h) for f in terms.forces if f.channel != WHEEL and not f.midpoint)
    tire_held = tuple(f.law(params, h) for f in terms.forces if f.channel == WHEEL and f.through_tire
                      and not f.midpoint)
    smooth = tuple((f.channel == WHEEL, f.through_tire, f.law(params, h)) for f in terms.forces
                   if f.midpoint)
    memory = [0.0] * len(smooth)
    F, ZR, FA = (u[:, j].tolist() for j in range(3))
    out = np.empty((n, 2))
    zs: list[tuple[float, ...]] = []
    us: list[tuple[float, float, float]] = []
    flight_at: list[bool] = []

    # The contact: the flight model has no tire (c1 -> 0, k1 = 0), so there its w is v1 itself.
    fs = 0.0 if contact_term is None else float(contact_term.static_load)
    K = 8 if contact_term is None else int(contact_term.fractions)
    flight = params.with_tire(1e-9, 0.0)
    rows_cache: dict[tuple[bool, int, int], Rows] = {}

    def rows_of(seg: int, is_contact: bool, k: int) -> Rows:
        key = (is_contact, seg if is_contact else -1, k)
        rows = rows_cache.get(key)
        if rows is None:
            rows = rows_cache[key] = step_rows(segments[seg][2] if is_contact else flight, h * k / K)
        return rows

    def half_of(seg: int, is_contact: bool) -> Rows:  # the midpoint predictor's half step
        if not smooth:
            return ()
        key = (is_contact, seg if is_contact else -1, -1)
        rows = rows_cache.get(key)
        if rows is None:
            rows = rows_cache[key] = step_rows(segments[seg][2] if is_contact else flight, 0.5 * h)
        return rows

    seg_starts = [a for a, _, _ in segments]
    seg = 0
    q = segments[0][2]
    r, c1 = q.k1 / q.m1, q.c1
    rows, rows_half = rows_of(0, True, K), half_of(0, True)
    z: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    contact = True
    next_start = seg_starts[1] if len(seg_starts) > 1 else n
    for i in range(n):
        if i == next_start:  # new c1, k1: keep v1 = w + r zr (the road held before the change)
            seg += 1
            q = segments[seg][2]
            r_new = q.k1 / q.m1
            if contact:
                z = (z[0], z[1] + (r - r_new) * ZR[i - 1], z[2], z[3])
            r, c1 = r_new, q.c1
            rows, rows_half = rows_of(seg, contact, K), half_of(seg, contact)
            next_start = seg_starts[seg + 1] if seg + 1 < len(seg_starts) else n
        out[i, 0] = z[0]
        out[i, 1] = z[2]
        zr, fw0, fa0 = ZR[i], F[i], FA[i]
        for _ in range(sub):
            x1, w, x2, v2 = z
            if contact_term is not None:
                g0 = fs + c1 * (zr - x1)
                if (g0 > 0.0) != contact:  # v1 continuous: w = v1 − r zr in contact, v1 in flight
                    contact = g0 > 0.0
                    w = w - r * zr if contact else w + r * zr
                    z = (x1, w, x2, v2)
                    rows, rows_half = rows_of(seg, contact, K), half_of(seg, contact)
                    memory = [0.0] * len(smooth)
            v1 = w + r * zr if contact else w
            fw, fa = fw0, fa0
            for law in wheel:
                fw += law(x1, v1, x2, v2, zr)
            for law in strut:
                fa += law(x1, v1, x2, v2, zr)
            if contact:
                for law in tire_held:
                    fw += law(x1, v1, x2, v2, zr)
            else:
                fw -= fs
            if smooth:  # the exact half step under the other forces and their own last values
                hw = hs = 0.0
                for j, (on_wheel, _, _) in enumerate(smooth):
                    if on_wheel:
                        hw += memory[j]
                    else:
                        hs += memory[j]
                m1, mw, m2, mv2 = zoh_step(rows_half, z, (fw + hw, zr, fa + hs))
                mv1 = mw + r * zr if contact else mw
                for j, (on_wheel, through_tire, law) in enumerate(smooth):
                    value = 0.0 if (through_tire and not contact) else law(m1, mv1, m2, mv2, zr)
                    memory[j] = value
                    if on_wheel:
                        fw += value
                    else:
                        fa += value
            if keep:
                zs.append(z)
                us.append((fw, zr, fa))
                flight_at.append(not contact)
            if contact_term is None:
                z = zoh_step(rows, z, (fw, zr, fa))
                continue
            trial = zoh_step(rows, z, (fw, zr, fa))
            g1 = fs + c1 * (zr - trial[0])
            if (g1 > 0.0) == contact:
                z = trial
                continue
            # The sign changes within the step: split it at the crossing, finish in the other mode.
            k = min(max(int(round(g0 / (g0 - g1) * K)), 1), K - 1)
            mid = zoh_step(rows_of(seg, contact, k), z, (fw, zr, fa))
            contact = not contact
            memory = [0.0] * len(smooth)
            mid = (mid[0], mid[1] - r * zr if contact else mid[1] + r * zr, mid[2], mid[3])
            fw = fw + fs if contact else fw - fs
            z = zoh_step(rows_of(seg, contact, K - k), mid, (fw, zr, fa))
            rows, rows_half = rows_of(seg, contact, K), half_of(seg, contact)
    if not keep:
        return out
    zf, uf, fl = np.array(zs), np.array(us), np.array(flight_at)
    groups = [(mask & ~fl, qq) for mask, qq in _segment_groups(segments, len(zf), sub)]
    groups.append((fl, flight))
    return _delayed(zf, uf, groups, h, delay)[::sub]


# --- the one entry -------------------------------------------------------------------------------


def simulate_record(params: QuarterCarParams, dt: float, inputs: np.ndarray, terms: Terms = NO_TERMS
                    ) -> np.ndarray:
    """Outputs (N, 2) = [x1, x2] at t_n = n·dt of the quarter car with ``terms``, from rest.

    ``inputs`` (N, 3) = [F, zr, Fa] held per sample; the terms' extra inputs are added to them.
    """
    dt = float(dt)
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt}")
    u = np.array(inputs, dtype=float)
    if u.ndim != 2 or u.shape[1] != 3:
        raise ValueError(f"inputs must have shape (N, 3) [force, road_height, actuator_force], got {u.shape}")
    n = len(u)
    for extra in terms.inputs:
        u[:, extra.channel] += extra.values
    coefficients = terms.coefficients or Coefficients((0,))
    segments = coefficients.segments(params, n) if n else [(0, 0, params)]
    delay = terms.delay
    if terms.per_sample:
        y = _loop(params, dt, u, segments, terms)
    elif delay != 0.0:
        z = _linear(segments, dt, u, EYE4)
        y = _delayed(z, u, _segment_groups(segments, n), dt, delay)
    else:
        y = _linear(segments, dt, u, C_OUT)
    for t in terms.outputs:
        if isinstance(t, OutputScale):
            y[:, t.output] = t.gain * y[:, t.output] + t.offset
    return y
