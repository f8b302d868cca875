"""The ground-truth quarter car: classical RK4 on the physical equations of contract §1.

A test oracle (see :mod:`tire_start_ros.testing`): it shares no code with the model it checks (no
ZOH discretisation, modal recursion, Toeplitz or per-sample stepper of ``model/``, no effect
formulation of ``analysis/effects``), so a test comparing the two is no inverse crime. A hidden
effect enters as a force inside the derivative, as time-varying coefficients (``c1``, ``k1`` per
sample), as a road height per substep (``road_sub``, the flat spot) or as a measurement delay
(either sign). The RK4 loop is compiled with numba (46x the plain-Python loop it replaced, the
same numbers to the last bit on every effect of the generator); the effects reach it as a vector
(:func:`effect_vector`). The keys of ``eff`` (every one optional; absent keys leave the linear car):

* ``b2``/``qs``: progressive tire c1·q·(1 + b2·q/qs), q the dynamic compression (with
  ``b2_one_sided``: in compression only, linear in extension, so that the tangent stiffness never
  turns negative when b2 is large);
* ``power_n``/``power_w``/``power_qs``: power-law tire, total force W·(Q/Q_s)^n (Q = Q_s + q the
  total compression, zero force once Q < 0), W the static load; Q_s = n·W/c1 so that the tangent
  stiffness at rest is c1;
* ``static_load``: lift-off, the tire force cannot pull more than the static load;
* ``friction``/``v0``: dry strut friction F·tanh(v/v0); with ``static_friction``/``stribeck_v``
  Stribeck-like, (F + (Fs − F)·exp(−(v/vs)²))·tanh(v/v0);
* ``k2_compression``/``k2_rebound``: the strut damps v1 − v2 > 0 (compression: the wheel moves up
  towards the body) and v1 − v2 < 0 (rebound) with different coefficients, replacing k2;
* ``bump_clearance``/``bump_stiffness``/``bump_exponent`` (and ``rebound_clearance``): a stop
  force bump_stiffness·δ^exponent (N/m^exponent) once the compression x1 − x2 exceeds the
  clearance by δ (or the extension x2 − x1 exceeds ``rebound_clearance``);
* ``m3``/``c3``/``k3``: a third mass (an engine or seat) on the body through a spring and damper;
  states x3, v3 are integrated beside the others (the generator lowers m2 by m3 so that the sprung
  mass is unchanged);
* ``extra_stiffness``: only sizes the substeps (N/m of a stop or of a stiff term).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from tire_start_ros.model.params import QuarterCarParams

# The effect keys, in the order of the vector the compiled RK4 reads (NaN: the key is absent).
EFFECT_KEYS = ("power_n", "power_w", "power_qs", "b2", "qs", "b2_one_sided", "static_load", "k2_compression",
               "k2_rebound", "bump_clearance", "bump_stiffness", "bump_exponent", "rebound_clearance",
               "friction", "v0", "static_friction", "stribeck_v")
(POWER_N, POWER_W, POWER_QS, B2, QS, B2_ONE_SIDED, STATIC_LOAD, K2_COMPRESSION, K2_REBOUND, BUMP_CLEARANCE,
 BUMP_STIFFNESS, BUMP_EXPONENT, REBOUND_CLEARANCE, FRICTION, V0, STATIC_FRICTION,
 STRIBECK_V) = range(len(EFFECT_KEYS))
# Keys read elsewhere: the third mass (_run6) and the substeps' size (truth_simulate).
OTHER_KEYS = ("m3", "c3", "k3", "extra_stiffness")


def effect_vector(eff: dict[str, Any]) -> np.ndarray:
    """``eff`` as the compiled RK4 reads it: one float per key of EFFECT_KEYS, NaN where absent
    (a missing ``bump_exponent`` is 1, as the stop's law says)."""
    unknown = set(eff) - set(EFFECT_KEYS) - set(OTHER_KEYS)
    if unknown:
        raise ValueError(f"truth_simulate: unknown effect keys {sorted(unknown)}")
    e = np.full(len(EFFECT_KEYS), np.nan)
    for i, key in enumerate(EFFECT_KEYS):
        if key in eff:
            e[i] = float(eff[key])
    if not math.isnan(e[BUMP_CLEARANCE]) and math.isnan(e[BUMP_EXPONENT]):
        e[BUMP_EXPONENT] = 1.0
    return e


@numba.njit(cache=True)
def _has(e: np.ndarray, i: int) -> bool:
    return not math.isnan(e[i])


@numba.njit(cache=True)
def _deriv_e(x1: float, v1: float, x2: float, v2: float, zr: float, f: float, fa: float, c1: float, k1: float,
             m1: float, m2: float, c2: float, k2: float, e: np.ndarray) -> tuple[float, float, float, float]:
    """(x1', v1', x2', v2') of the car with the effects of ``e`` (:func:`effect_vector`)."""
    if _has(e, POWER_N):
        ratio = 1.0 + (zr - x1) / e[POWER_QS]
        ft = e[POWER_W] * (ratio ** e[POWER_N] - 1.0) - k1 * v1 if ratio > 0.0 else -e[POWER_W]
    else:
        ft = c1 * (zr - x1) - k1 * v1
    if _has(e, B2):
        q = (zr - x1) / e[QS]
        if not _has(e, B2_ONE_SIDED) or q > 0.0:
            ft += c1 * e[QS] * e[B2] * q * q
    if _has(e, STATIC_LOAD) and ft < -e[STATIC_LOAD]:
        ft = -e[STATIC_LOAD]
    if _has(e, K2_COMPRESSION):
        vrel = v1 - v2
        fs_ = c2 * (x1 - x2) + (e[K2_COMPRESSION] if vrel > 0.0 else e[K2_REBOUND]) * vrel
    else:
        fs_ = c2 * (x1 - x2) + k2 * (v1 - v2)
    if _has(e, BUMP_CLEARANCE):
        fs_ += _stop_force(x1 - x2, e)
    fr = _friction(v1 - v2, e) if _has(e, FRICTION) else 0.0
    return v1, (ft - fs_ + f - fa - fr) / m1, v2, (fs_ + fa + fr) / m2


def _deriv(x1: float, v1: float, x2: float, v2: float, zr: float, f: float, fa: float, c1: float, k1: float,
           p: QuarterCarParams, eff: dict[str, float]) -> tuple[float, float, float, float]:
    """(x1', v1', x2', v2') of the car with the effects ``eff`` (a dict of the keys above)."""
    return _deriv_e(x1, v1, x2, v2, zr, f, fa, c1, k1, p.m1, p.m2, p.c2, p.k2, effect_vector(eff))


@numba.njit(cache=True)
def _friction(vrel: float, e: np.ndarray) -> float:
    """Dry strut friction, Coulomb smoothed over v0, Stribeck-like when ``static_friction`` is set."""
    level = e[FRICTION]
    if _has(e, STATIC_FRICTION):
        level += (e[STATIC_FRICTION] - level) * math.exp(-((vrel / e[STRIBECK_V]) ** 2))
    return level * math.tanh(vrel / e[V0])


@numba.njit(cache=True)
def _stop_force(travel: float, e: np.ndarray) -> float:
    """The bump stop's (and rebound stop's) force on the strut, + pushing the body up."""
    over = travel - e[BUMP_CLEARANCE]
    if over > 0.0:
        return e[BUMP_STIFFNESS] * over ** e[BUMP_EXPONENT]
    if _has(e, REBOUND_CLEARANCE):
        under = -travel - e[REBOUND_CLEARANCE]
        if under > 0.0:
            return -e[BUMP_STIFFNESS] * under ** e[BUMP_EXPONENT]
    return 0.0


def _deriv6(s: tuple[float, ...], zr: float, f: float, fa: float, c1: float, k1: float,
            p: QuarterCarParams, eff: dict[str, float], e: np.ndarray) -> tuple[float, ...]:
    """The quarter car with a third mass (x3, v3) on the body: s = (x1, v1, x2, v2, x3, v3)."""
    a = _deriv_e(s[0], s[1], s[2], s[3], zr, f, fa, c1, k1, p.m1, p.m2, p.c2, p.k2, e)
    f3 = eff["c3"] * (s[2] - s[4]) + eff["k3"] * (s[3] - s[5])  # on the third mass, + up
    return a[0], a[1], a[2], a[3] - f3 / p.m2, s[5], f3 / eff["m3"]


def _step(x: tuple[float, ...], dx: tuple[float, ...], h: float) -> tuple[float, ...]:
    return tuple(xi + h * di for xi, di in zip(x, dx, strict=True))


@numba.njit(cache=True)
def _in_contact(e: np.ndarray, c: float, k: float, zr_prev: float, x1: float, v1: float) -> bool:
    if _has(e, POWER_N):
        return 1.0 + (zr_prev - x1) / e[POWER_QS] > 0.0
    return (not _has(e, STATIC_LOAD)) or (e[STATIC_LOAD] + c * (zr_prev - x1) - k * v1 > 0.0)


def truth_simulate(
    p: QuarterCarParams,
    dt: float,
    u: np.ndarray,
    eff: dict[str, Any],
    c1: np.ndarray | None = None,
    k1: np.ndarray | None = None,
    road_sub: np.ndarray | None = None,
    sub: int | None = None,
    delay: float = 0.0,
    return_states: bool = False,
) -> np.ndarray:
    """Per-sample reference: RK4 with ``sub`` substeps per sample, inputs held per sample.

    ``road_sub`` (N, sub) overrides the road height per substep (the flat spot); a change of the road
    height makes v1 jump by k1·Δzr/m1 while in contact (the impulse of k1·zr'), as contract §1.
    Returns [x1, x2] at t_n − delay by linear interpolation of the substep grid (a negative delay
    reads ahead: the caller simulates |delay| beyond the samples it keeps; ahead of the last substep
    the last state is held). ``return_states``: [x1, v1, x2, v2] (and x3, v3 with a third mass)
    at t_n instead, without delay.
    """
    n = len(u)
    wmax = math.sqrt((p.c1 + p.c2 + eff.get("extra_stiffness", 0.0)) / p.m1 * 1.3)
    if sub is None:
        level = max(eff.get("friction", 0.0), eff.get("static_friction", 0.0))
        stiff = level / eff.get("v0", 1.0) * (1.0 / p.m1 + 1.0 / p.m2)
        sub = max(2, int(math.ceil(dt * max(wmax / 0.15, stiff / 1.0))))
    h = dt / sub
    c1 = np.full(n, p.c1) if c1 is None else c1
    k1 = np.full(n, p.k1) if k1 is None else k1
    if "m3" in eff:
        fine, states = _run6(p, h, sub, u, eff, c1, k1, road_sub)
    else:
        fine, states = _run4(p, h, sub, u, eff, c1, k1, road_sub)
    if return_states:
        return states
    tf = np.arange(n * sub + 1) * h
    tn = np.arange(n) * dt - delay
    return np.column_stack([np.interp(tn, tf, fine[:, 0], left=0.0), np.interp(tn, tf, fine[:, 1], left=0.0)])


def _run4(p: QuarterCarParams, h: float, sub: int, u: np.ndarray, eff: dict[str, Any], c1: np.ndarray,
          k1: np.ndarray, road_sub: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The two-mass car: [x1, x2] per substep and [x1, v1, x2, v2] per sample (compiled RK4)."""
    n = len(u)
    road = np.zeros((n, sub)) if road_sub is None else np.ascontiguousarray(road_sub, dtype=float)
    fine = np.empty((n * sub + 1, 2))
    states = np.empty((n, 4))
    _rk4_loop(np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(c1, dtype=float),
              np.ascontiguousarray(k1, dtype=float), road, h, sub, p.m1, p.m2, p.c2, p.k2,
              effect_vector(eff), fine, states)
    return fine, states


@numba.njit(cache=True)
def _rk4_loop(u: np.ndarray, c1: np.ndarray, k1: np.ndarray, road: np.ndarray, h: float, sub: int,
              m1: float, m2: float, c2: float, k2: float, e: np.ndarray, fine: np.ndarray,
              states: np.ndarray) -> None:
    """Classical RK4 with ``sub`` substeps per sample, inputs held per sample, written into
    ``fine`` and ``states``; a change of the road height makes v1 jump by k1·Δzr/m1 in contact."""
    x1 = v1 = x2 = v2 = 0.0
    zr_prev = 0.0
    j = 0
    for i in range(u.shape[0]):
        f, zr0, fa = u[i, 0], u[i, 1], u[i, 2]
        c, k = c1[i], k1[i]
        states[i, 0], states[i, 1], states[i, 2], states[i, 3] = x1, v1, x2, v2
        for s in range(sub):
            fine[j, 0], fine[j, 1] = x1, x2
            j += 1
            zr = zr0 + road[i, s]
            if zr != zr_prev:
                if _in_contact(e, c, k, zr_prev, x1, v1):
                    v1 += k / m1 * (zr - zr_prev)
                zr_prev = zr
            a = _deriv_e(x1, v1, x2, v2, zr, f, fa, c, k, m1, m2, c2, k2, e)
            b = _deriv_e(x1 + 0.5 * h * a[0], v1 + 0.5 * h * a[1], x2 + 0.5 * h * a[2], v2 + 0.5 * h * a[3],
                         zr, f, fa, c, k, m1, m2, c2, k2, e)
            cc = _deriv_e(x1 + 0.5 * h * b[0], v1 + 0.5 * h * b[1], x2 + 0.5 * h * b[2], v2 + 0.5 * h * b[3],
                          zr, f, fa, c, k, m1, m2, c2, k2, e)
            d = _deriv_e(x1 + h * cc[0], v1 + h * cc[1], x2 + h * cc[2], v2 + h * cc[3],
                         zr, f, fa, c, k, m1, m2, c2, k2, e)
            x1 += h / 6.0 * (a[0] + 2 * b[0] + 2 * cc[0] + d[0])
            v1 += h / 6.0 * (a[1] + 2 * b[1] + 2 * cc[1] + d[1])
            x2 += h / 6.0 * (a[2] + 2 * b[2] + 2 * cc[2] + d[2])
            v2 += h / 6.0 * (a[3] + 2 * b[3] + 2 * cc[3] + d[3])
    fine[j, 0], fine[j, 1] = x1, x2


def _run6(p: QuarterCarParams, h: float, sub: int, u: np.ndarray, eff: dict[str, Any], c1: np.ndarray,
          k1: np.ndarray, road_sub: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The car with a third mass on the body: the same RK4 on six states (tuples, slower)."""
    n = len(u)
    fine = np.empty((n * sub + 1, 2))
    states = np.empty((n, 6))
    x: tuple[float, ...] = (0.0,) * 6
    e = effect_vector(eff)
    zr_prev = 0.0
    j = 0
    for i in range(n):
        f, zr0, fa = float(u[i, 0]), float(u[i, 1]), float(u[i, 2])
        c, k = float(c1[i]), float(k1[i])
        states[i] = x
        for s in range(sub):
            fine[j, 0], fine[j, 1] = x[0], x[2]
            j += 1
            zr = zr0 + (float(road_sub[i, s]) if road_sub is not None else 0.0)
            if zr != zr_prev:
                if _in_contact(e, c, k, zr_prev, x[0], x[1]):
                    x = (x[0], x[1] + k / p.m1 * (zr - zr_prev), *x[2:])
                zr_prev = zr
            a = _deriv6(x, zr, f, fa, c, k, p, eff, e)
            b = _deriv6(_step(x, a, 0.5 * h), zr, f, fa, c, k, p, eff, e)
            cc = _deriv6(_step(x, b, 0.5 * h), zr, f, fa, c, k, p, eff, e)
            d = _deriv6(_step(x, cc, h), zr, f, fa, c, k, p, eff, e)
            x = tuple(xi + h / 6.0 * (ai + 2 * bi + 2 * ci + di)
                      for xi, ai, bi, ci, di in zip(x, a, b, cc, d, strict=True))
    fine[j] = x[0], x[2]
    return fine, states
