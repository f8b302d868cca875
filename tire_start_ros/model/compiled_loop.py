"""The simulator's per-sample loop compiled with numba: the force laws as data, the exact ZOH step.

The analysis runs the loop of :func:`~tire_start_ros.model.simulator.simulate_record` thousands of
times per diagnosis (every fit of an effect with a force of the state or a contact), so it is
machine code here instead of Python floats and closures. A force law is a kind code (the constants
of :mod:`~tire_start_ros.model.terms`) and a parameter vector (``StateForce.compiled``); each kind's
formula is one small jitted function below (:func:`law_of` calls it from Python), so each law is
written once. The matrices are the simulator's (``discretize``, precomputed per segment,
mode and step fraction by the caller): the loop only multiplies.

``cache=True`` keeps the machine code beside this file (``__pycache__``; numba falls back to a
per-user cache directory where that is not writable, ``NUMBA_CACHE_DIR`` overrides both), so only
the first process after an install pays the compile (a few seconds).

A force without a compiled form (a law written in Python only, as tests do) runs the very same
loop as plain Python (:func:`python_loop`): slow, but one definition of the loop.
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable, Sequence

import numba
import numpy as np

from tire_start_ros.model.terms import (
    ASYMMETRIC_DAMPING,
    BUMP_STOP,
    PROGRESSIVE_TIRE,
    STRUT_FRICTION,
    CompiledLaw,
    ForceLaw,
)

# numba compiles these codes in as constants, and its cache is keyed by this file's source only:
# a code changed in terms.py must change this line too (which recompiles).
if (PROGRESSIVE_TIRE, STRUT_FRICTION, ASYMMETRIC_DAMPING, BUMP_STOP) != (1, 2, 3, 4):
    raise ImportError("the law kinds of model/terms.py changed: update model/compiled_loop.py")

# How a force enters the step (from its channel, through_tire and midpoint flags, see StateForce).
HELD_WHEEL, HELD_STRUT, HELD_TIRE, MIDPOINT = 0, 1, 2, 3


# --- the laws: (parameter vector, physical state [x1, v1, x2, v2], road height) -> force (N) -------


@numba.njit(cache=True)
def progressive_tire(p: np.ndarray, x1: float, zr: float) -> float:
    """k q² (b2 + b3 q), q = (zr − x1)/q_s clipped to ±clip; p = [1/q_s, c1 q_s, b2, b3, clip]."""
    q = (zr - x1) * p[0]
    clip = p[4]
    q = clip if q > clip else (-clip if q < -clip else q)
    return p[1] * q * q * (p[2] + p[3] * q)


@numba.njit(cache=True)
def strut_friction(p: np.ndarray, v1: float, v2: float) -> float:
    """Ff tanh((v1 − v2)/v0) limited to (μ/h)|v1 − v2| (stick); p = [Ff, v0, μ/h]."""
    vrel = v1 - v2
    fr = p[0] * math.tanh(vrel / p[1])
    lim = p[2] * abs(vrel)
    return lim if fr > lim else (-lim if fr < -lim else fr)


@numba.njit(cache=True)
def asymmetric_damping(p: np.ndarray, v1: float, v2: float) -> float:
    """Δk (v1 − v2), Δk = p[0] in compression (v1 − v2 > 0), p[1] in rebound."""
    vrel = v1 - v2
    return (p[0] if vrel > 0.0 else p[1]) * vrel


@numba.njit(cache=True)
def bump_stop(p: np.ndarray, x1: float, x2: float) -> float:
    """k (s − s_c) beyond s_c, k (s − s_e) below s_e (s = x1 − x2), 0 between; p = [k, s_c, s_e]."""
    s = x1 - x2
    if s > p[1]:
        return p[0] * (s - p[1])
    if s < p[2]:
        return p[0] * (s - p[2])
    return 0.0


@numba.njit(cache=True)
def force_value(kind: int, p: np.ndarray, x1: float, v1: float, x2: float, v2: float, zr: float) -> float:
    """The force of law ``kind`` with parameters ``p`` at the physical state (the dispatch)."""
    if kind == PROGRESSIVE_TIRE:
        return progressive_tire(p, x1, zr)
    if kind == STRUT_FRICTION:
        return strut_friction(p, v1, v2)
    if kind == ASYMMETRIC_DAMPING:
        return asymmetric_damping(p, v1, v2)
    if kind == BUMP_STOP:
        return bump_stop(p, x1, x2)
    raise ValueError("unknown force law kind")


# --- the loop -----------------------------------------------------------------------------------


@numba.njit(cache=True)
def zoh_step(rows: np.ndarray, model: int, k: int, z0: float, z1: float, z2: float, z3: float,
             u0: float, u1: float, u2: float) -> tuple[float, float, float, float]:
    """z <- Φ z + Γ u with [Φ | Γ] = rows[model, k] (4 x 7), summed in the order of
    :func:`~tire_start_ros.model.state_space.zoh_step`."""
    R = rows[model, k]
    return (
        (R[0, 0] * z0 + R[0, 1] * z1 + R[0, 2] * z2 + R[0, 3] * z3
         + R[0, 4] * u0 + R[0, 5] * u1 + R[0, 6] * u2),
        (R[1, 0] * z0 + R[1, 1] * z1 + R[1, 2] * z2 + R[1, 3] * z3
         + R[1, 4] * u0 + R[1, 5] * u1 + R[1, 6] * u2),
        (R[2, 0] * z0 + R[2, 1] * z1 + R[2, 2] * z2 + R[2, 3] * z3
         + R[2, 4] * u0 + R[2, 5] * u1 + R[2, 6] * u2),
        (R[3, 0] * z0 + R[3, 1] * z1 + R[3, 2] * z2 + R[3, 3] * z3
         + R[3, 4] * u0 + R[3, 5] * u1 + R[3, 6] * u2),
    )


@numba.njit(cache=True)
def run(u: np.ndarray, sub: int, seg_starts: np.ndarray, seg_r: np.ndarray, seg_c1: np.ndarray,
        rows: np.ndarray, fractions: int, has_contact: bool, static_load: float,
        kinds: np.ndarray, pars: np.ndarray, roles: np.ndarray, on_wheel: np.ndarray,
        through_tire: np.ndarray, keep: bool, out: np.ndarray, zs: np.ndarray, us: np.ndarray,
        flying: np.ndarray) -> None:
    """The quarter car with forces of the state (and a contact), step by exact step, from rest.

    ``u`` (N·sub, 3) the inputs [F, zr, Fa] held over each substep; ``sub`` substeps of h per
    sample (N samples: ``out``'s length); segment j starts
    at sample ``seg_starts[j]`` with r = k1/m1 = ``seg_r[j]`` and c1 = ``seg_c1[j]``;
    ``rows[model, k]`` the [Φ | Γ] of a step k·h/``fractions`` (k = 1 .. fractions; k =
    fractions + 1: the half step h/2) of segment ``model`` in contact, the flight model (no
    tire) at model = number of segments. Force j: law ``kinds[j]`` with ``pars[j]``, entering as
    ``roles[j]`` (HELD_* at the substep's start, MIDPOINT at the exact half step), on the wheel
    or the strut (``on_wheel``), vanishing in flight if ``through_tire``. Writes ``out`` (N, 2) =
    [x1, x2] at the samples and, if ``keep``, every substep's start state, held inputs and mode
    into ``zs``, ``us``, ``flying`` (for the sensor delay).

    A contact (``has_contact``): while static_load + c1 (zr − x1) ≤ 0 the wheel flies (its w is
    v1 itself, the dynamic tire force −static_load); a step in which the sign changes is split at
    the crossing (rounded to 1/fractions) and finished in the other mode, v1 continuous.
    """
    n = out.shape[0]
    nf = kinds.shape[0]
    n_seg = seg_starts.shape[0]
    K = fractions
    half = K + 1
    flight = n_seg
    fs = static_load
    smooth = False
    for j in range(nf):
        if roles[j] == MIDPOINT:
            smooth = True
    memory = np.zeros(nf)  # the midpoint laws' last values (the half step holds them)
    seg = 0
    r = seg_r[0]
    c1 = seg_c1[0]
    z0 = z1 = z2 = z3 = 0.0
    contact = True
    next_start = seg_starts[1] if n_seg > 1 else n
    kept = 0
    for i in range(n):
        if i == next_start:  # new c1, k1: keep v1 = w + r zr (the road held before the change)
            seg += 1
            r_new = seg_r[seg]
            if contact:
                z1 = z1 + (r - r_new) * u[i * sub - 1, 1]
            r = r_new
            c1 = seg_c1[seg]
            next_start = seg_starts[seg + 1] if seg + 1 < n_seg else n
        out[i, 0] = z0
        out[i, 1] = z2
        for s in range(sub):
            zr = u[i * sub + s, 1]
            fw0 = u[i * sub + s, 0]
            fa0 = u[i * sub + s, 2]
            g0 = 0.0
            if has_contact:
                g0 = fs + c1 * (zr - z0)
                if (g0 > 0.0) != contact:  # v1 continuous: w = v1 − r zr in contact, v1 in flight
                    contact = g0 > 0.0
                    z1 = z1 - r * zr if contact else z1 + r * zr
                    memory[:] = 0.0
            model = seg if contact else flight
            x1, w, x2, v2 = z0, z1, z2, z3
            v1 = w + r * zr if contact else w
            fw = fw0
            fa = fa0
            for j in range(nf):
                if roles[j] == HELD_WHEEL:
                    fw += force_value(kinds[j], pars[j], x1, v1, x2, v2, zr)
            for j in range(nf):
                if roles[j] == HELD_STRUT:
                    fa += force_value(kinds[j], pars[j], x1, v1, x2, v2, zr)
            if contact:
                for j in range(nf):
                    if roles[j] == HELD_TIRE:
                        fw += force_value(kinds[j], pars[j], x1, v1, x2, v2, zr)
            else:
                fw -= fs
            if smooth:  # the exact half step under the other forces and their own last values
                hw = 0.0
                hs = 0.0
                for j in range(nf):
                    if roles[j] == MIDPOINT:
                        if on_wheel[j]:
                            hw += memory[j]
                        else:
                            hs += memory[j]
                m1, mw, m2, mv2 = zoh_step(rows, model, half, z0, z1, z2, z3, fw + hw, zr, fa + hs)
                mv1 = mw + r * zr if contact else mw
                for j in range(nf):
                    if roles[j] == MIDPOINT:
                        value = 0.0
                        if contact or not through_tire[j]:
                            value = force_value(kinds[j], pars[j], m1, mv1, m2, mv2, zr)
                        memory[j] = value
                        if on_wheel[j]:
                            fw += value
                        else:
                            fa += value
            if keep:
                zs[kept, 0] = z0
                zs[kept, 1] = z1
                zs[kept, 2] = z2
                zs[kept, 3] = z3
                us[kept, 0] = fw
                us[kept, 1] = zr
                us[kept, 2] = fa
                flying[kept] = not contact
                kept += 1
            t0, t1, t2, t3 = zoh_step(rows, model, K, z0, z1, z2, z3, fw, zr, fa)
            if not has_contact or ((fs + c1 * (zr - t0)) > 0.0) == contact:
                z0, z1, z2, z3 = t0, t1, t2, t3
                continue
            # The sign changes within the step: split it at the crossing, finish in the other mode.
            g1 = fs + c1 * (zr - t0)
            k = min(max(int(np.rint(g0 / (g0 - g1) * K)), 1), K - 1)
            a0, a1, a2, a3 = zoh_step(rows, model, k, z0, z1, z2, z3, fw, zr, fa)
            contact = not contact
            memory[:] = 0.0
            a1 = a1 - r * zr if contact else a1 + r * zr
            fw = fw + fs if contact else fw - fs
            model = seg if contact else flight
            z0, z1, z2, z3 = zoh_step(rows, model, K - k, a0, a1, a2, a3, fw, zr, fa)


def law_of(form: CompiledLaw) -> ForceLaw:
    """The compiled law ``form`` = (kind, parameters) as a plain-float function (its formula above,
    called from Python)."""
    kind, p = form[0], np.array(form[1], dtype=float)

    def force(x1: float, v1: float, x2: float, v2: float, zr: float) -> float:
        return float(force_value(kind, p, x1, v1, x2, v2, zr))

    return force


def python_loop(laws: Sequence[ForceLaw]) -> Callable[..., None]:
    """:func:`run` as plain Python, force j the Python law ``laws[j]`` (pass kinds = 0 .. n − 1).

    The same code object with its jitted helpers replaced by their Python originals, so the
    loop exists once; for forces that have no compiled form (a law written in Python only)."""
    scope = {name: getattr(obj, "py_func", obj) for name, obj in run.py_func.__globals__.items()}

    def python_force(kind: int, p: np.ndarray, x1: float, v1: float, x2: float, v2: float, zr: float
                     ) -> float:
        return laws[kind](x1, v1, x2, v2, zr)

    scope["force_value"] = python_force
    return types.FunctionType(run.py_func.__code__, scope, "run_python")
