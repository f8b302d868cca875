"""The ground-truth quarter car: classical RK4 on the physical equations of contract §1.

A test oracle (see :mod:`tire_start_ros.testing`): it shares no code with the model it checks (no
ZOH discretisation, modal recursion, Toeplitz or per-sample stepper of ``model/``, no effect
formulation of ``analysis/effects``), so a test comparing the two is no inverse crime. A hidden
effect enters as a force inside the derivative (``eff``: ``b2``/``qs`` progressive tire,
``static_load`` lift-off, ``friction``/``v0`` dry strut friction), as time-varying coefficients
(``c1``, ``k1`` per sample), as a road height per substep (``road_sub``, the flat spot) or as a
measurement delay.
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
    ft = c1 * (zr - x1) - k1 * v1
    if "b2" in eff:
        q = (zr - x1) / eff["qs"]
        ft += c1 * eff["qs"] * eff["b2"] * q * q
    if "static_load" in eff and ft < -eff["static_load"]:
        ft = -eff["static_load"]
    fs_ = p.c2 * (x1 - x2) + p.k2 * (v1 - v2)
    fr = eff["friction"] * math.tanh((v1 - v2) / eff["v0"]) if "friction" in eff else 0.0
    return v1, (ft - fs_ + f - fa - fr) / p.m1, v2, (fs_ + fa + fr) / p.m2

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
) -> np.ndarray:
    """Per-sample reference: RK4 with ``sub`` substeps per sample, inputs held per sample.

    ``road_sub`` (N, sub) overrides the road height per substep (the flat spot); a change of the road
    height makes v1 jump by k1·Δzr/m1 while in contact (the impulse of k1·zr'), as contract §1.
    Returns [x1, x2] at t_n (or at t_n − delay, by linear interpolation of the substep grid).
    """
    n = len(u)
    wmax = math.sqrt((p.c1 + p.c2) / p.m1 * 1.3)
    if sub is None:
        stiff = eff.get("friction", 0.0) / eff.get("v0", 1.0) * (1.0 / p.m1 + 1.0 / p.m2)
        sub = max(2, int(math.ceil(dt * max(wmax / 0.15, stiff / 1.0))))
    h = dt / sub
    c1 = np.full(n, p.c1) if c1 is None else c1
    k1 = np.full(n, p.k1) if k1 is None else k1
    fine = np.empty((n * sub + 1, 2))
    x1 = v1 = x2 = v2 = 0.0
    zr_prev = 0.0
    j = 0
    for i in range(n):
        f, zr0, fa = float(u[i, 0]), float(u[i, 1]), float(u[i, 2])
        c, k = float(c1[i]), float(k1[i])
        for s in range(sub):
            fine[j, 0], fine[j, 1] = x1, x2
            j += 1
            zr = zr0 + (float(road_sub[i, s]) if road_sub is not None else 0.0)
            if zr != zr_prev:
                contact = ("static_load" not in eff) or (
                    eff["static_load"] + c * (zr_prev - x1) - k * v1 > 0.0
                )
                if contact:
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
    tf = np.arange(n * sub + 1) * h
    tn = np.arange(n) * dt - delay
    return np.column_stack([np.interp(tn, tf, fine[:, 0], left=0.0), np.interp(tn, tf, fine[:, 1], left=0.0)])
