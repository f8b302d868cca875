"""The ground-truth quarter car: classical RK4 on the physical equations of contract §1.

A test oracle (see :mod:`tire_start_ros.testing`): it shares no code with the model it checks (no
ZOH discretisation, modal recursion, Toeplitz or per-sample stepper of ``model/``, no effect
formulation of ``analysis/effects``), so a test comparing the two is no inverse crime. A hidden
effect enters as a force inside the derivative, as time-varying coefficients (``c1``, ``k1`` per
sample), as a road height per substep (``road_sub``, the flat spot) or as a measurement delay
(either sign). The keys of ``eff`` (every one optional; absent keys leave the linear car):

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

import numpy as np

from tire_start_ros.model.params import QuarterCarParams


def _deriv(
    x1: float,
    v1: float,
    x2: float,
    v2: float,
    zr: float,
    f: float,
    fa: float,
    c1: float,
    k1: float,
    p: QuarterCarParams,
    eff: dict[str, float],
) -> tuple[float, float, float, float]:
    if "power_n" in eff:
        ratio = 1.0 + (zr - x1) / eff["power_qs"]
        ft = eff["power_w"] * (ratio ** eff["power_n"] - 1.0) - k1 * v1 if ratio > 0.0 else -eff["power_w"]
    else:
        ft = c1 * (zr - x1) - k1 * v1
    if "b2" in eff:
        q = (zr - x1) / eff["qs"]
        if "b2_one_sided" not in eff or q > 0.0:
            ft += c1 * eff["qs"] * eff["b2"] * q * q
    if "static_load" in eff and ft < -eff["static_load"]:
        ft = -eff["static_load"]
    if "k2_compression" in eff:
        vrel = v1 - v2
        fs_ = p.c2 * (x1 - x2) + (eff["k2_compression"] if vrel > 0.0 else eff["k2_rebound"]) * vrel
    else:
        fs_ = p.c2 * (x1 - x2) + p.k2 * (v1 - v2)
    if "bump_clearance" in eff:
        fs_ += _stop_force(x1 - x2, eff)
    fr = _friction(v1 - v2, eff) if "friction" in eff else 0.0
    return v1, (ft - fs_ + f - fa - fr) / p.m1, v2, (fs_ + fa + fr) / p.m2


def _friction(vrel: float, eff: dict[str, float]) -> float:
    """Dry strut friction, Coulomb smoothed over v0, Stribeck-like when ``static_friction`` is set."""
    level = eff["friction"]
    if "static_friction" in eff:
        level += (eff["static_friction"] - level) * math.exp(-((vrel / eff["stribeck_v"]) ** 2))
    return level * math.tanh(vrel / eff["v0"])


def _stop_force(travel: float, eff: dict[str, float]) -> float:
    """The bump stop's (and rebound stop's) force on the strut, + pushing the body up."""
    over = travel - eff["bump_clearance"]
    if over > 0.0:
        return eff["bump_stiffness"] * over ** eff.get("bump_exponent", 1.0)
    if "rebound_clearance" in eff:
        under = -travel - eff["rebound_clearance"]
        if under > 0.0:
            return -eff["bump_stiffness"] * under ** eff.get("bump_exponent", 1.0)
    return 0.0


def _deriv6(s: tuple[float, ...], zr: float, f: float, fa: float, c1: float, k1: float,
            p: QuarterCarParams, eff: dict[str, float]) -> tuple[float, ...]:
    """The quarter car with a third mass (x3, v3) on the body: s = (x1, v1, x2, v2, x3, v3)."""
    a = _deriv(s[0], s[1], s[2], s[3], zr, f, fa, c1, k1, p, eff)
    f3 = eff["c3"] * (s[2] - s[4]) + eff["k3"] * (s[3] - s[5])  # on the third mass, + up
    return a[0], a[1], a[2], a[3] - f3 / p.m2, s[5], f3 / eff["m3"]


def _step(x: tuple[float, ...], dx: tuple[float, ...], h: float) -> tuple[float, ...]:
    return tuple(xi + h * di for xi, di in zip(x, dx, strict=True))


def _in_contact(eff: dict[str, Any], c: float, k: float, zr_prev: float, x1: float, v1: float) -> bool:
    if "power_n" in eff:
        return 1.0 + (zr_prev - x1) / eff["power_qs"] > 0.0
    return ("static_load" not in eff) or (eff["static_load"] + c * (zr_prev - x1) - k * v1 > 0.0)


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
    """The two-mass car: [x1, x2] per substep and [x1, v1, x2, v2] per sample (scalar RK4, fast)."""
    n = len(u)
    fine = np.empty((n * sub + 1, 2))
    states = np.empty((n, 4))
    x1 = v1 = x2 = v2 = 0.0
    zr_prev = 0.0
    j = 0
    for i in range(n):
        f, zr0, fa = float(u[i, 0]), float(u[i, 1]), float(u[i, 2])
        c, k = float(c1[i]), float(k1[i])
        states[i] = x1, v1, x2, v2
        for s in range(sub):
            fine[j, 0], fine[j, 1] = x1, x2
            j += 1
            zr = zr0 + (float(road_sub[i, s]) if road_sub is not None else 0.0)
            if zr != zr_prev:
                if _in_contact(eff, c, k, zr_prev, x1, v1):
                    v1 += k / p.m1 * (zr - zr_prev)
                zr_prev = zr
            a = _deriv(x1, v1, x2, v2, zr, f, fa, c, k, p, eff)
            b = _deriv(x1 + 0.5 * h * a[0], v1 + 0.5 * h * a[1], x2 + 0.5 * h * a[2], v2 + 0.5 * h * a[3],
                       zr, f, fa, c, k, p, eff)
            cc = _deriv(x1 + 0.5 * h * b[0], v1 + 0.5 * h * b[1], x2 + 0.5 * h * b[2], v2 + 0.5 * h * b[3],
                        zr, f, fa, c, k, p, eff)
            d = _deriv(x1 + h * cc[0], v1 + h * cc[1], x2 + h * cc[2], v2 + h * cc[3],
                       zr, f, fa, c, k, p, eff)
            x1 += h / 6.0 * (a[0] + 2 * b[0] + 2 * cc[0] + d[0])
            v1 += h / 6.0 * (a[1] + 2 * b[1] + 2 * cc[1] + d[1])
            x2 += h / 6.0 * (a[2] + 2 * b[2] + 2 * cc[2] + d[2])
            v2 += h / 6.0 * (a[3] + 2 * b[3] + 2 * cc[3] + d[3])
    fine[j] = x1, x2
    return fine, states


def _run6(p: QuarterCarParams, h: float, sub: int, u: np.ndarray, eff: dict[str, Any], c1: np.ndarray,
          k1: np.ndarray, road_sub: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The car with a third mass on the body: the same RK4 on six states (tuples, slower)."""
    n = len(u)
    fine = np.empty((n * sub + 1, 2))
    states = np.empty((n, 6))
    x: tuple[float, ...] = (0.0,) * 6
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
                if _in_contact(eff, c, k, zr_prev, x[0], x[1]):
                    x = (x[0], x[1] + k / p.m1 * (zr - zr_prev), *x[2:])
                zr_prev = zr
            a = _deriv6(x, zr, f, fa, c, k, p, eff)
            b = _deriv6(_step(x, a, 0.5 * h), zr, f, fa, c, k, p, eff)
            cc = _deriv6(_step(x, b, 0.5 * h), zr, f, fa, c, k, p, eff)
            d = _deriv6(_step(x, cc, h), zr, f, fa, c, k, p, eff)
            x = tuple(xi + h / 6.0 * (ai + 2 * bi + 2 * ci + di)
                      for xi, ai, bi, ci, di in zip(x, a, b, cc, d, strict=True))
    fine[j] = x[0], x[2]
    return fine, states
