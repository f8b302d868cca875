"""The effect library: extensions of the constant-coefficient quarter car (contract §1, §5).

Every effect is the linear model of contract §1 plus one physical mechanism with a few parameters
of its own. Each has an ``id`` (contract §5), parameter names, units and bounds, a
``simulate(params, data, theta) -> (N, 2)`` of the extended model in pure simulation (outputs
[x1, x2] at the samples of ``data``, the contract's causality: inputs held per sample), and a cheap
``signature(data, residual, prediction)`` showing the evidence to a reader.

How each extended model is simulated (efficient, and each is checked against an independent
per-sample reference in tests/test_diagnose_method.py):

* coefficient effects (``tire_warmup``, ``speed_damping``): c1(t), k1(t) piecewise constant over
  segments fixed by the data, not by the fitted parameters (warm-up: 0.5 s; speed: a new one when
  formula (1)'s factor moved by 2 %; ≤ 160, ≥ 20 ms), each the exact ZOH recursion
  (:func:`simulate_recursion`), the state carried across segments with positions and velocities
  continuous;
* ``progressive_stiffness``: a generalised force on the wheel computed from the predicted
  trajectory, by fixed-point iteration on the vectorised linear model (≤ 10 iterations, substeps);
* ``tire_liftoff`` and ``damper_friction``: strongly nonlinear (a fixed point does not contract), so
  a per-sample loop of exact ZOH steps (contact and flight matrices; the friction force held per
  step and limited so it cannot reverse the strut's relative velocity within one step);
* ``flat_spot``: an extra road-height input (linear in its amplitude);
* ``sensor_delay``: the exact ZOH state at t_n − τ (the model between samples is known exactly).

Effects that need a signal the data lack (speed, ambient temperature or TPMS) report why in
:meth:`Effect.unavailable`, and the diagnosis skips them with a note.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.signal import lfilter

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.recursion import simulate_recursion
from tire_start_ros.model.state_space import W, state_matrices, zoh_discretize
from tire_start_ros.tire import flat_spot as fs
from tire_start_ros.tire.coefficients import FORMULA_1_SPEED_RANGE
from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.warmup import TireWarmup

G = 9.80665
C_OUT = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
EYE4 = np.eye(4)
MAX_SEGMENTS = 160
FIXED_POINT_ITERATIONS = 10
WARMUP_STEP_S = 0.5
# Formula (1)'s speed exponent at the reference frequency of tire/ (39 Hz): 0.114 ln f − 1.196.
SPEED_EXPONENT = 0.114 * math.log(39.0) - 1.196
REFERENCE_SPEED = 15.0


# --- the linear core -------------------------------------------------------------------------


def _key(p: QuarterCarParams) -> tuple[float, ...]:
    return (p.m1, p.m2, p.c1, p.c2, p.k1, p.k2)


@lru_cache(maxsize=512)
def _discrete(key: tuple[float, ...], dt: float) -> tuple[np.ndarray, np.ndarray]:
    A, B, _ = state_matrices(QuarterCarParams(*key))
    return zoh_discretize(A, B, dt)


def recursion(
    Phi: np.ndarray, Gam: np.ndarray, C: np.ndarray, u: np.ndarray, s0: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """y (N, p) and s[N] of s[n+1] = Phi s[n] + Gam u[n], y[n] = C s[n]: the modal form, one
    first-order complex filter per mode (scipy.signal.lfilter), ~20x faster than the blocked
    recursion at this size; falls back to :func:`simulate_recursion` for a defective Phi."""
    lam, V = np.linalg.eig(Phi)
    if np.linalg.cond(V) > 1e8 or len(u) == 0:
        return simulate_recursion(Phi, Gam, C, u, s0)
    Vi = np.linalg.inv(V)
    g = np.einsum("nk,jk->nj", u, Vi @ Gam)  # (N, ns) complex modal drive (einsum: no BLAS threads)
    n = len(u)
    q = np.empty_like(g)
    for i in range(len(lam)):
        q[:, i] = lfilter([0.0, 1.0], [1.0, -lam[i]], g[:, i])
    if s0 is not None and np.any(s0):
        q0 = Vi @ s0
        q += np.exp(np.arange(n)[:, None] * np.log(lam.astype(complex))[None, :]) * q0[None, :]
    q_end = lam * q[-1] + g[-1]
    return np.real(np.einsum("nj,pj->np", q, C @ V)), np.real(V @ q_end)


def discrete(p: QuarterCarParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of the exact ZOH step (cached)."""
    return _discrete(_key(p), float(dt))


def linear_states(p: QuarterCarParams, dt: float, u: np.ndarray) -> np.ndarray:
    """Internal states z_n = [x1, w, x2, v2] at t_n (N, 4) of the linear model, from rest."""
    Phi, Gam = discrete(p, dt)
    return recursion(Phi, Gam, EYE4, u)[0]


def linear_outputs(p: QuarterCarParams, dt: float, u: np.ndarray) -> np.ndarray:
    Phi, Gam = discrete(p, dt)
    return recursion(Phi, Gam, C_OUT, u)[0]


def wheel_velocity(z: np.ndarray, p: QuarterCarParams, zr: np.ndarray) -> np.ndarray:
    """Physical v1 = w + (k1/m1)·zr with the road height held from t_n."""
    return z[:, W] + p.k1 / p.m1 * zr


def segments(c1: np.ndarray, k1: np.ndarray, min_len: int, max_segments: int = MAX_SEGMENTS) -> list[int]:
    """Segment starts where ln c1 moved by > 0.5 % or ln k1 by > 2 % (coarser until ≤ max_segments)."""
    n = len(c1)
    lc = np.log(np.maximum(c1, 1e-9))
    lk = np.log(np.maximum(k1, 1e-9))
    quantum = 1.0
    while True:
        key = np.round(lc / (0.005 * quantum)) * 1e6 + np.round(lk / (0.02 * quantum))
        changes = np.flatnonzero(np.diff(key)) + 1
        starts = [0]
        for c in changes.tolist():
            if c - starts[-1] >= min_len:
                starts.append(c)
        if len(starts) <= max_segments:
            return starts
        quantum *= 2.0
        if quantum > 1e6:
            return list(range(0, n, max(1, n // max_segments)))


def uniform_segments(n: int, dt: float, length_s: float = 0.5) -> list[int]:
    return list(range(0, n, max(int(round(length_s / dt)), int(math.ceil(n / MAX_SEGMENTS)), 1)))


def piecewise_outputs(
    p: QuarterCarParams,
    dt: float,
    u: np.ndarray,
    c1: np.ndarray,
    k1: np.ndarray,
    starts: list[int] | None = None,
) -> np.ndarray:
    """Outputs with c1(t), k1(t) per sample, held at their mean over segments.

    ``starts``: segment starts; fitting passes boundaries that do not depend on the fitted
    parameters (else the simulation error is a staircase in them and finite differences stall).
    Default: adaptive (:func:`segments`)."""
    n = len(u)
    if starts is None:
        starts = segments(c1, k1, max(1, int(round(0.02 / dt))))
    out = np.empty((n, 2))
    s = np.zeros(4)
    r_prev = None
    for a, b in zip(starts, [*starts[1:], n], strict=True):
        q = p.with_tire(float(max(np.mean(c1[a:b]), 1.0)), float(max(np.mean(k1[a:b]), 0.0)))
        r = q.k1 / q.m1
        if r_prev is not None:  # v1 = w + r·zr continuous across the change of k1
            s[W] += (r_prev - r) * u[a - 1, 1]
        Phi, Gam = discrete(q, dt)
        out[a:b], s = recursion(Phi, Gam, C_OUT, u[a:b], s)
        r_prev = r
    return out


def tire_force(p: QuarterCarParams, z: np.ndarray, zr: np.ndarray) -> np.ndarray:
    """Dynamic tire force on the wheel, c1(zr − x1) + k1(0 − v1) (road-velocity impulses aside)."""
    return p.c1 * (zr - z[:, 0]) - p.k1 * wheel_velocity(z, p, zr)


def strut_force(p: QuarterCarParams, z: np.ndarray, zr: np.ndarray) -> np.ndarray:
    """Spring + damper force on the body, c2(x1 − x2) + k2(v1 − v2)."""
    return p.c2 * (z[:, 0] - z[:, 2]) + p.k2 * (wheel_velocity(z, p, zr) - z[:, 3])


# --- warm-up trajectory shared by tire_warmup and flat_spot --------------------------------------


def _vector_law(law: Any, temperature: np.ndarray, pressure: np.ndarray) -> np.ndarray:
    return law.pressure_gain * pressure + law.rubber_at_reference * np.exp(
        -law.rubber_temperature_coefficient * (temperature - law.reference_temperature)
    )


def warmup_trajectory(data: Dataset, heat_capacity_factor: float = 1.0) -> dict[str, np.ndarray]:
    """Tire temperature T, pressure p, relative c1/k1 deviations and the rise above the start.

    Measured TPMS (``tire_temperature_c`` and ``tire_pressure_pa``) when present; else the warm-up
    model of tire/ (defaults, heat capacity × ``heat_capacity_factor``), cold-soaked 10 h at the
    first ambient reading (assumption: the record starts with a parked, soaked car), driven by the
    recorded ambient and speed in 0.5 s steps.
    """
    wp = WarmupParams.from_values()
    if data.tire_temperature_c is not None and data.tire_pressure_pa is not None:
        temperature = np.asarray(data.tire_temperature_c, float)
        pressure = np.asarray(data.tire_pressure_pa, float)
    else:
        if data.ambient_c is None or data.speed is None:
            raise ValueError("the warm-up model needs ambient temperature and speed")
        wp = wp.replace(tire_heat_capacity=wp.tire_heat_capacity * heat_capacity_factor)
        amb = np.clip(np.asarray(data.ambient_c, float), -60.0, 60.0)
        spd = np.clip(np.asarray(data.speed, float), 0.0, 100.0)
        step = max(1, int(round(WARMUP_STEP_S / data.dt)))
        warm = TireWarmup.cold_start(float(amb[0]), 10.0, wp)
        n = data.n
        idx = np.arange(0, n, step)
        tt = np.empty(len(idx) + 1)
        pp = np.empty(len(idx) + 1)
        st = warm.state
        tt[0], pp[0] = st.temperature_c, st.pressure_pa
        for j, a in enumerate(idx):
            b = min(n, a + step)
            st = warm.step(float(np.mean(amb[a:b])), float(np.mean(spd[a:b])), float((b - a) * data.dt))
            tt[j + 1], pp[j + 1] = st.temperature_c, st.pressure_pa
        grid = np.append(idx, n).astype(float)
        k = np.arange(n, dtype=float)
        temperature = np.interp(k, grid, tt)
        pressure = np.interp(k, grid, pp)
    warm = TireWarmup(wp)
    c1 = _vector_law(warm._stiffness_law, temperature, pressure)
    k1 = _vector_law(warm._damping_law, temperature, pressure)
    rise = np.maximum.accumulate(temperature - temperature[0])
    return {
        "temperature": temperature,
        "pressure": pressure,
        "dc1": c1 / wp.normal_tire_stiffness - 1.0,
        "dk1": k1 / wp.normal_tire_damping - 1.0,
        "rise": rise,
    }


def flat_spot_profile(
    data: Dataset, rise: np.ndarray, amplitude: float, recovery_rise: float, oversample: int = 8
) -> np.ndarray:
    """Road-height dip (m) per sample, averaged over ``oversample`` points inside each sample.

    (F1)/(F2) of tire/flat_spot.py: phase from the speed integral (0 at the first sample: the car
    was parked on the flat spot), 265/70R16 rolling radius, 0.18 m flat length.
    """
    if data.speed is None:
        raise ValueError("the flat spot needs vehicle speed")
    wp = WarmupParams.from_values()
    radius = fs.rolling_radius(wp.tire_size, wp.rolling_circumference_factor)
    half = wp.flat_spot_length / (2.0 * radius)
    dphi = np.clip(np.asarray(data.speed, float), 0.0, 100.0) * data.dt / radius
    phi0 = np.concatenate([[0.0], np.cumsum(dphi)[:-1]])
    frac = (np.arange(oversample) + 0.5) / oversample
    phi = phi0[:, None] + dphi[:, None] * frac[None, :]
    psi = np.remainder(phi + np.pi, 2.0 * np.pi) - np.pi
    dip = np.where(np.abs(psi) < half, 0.5 * (1.0 + np.cos(np.pi * psi / half)), 0.0).mean(axis=1)
    fade = np.clip(1.0 - rise / max(recovery_rise, 1e-9), 0.0, 1.0)
    return -amplitude * fade * dip


def wheel_revolution_hz(speed: np.ndarray) -> np.ndarray:
    wp = WarmupParams.from_values()
    radius = fs.rolling_radius(wp.tire_size, wp.rolling_circumference_factor)
    return np.asarray(speed, float) / (2.0 * math.pi * radius)


# --- per-sample loops (nonlinear effects) ------------------------------------------------------


def _rows(M: np.ndarray) -> list[tuple[float, ...]]:
    return [tuple(float(v) for v in row) for row in M]


def _step(P: list, Gm: list, z: tuple, f: float, zr: float, fa: float) -> tuple[float, float, float, float]:
    z0, z1, z2, z3 = z
    return tuple(
        P[i][0] * z0
        + P[i][1] * z1
        + P[i][2] * z2
        + P[i][3] * z3
        + Gm[i][0] * f
        + Gm[i][1] * zr
        + Gm[i][2] * fa
        for i in range(4)
    )  # type: ignore[return-value]


LIFTOFF_FRACTIONS = 8


def liftoff_outputs(p: QuarterCarParams, dt: float, u: np.ndarray, static_load: float) -> np.ndarray:
    """Contact force F_s + c1(zr − x1) cannot pull: the wheel flies (no tire) while it is ≤ 0.

    Exact ZOH steps of the contact model (internal w = v1 − (k1/m1) zr) and of the flight model
    (no tire spring or damper, w = v1; the dynamic tire force is then −F_s, as displacements are from
    static equilibrium). When the contact force changes sign within a step, the step is split at the
    (linearly interpolated) crossing, rounded to 1/8 of the step, and finished in the other mode.
    """
    flight = QuarterCarParams(p.m1, p.m2, 1e-9, p.c2, 0.0, p.k2)
    K = LIFTOFF_FRACTIONS
    mats = {}
    for mode, q in ((True, p), (False, flight)):
        mats[mode] = [tuple(_rows(M) for M in discrete(q, dt * k / K)) for k in range(K + 1)]
    r = p.k1 / p.m1
    c1, fs_ = p.c1, float(static_load)
    out = np.empty((len(u), 2))
    z = (0.0, 0.0, 0.0, 0.0)
    contact = True
    F, ZR, FA = (u[:, j].tolist() for j in range(3))

    def convert(z: tuple, now: bool, zr: float) -> tuple:
        return (z[0], z[1] - r * zr if now else z[1] + r * zr, z[2], z[3])  # v1 continuous

    for n in range(len(u)):
        out[n, 0] = z[0]
        out[n, 1] = z[2]
        zr, fa = ZR[n], FA[n]
        g0 = fs_ + c1 * (zr - z[0])
        if (g0 > 0.0) != contact:
            contact = g0 > 0.0
            z = convert(z, contact, zr)
        P, Gm = mats[contact][K]
        f = F[n] if contact else F[n] - fs_
        trial = _step(P, Gm, z, f, zr, fa)
        g1 = fs_ + c1 * (zr - trial[0])
        if (g1 > 0.0) == contact:
            z = trial
            continue
        k = min(max(int(round(g0 / (g0 - g1) * K)), 1), K - 1)
        P, Gm = mats[contact][k]
        mid = _step(P, Gm, z, f, zr, fa)
        contact = not contact
        mid = convert(mid, contact, zr)
        P, Gm = mats[contact][K - k]
        f = F[n] if contact else F[n] - fs_
        z = _step(P, Gm, mid, f, zr, fa)
    return out


def friction_outputs(
    p: QuarterCarParams, dt: float, u: np.ndarray, friction_force: float, smoothing_velocity: float
) -> np.ndarray:
    """Coulomb friction Ff·tanh((v1 − v2)/v0) in the strut (on the actuator channel), held per step.

    The force is limited to μ|v1 − v2|/dt (μ the reduced mass) so it cannot reverse the relative
    velocity within one step (stick), which keeps the explicit step stable at any dt.
    """
    P, Gm = (_rows(M) for M in discrete(p, dt))
    r = p.k1 / p.m1
    mu = p.m1 * p.m2 / (p.m1 + p.m2)
    ff, v0 = float(friction_force), max(float(smoothing_velocity), 1e-9)
    out = np.empty((len(u), 2))
    z0 = z1 = z2 = z3 = 0.0
    F, ZR, FA = (u[:, j].tolist() for j in range(3))
    for n in range(len(u)):
        out[n, 0] = z0
        out[n, 1] = z2
        zr = ZR[n]
        vrel = z1 + r * zr - z3
        fr = ff * math.tanh(vrel / v0)
        lim = mu * abs(vrel) / dt
        if fr > lim:
            fr = lim
        elif fr < -lim:
            fr = -lim
        f, fa = F[n], FA[n] + fr
        z0, z1, z2, z3 = (  # _step() inlined: this loop runs per sample in every fit iteration
            P[i][0] * z0
            + P[i][1] * z1
            + P[i][2] * z2
            + P[i][3] * z3
            + Gm[i][0] * f
            + Gm[i][1] * zr
            + Gm[i][2] * fa
            for i in range(4)
        )
    return out


# --- the effects -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Param:
    name: str
    unit: str
    lower: float
    upper: float
    log: bool = False


def _binned(x: np.ndarray, y: np.ndarray, bins: int = 12, stat: str = "mean") -> tuple[list, list]:
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < bins * 5:
        return [], []
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    xs, ys = [], []
    for b in range(len(edges) - 1):
        m = idx == b
        if m.sum() < 3:
            continue
        xs.append(float(np.mean(x[m])))
        ys.append(float(np.sqrt(np.mean(y[m] ** 2)) if stat == "rms" else np.mean(y[m])))
    return xs, ys


def _first(residual: np.ndarray) -> np.ndarray:
    """The wheel residual when present, else the body residual (columns may be NaN)."""
    r = np.asarray(residual, float)
    return r[:, 0] if np.isfinite(r[:, 0]).any() else r[:, 1]


class Effect:
    """Base class. Subclasses set ``id``, ``params`` and implement ``simulate``/``signature``."""

    id = "none"
    summary = ""
    params: tuple[Param, ...] = ()

    def unavailable(self, data: Dataset) -> str | None:
        """Why the effect cannot be tested on this data (None: it can)."""
        return None

    def parameters(self, data: Dataset) -> tuple[Param, ...]:
        return self.params

    def prepare(self, data: Dataset, params: QuarterCarParams) -> dict[str, Any]:
        """Data-dependent constants computed once (scales for bounds, trajectories)."""
        return {}

    def bounds(self, ctx: dict[str, Any], data: Dataset) -> list[tuple[float, float]]:
        return [(q.lower, q.upper) for q in self.parameters(data)]

    def starts(self, ctx: dict[str, Any], data: Dataset) -> list[np.ndarray]:
        """Starting points of the fit (a small grid; the best on the fit data is refined)."""
        raise NotImplementedError

    def simulate(
        self, params: QuarterCarParams, data: Dataset, theta: np.ndarray, ctx: dict[str, Any] | None = None
    ) -> np.ndarray:
        raise NotImplementedError

    def signature(
        self,
        data: Dataset,
        residual: np.ndarray,
        prediction: np.ndarray,
        params: QuarterCarParams | None = None,
        theta: np.ndarray | None = None,
    ) -> dict:
        raise NotImplementedError

    def record_signature(
        self, record: Dataset, params: QuarterCarParams, theta: np.ndarray, fit: Dataset | None = None
    ) -> dict | None:
        """Evidence over a whole record, for effects whose evidence the held-out part alone hides
        (None: :meth:`signature` on the held-out part is shown). ``fit``: the data the candidate
        was fitted on, where its parameters are defined relative to them."""
        return None


class TireWarmupEffect(Effect):
    """``tire_warmup``: c1 and k1 follow the tire's temperature and pressure (tire/coefficients.py).

    c1(t) = c1·(1 + s·(Δc(T, p) − mean Δc)), k1(t) likewise, Δ = the law (C1) of tire/ relative
    to its normal state (1.5e6 N/m, 10 N·s/m at +20 °C, 0.24 MPa), the mean over the fit data (so c1,
    k1 stay the mean levels). T(t), p(t) are the measured TPMS
    when present; else the warm-up model of tire/ (thermal.py, pressure.py) from a 10-hour cold
    soak at the first ambient reading, with its heat capacity scaled by a fitted factor h (a real
    tire warms faster or slower than the calibrated one: assumption that the *shape* of the
    first-order warm-up holds). Parameters: s (dimensionless, 1 = the laws of tire/ exactly),
    h (dimensionless, log-scaled, only without TPMS).
    """

    id = "tire_warmup"
    summary = "c1 and k1 follow the tire temperature/pressure"
    params = (Param("scale", "", -3.0, 8.0), Param("heat_capacity_factor", "", 0.005, 20.0, log=True))

    def measured(self, data: Dataset) -> bool:
        return data.tire_temperature_c is not None and data.tire_pressure_pa is not None

    def unavailable(self, data: Dataset) -> str | None:
        if self.measured(data) or (data.ambient_c is not None and data.speed is not None):
            return None
        return (
            "tire_warmup skipped: needs measured/tire_temperature and tire_pressure, "
            "or ambient/temperature and vehicle/speed"
        )

    def parameters(self, data: Dataset) -> tuple[Param, ...]:
        return self.params[:1] if self.measured(data) else self.params

    def prepare(self, data: Dataset, params: QuarterCarParams) -> dict[str, Any]:
        return {"cache": {}, "fit": data}

    def _trajectory(self, data: Dataset, h: float, ctx: dict[str, Any] | None) -> dict[str, np.ndarray]:
        cache = ctx.setdefault("cache", {}) if ctx is not None else {}
        key = (id(data), float(h))  # exact: a rounded key would break the finite-difference Jacobian
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            cache[key] = warmup_trajectory(data, h)
        return cache[key]

    def starts(self, ctx: dict[str, Any], data: Dataset) -> list[np.ndarray]:
        if self.measured(data):
            return [np.array([s]) for s in (0.0, 0.5, 1.0, 2.0)]
        return [np.array([0.0, 1.0])] + [
            np.array([s, h]) for s in (0.5, 1.0, 2.0) for h in (0.01, 0.03, 0.1, 0.3, 1.0, 3.0)
        ]

    def simulate(self, params, data, theta, ctx=None):
        h = 1.0 if self.measured(data) else float(theta[1])
        tr = self._trajectory(data, h, ctx)
        ref = self._trajectory(ctx["fit"], h, ctx) if ctx is not None and "fit" in ctx else tr
        s = float(theta[0])
        # Relative to the mean over the fit data, so the constants keep their meaning (mean level).
        c1 = params.c1 * np.maximum(1.0 + s * (tr["dc1"] - np.mean(ref["dc1"])), 0.05)
        k1 = params.k1 * np.maximum(1.0 + s * (tr["dk1"] - np.mean(ref["dk1"])), 0.0)
        return piecewise_outputs(params, data.dt, data.inputs, c1, k1, uniform_segments(data.n, data.dt))

    def record_signature(self, record, params, theta, fit=None):
        """Tire stiffness estimated window by window against tire temperature, with the fitted law.

        The warm-up changes c1 most early in a drive, before the held-out part, so this uses the
        whole record: the points are c1 estimated per window with the other constants fixed
        (:func:`windowed_tire_stiffness`), the line the candidate's c1(T), the dashed line the
        constant c1 of the seed's model."""
        h = 1.0 if self.measured(record) else float(theta[1])
        try:
            tr = warmup_trajectory(record, h)
        except ValueError:
            return None
        ref = tr if fit is None else warmup_trajectory(fit, h)  # simulate()'s reference: the fit data
        starts, est = windowed_tire_stiffness(record, params)
        ends = list(starts[1:]) + [record.n]
        s = float(theta[0])
        c1_model = params.c1 * np.maximum(1.0 + s * (tr["dc1"] - np.mean(ref["dc1"])), 0.05)
        x = [float(np.mean(tr["temperature"][a:b])) for a, b in zip(starts, ends, strict=True)]
        model = [float(np.mean(c1_model[a:b])) for a, b in zip(starts, ends, strict=True)]
        span = max(x) - min(x)
        return {
            "title": "Tire stiffness c1 per window against tire temperature",
            "xlabel": "tire temperature (°C)",
            "ylabel": "c1 (N/m)",
            "x": x,
            "y": [float(v) for v in est],
            "y_model": model,
            "y_reference": [float(params.c1)] * len(x),
            "note": f"c1 estimated in {len(x)} windows of the whole record (points; other constants fixed) "
            f"over {span:.1f} K of tire temperature, against the fitted law (line) and the constant c1 "
            "of the seed's model (dashed); temperature "
            + ("measured (TPMS)" if self.measured(record) else "from the warm-up model with the fitted "
               f"heat-capacity factor {h:.3g}"),
        }

    def signature(self, data, residual, prediction, params=None, theta=None):
        h = 1.0 if (theta is None or self.measured(data)) else float(theta[1])
        try:
            temp = warmup_trajectory(data, h)["temperature"]
        except ValueError:
            return {}
        e = _first(residual)
        win = max(10, int(round(2.0 / data.dt)))
        nw = len(e) // win
        x = [float(np.mean(temp[i * win : (i + 1) * win])) for i in range(nw)]
        y = [float(np.sqrt(np.nanmean(e[i * win : (i + 1) * win] ** 2))) for i in range(nw)]
        return {
            "title": "Residual envelope against tire temperature",
            "xlabel": "tire temperature (°C)",
            "ylabel": "RMS residual per 2 s window (m)",
            "x": x,
            "y": y,
            "note": "A residual that shrinks (or grows) as the tire warms points at c1/k1 following "
            "the temperature: "
            + ("measured TPMS" if self.measured(data) else "temperature from the warm-up model"),
        }


def windowed_tire_stiffness(
    record: Dataset, params: QuarterCarParams, windows: int = 12
) -> tuple[np.ndarray, np.ndarray]:
    """c1 estimated window by window from the record, the other constants held at ``params``.

    Linearised about the constant-coefficient model: in each window Δc1 = Σ J·r / Σ J² over the
    measured outputs (each scaled by its RMS), with r the measured minus the simulated output and
    J = ∂y/∂c1 (one extra simulation), both with the window's mean removed so offsets drop out.
    The wheel-hop transient that carries a change across a window boundary lasts ~25 ms: far
    shorter than a window. Returns (window starts, c1 estimates in N/m).
    """
    u = record.inputs
    y0 = linear_outputs(params, record.dt, u)
    rel = 1e-3
    y1 = linear_outputs(params.with_tire(params.c1 * (1 + rel), params.k1), record.dt, u)
    jac = (y1 - y0) / (params.c1 * rel)
    cols = {"x1": 0, "x2": 1}
    meas = {k: np.asarray(v, float) for k, v in record.outputs.items() if k in cols}
    edges = np.linspace(0, record.n, windows + 1).astype(int)
    est = np.full(windows, np.nan)
    for w in range(windows):
        a, b = edges[w], edges[w + 1]
        num = den = 0.0
        for k, m in meas.items():
            j = jac[a:b, cols[k]] - np.mean(jac[a:b, cols[k]])
            r = m[a:b] - y0[a:b, cols[k]]
            r = r - np.nanmean(r)
            scale = max(float(np.nanstd(m)), 1e-300) ** 2
            ok = np.isfinite(r)
            num += float(np.sum(j[ok] * r[ok])) / scale
            den += float(np.sum(j[ok] ** 2)) / scale
        if den > 0:
            est[w] = params.c1 + num / den
    return edges[:-1], est


class SpeedDampingEffect(Effect):
    """``speed_damping``: k1 depends on speed with the shape of the seed's formula (1).

    k1(V) = k1·(V/15 m/s)^(a·e) / (mean over the fit data of the same factor), e = 0.114·ln(39 Hz)
    − 1.196 = −0.778 (formula (1) at the reference
    frequency of tire/coefficients.py), V clipped to formula (1)'s 1..25 m/s. Parameter: a
    (dimensionless exponent scale, 1 = formula (1)'s shape, 0 = no speed dependence). The level k1 is
    refitted with the constants.
    """

    id = "speed_damping"
    summary = "k1 depends on speed (formula (1))"
    params = (Param("exponent_scale", "", -3.0, 3.0),)

    def unavailable(self, data):
        return None if data.speed is not None else "speed_damping skipped: the data have no vehicle/speed"

    def prepare(self, data, params):
        return {"fit": data}

    def starts(self, ctx, data):
        return [np.array([a]) for a in (0.0, -0.5, 0.5, 1.0, 2.0)]

    def factor(self, data: Dataset, a: float) -> np.ndarray:
        v = np.clip(np.asarray(data.speed, float), *FORMULA_1_SPEED_RANGE)
        return (v / REFERENCE_SPEED) ** (a * SPEED_EXPONENT)

    def simulate(self, params, data, theta, ctx=None):
        a = float(theta[0])
        ref = ctx["fit"] if ctx is not None and "fit" in ctx else data
        # Normalised by the mean factor over the fit data, so k1 keeps its meaning (mean level).
        k1 = params.k1 * self.factor(data, a) / float(np.mean(self.factor(ref, a)))
        ones = np.ones(data.n)
        starts = segments(ones, self.factor(data, 1.0), max(1, int(round(0.02 / data.dt))))  # from data only
        return piecewise_outputs(params, data.dt, data.inputs, params.c1 * ones, k1, starts)

    def signature(self, data, residual, prediction, params=None, theta=None):
        x, y = _binned(np.asarray(data.speed, float), _first(residual), 10, "rms")
        return {
            "title": "Residual against speed",
            "xlabel": "speed (m/s)",
            "ylabel": "RMS residual (m)",
            "x": x,
            "y": y,
            "note": "A residual level that changes with speed points at a speed-dependent tire damping",
        }


class ProgressiveStiffnessEffect(Effect):
    """``progressive_stiffness``: the tire force grows faster than linearly with compression.

    F_tire = c1·q·(1 + b2·q/q_s + b3·q²/q_s²), q = zr − x1 the compression beyond static, q_s =
    (m1 + m2)·g/c1 the static compression of a linear tire. A power-law tire F ∝ Q^n has
    b2 = (n − 1)/2 (n ≈ 1.3–1.5 for pneumatic tires; assumption). Parameters b2, b3 (dimensionless).
    Fixed-point iteration on the linear model.
    """

    id = "progressive_stiffness"
    summary = "tire force grows faster than linearly with deflection"
    params = (Param("quadratic", "", -0.8, 0.8), Param("cubic", "", -0.5, 0.5))

    def starts(self, ctx, data):
        return [np.array([b, 0.0]) for b in (0.0, -0.2, 0.2, 0.5)]

    def simulate(self, params, data, theta, ctx=None):
        # Substeps (ω·h ≤ 0.5 at the wheel hop), the force held over a substep is the mean of its values
        # at both ends (second order), then a fixed point.
        wmax = math.sqrt((params.c1 + params.c2) / params.m1)
        sub = max(1, int(math.ceil(wmax * data.dt / 0.5)))
        u = np.repeat(data.inputs, sub, axis=0)
        h = data.dt / sub
        zr = u[:, 1]
        qs = (params.m1 + params.m2) * G / params.c1
        b2, b3 = float(theta[0]), float(theta[1])
        z = linear_states(params, h, u)
        for _ in range(FIXED_POINT_ITERATIONS):
            q0 = np.clip((zr - z[:, 0]) / qs, -2.0, 2.0)  # start of each substep
            q1 = np.clip((zr - np.append(z[1:, 0], z[-1, 0])) / qs, -2.0, 2.0)  # its end, same road
            uu = u.copy()
            uu[:, 0] += 0.5 * params.c1 * qs * (b2 * (q0**2 + q1**2) + b3 * (q0**3 + q1**3))
            z_new = linear_states(params, h, uu)
            change = float(np.max(np.abs(z_new[:, 0] - z[:, 0])))
            z = z_new
            if change <= 1e-5 * (float(np.max(np.abs(z[:, 0]))) + 1e-12):
                break
        if not change <= 1e-2 * (float(np.max(np.abs(z[:, 0]))) + 1e-12):
            raise ValueError("progressive_stiffness: fixed point did not converge (too strong)")
        return z[::sub][:, [0, 2]]

    def signature(self, data, residual, prediction, params=None, theta=None):
        q = (data.road_height - prediction[:, 0]) * 1e3
        x, y = _binned(q, _first(residual), 12, "mean")
        return {
            "title": "Wheel residual against tire compression",
            "xlabel": "predicted tire compression (mm)",
            "ylabel": "mean residual (m)",
            "x": x,
            "y": y,
            "note": "A parabola (residual ∝ deflection²) points at a progressive tire spring",
        }


class TireLiftoffEffect(Effect):
    """``tire_liftoff``: the contact force cannot pull; the wheel leaves the road.

    Total contact force F_s + c1·(zr − x1) ≥ 0, F_s the static wheel load (N, fitted: the
    measurement frame's static load is not known to the diagnosis). While it would be negative the
    wheel flies without tire spring and damper. Parameter: F_s (N, log-scaled, bounds 0.3–30 × the RMS
    dynamic tire force of the recalibrated model; at the upper end it never lifts off).
    """

    id = "tire_liftoff"
    summary = "the tire leaves the road: contact force cannot pull"
    params = (Param("static_load", "N", 1.0, 1e7, log=True),)

    def prepare(self, data, params):
        z = linear_states(params, data.dt, data.inputs)
        return {"sigma": float(np.std(tire_force(params, z, data.road_height))) or 1.0}

    def bounds(self, ctx, data):
        return [(0.3 * ctx["sigma"], 30.0 * ctx["sigma"])]

    def starts(self, ctx, data):
        return [np.array([k * ctx["sigma"]]) for k in (29.0, 1.0, 1.5, 2.2, 3.2)]

    def simulate(self, params, data, theta, ctx=None):
        return liftoff_outputs(params, data.dt, data.inputs, float(theta[0]))

    def signature(self, data, residual, prediction, params=None, theta=None):
        if params is None:
            return {}
        z = linear_states(params, data.dt, data.inputs)
        load = float(theta[0]) if theta is not None else 0.0
        contact = (load + tire_force(params, z, data.road_height)) / 1e3
        x, y = _binned(contact, _first(residual), 12, "rms")
        return {
            "title": "Residual against predicted contact force",
            "xlabel": "linear model's contact force (kN)",
            "ylabel": "RMS residual (m)",
            "x": x,
            "y": y,
            "note": f"Residuals growing where the linear model's contact force (static load {load:.0f} N "
            "+ dynamic) goes below 0 point at the tire leaving the road",
        }


class FlatSpotEffect(Effect):
    """``flat_spot``: once-per-revolution road dip of a tire flattened while parked (tire/flat_spot.py).

    Extra road height (F1) with amplitude A·max(0, 1 − ΔT/ΔT_rec) (F2): phase from the speed
    integral (0 at the record's start: parked on it; assumption), rolling radius of 265/70R16,
    0.18 m flat, ΔT the tire's rise from the measured TPMS or the warm-up model of tire/ (defaults).
    Parameters: A (m), ΔT_rec (K, log-scaled).
    """

    id = "flat_spot"
    summary = "once-per-revolution disturbance fading as the tire warms"
    params = (Param("amplitude", "m", 0.0, 5e-3), Param("recovery_rise", "K", 0.5, 500.0, log=True))

    def unavailable(self, data):
        return None if data.speed is not None else "flat_spot skipped: the data have no vehicle/speed"

    def prepare(self, data, params):
        try:
            rise = warmup_trajectory(data)["rise"]
        except ValueError:
            rise = np.zeros(data.n)  # no ambient: no fade (assumption, stated in the note)
        return {"rise": rise}

    def starts(self, ctx, data):
        return [np.array([0.0, 10.0])] + [
            np.array([a, r]) for a in (2e-4, 5e-4, 1.5e-3) for r in (3.0, 10.0, 100.0)
        ]

    def simulate(self, params, data, theta, ctx=None):
        rise = (
            ctx["rise"]
            if ctx is not None and len(ctx["rise"]) == data.n
            else self.prepare(data, params)["rise"]
        )
        u = data.inputs.copy()
        u[:, 1] += flat_spot_profile(data, rise, float(theta[0]), float(theta[1]))
        return linear_outputs(params, data.dt, u)

    def signature(self, data, residual, prediction, params=None, theta=None):
        from scipy.signal import welch

        e = _first(residual)
        e = np.where(np.isfinite(e), e, 0.0)
        nper = int(min(len(e), max(64, 2 ** int(math.log2(max(8.0 / data.dt, 64))))))
        f, pxx = welch(e, fs=1.0 / data.dt, nperseg=nper)
        moving = np.asarray(data.speed) > 1.0
        rev = float(np.median(wheel_revolution_hz(np.asarray(data.speed)[moving]))) if moving.any() else 0.0
        keep = f <= min(60.0, f[-1])
        return {
            "title": "Residual spectrum",
            "xlabel": "frequency (Hz)",
            "ylabel": "PSD (m²/Hz)",
            "x": f[keep].tolist(),
            "y": pxx[keep].tolist(),
            "note": f"Peaks at the wheel revolution frequency (median {rev:.2f} Hz while moving) and its "
            "harmonics point at a once-per-revolution flat spot",
        }


class SensorDelayEffect(Effect):
    """``sensor_delay``: the measurements lag the inputs by τ (s).

    y(t_n) = x(t_n − τ), exact for held inputs: x(t_{n−m−1} + (dt − f)) = C(Φ(dt−f) z_{n−m−1} +
    Γ(dt−f) u_{n−m−1}) with τ = m·dt + f. Parameter τ (s, 0 .. min(0.1 s, 20 samples)).
    """

    id = "sensor_delay"
    summary = "the measurements lag the inputs"
    params = (Param("delay", "s", 0.0, 0.1),)

    def bounds(self, ctx, data):
        return [(0.0, min(0.1, 20 * data.dt))]

    def starts(self, ctx, data):
        return [np.array([k * data.dt]) for k in (0.0, 0.3, 0.7, 1.5, 3.0)]

    def simulate(self, params, data, theta, ctx=None):
        u = data.inputs
        dt = data.dt
        tau = max(float(theta[0]), 0.0)
        m = int(math.floor(tau / dt))
        f = tau - m * dt
        z = linear_states(params, dt, u)
        A, B, _ = state_matrices(params)
        Phi, Gam = zoh_discretize(A, B, dt - f) if f > 1e-12 * dt else (None, None)
        n = len(u)
        out = np.zeros((n, 2))
        if Phi is None:  # integer delay
            if m < n:
                out[m:] = z[: n - m][:, [0, 2]]
            return out
        src = np.arange(n) - m - 1
        ok = src >= 0
        zz = np.einsum("nj,ij->ni", z[src[ok]], Phi) + np.einsum("nj,ij->ni", u[src[ok]], Gam)
        out[ok] = zz[:, [0, 2]]
        return out

    def signature(self, data, residual, prediction, params=None, theta=None):
        # Correlation of the measurement with the model's output shifted by a lag: peak at the delay.
        y = data.x1 if data.x1 is not None else data.x2
        yh = prediction[:, 0] if data.x1 is not None else prediction[:, 1]
        if params is not None:
            yh = linear_outputs(params, data.dt, data.inputs)[:, 0 if data.x1 is not None else 1]
        y = np.asarray(y) - np.mean(y)
        yh = yh - np.mean(yh)
        d = np.diff(y)
        dh = np.diff(yh)  # differences: the fast wheel dynamics dominate, so the peak is sharp
        lags = np.arange(-10, 21)
        vals = []
        for k in lags:
            a = d[k:] if k >= 0 else d[:k]
            b = dh[: len(dh) - k] if k >= 0 else dh[-k:]
            den = math.sqrt(float(a @ a) * float(b @ b)) or 1.0
            vals.append(float(a @ b) / den)
        return {
            "title": "Measured against simulated output, shifted",
            "xlabel": "lag (ms)",
            "ylabel": "correlation of sample differences",
            "x": (lags * data.dt * 1e3).tolist(),
            "y": vals,
            "note": "A peak at a positive lag means the measurement lags the model by that time",
        }


class DamperFrictionEffect(Effect):
    """``damper_friction``: dry (Coulomb) friction Ff·sign(v1 − v2) in the strut.

    Smoothed as Ff·tanh((v1 − v2)/v0), v0 = 5 % of the RMS strut velocity of the recalibrated model
    (fixed; assumption), limited per step so it cannot reverse the relative velocity (stick).
    Parameter Ff (N, 0 .. 5 × the RMS strut force).
    """

    id = "damper_friction"
    summary = "dry friction in the strut"
    params = (Param("friction_force", "N", 0.0, 1e6),)

    def prepare(self, data, params):
        z = linear_states(params, data.dt, data.inputs)
        vrel = wheel_velocity(z, params, data.road_height) - z[:, 3]
        return {
            "v0": 0.05 * float(np.std(vrel)) or 1e-3,
            "sigma": float(np.std(strut_force(params, z, data.road_height))) or 1.0,
        }

    def bounds(self, ctx, data):
        return [(0.0, 5.0 * ctx["sigma"])]

    def starts(self, ctx, data):
        return [np.array([k * ctx["sigma"]]) for k in (0.0, 0.03, 0.1, 0.3)]

    def simulate(self, params, data, theta, ctx=None):
        v0 = ctx["v0"] if ctx is not None else self.prepare(data, params)["v0"]
        return friction_outputs(params, data.dt, data.inputs, float(theta[0]), v0)

    def signature(self, data, residual, prediction, params=None, theta=None):
        if params is None:
            return {}
        z = linear_states(params, data.dt, data.inputs)
        vrel = wheel_velocity(z, params, data.road_height) - z[:, 3]
        e = np.asarray(residual, float)
        col = 1 if np.isfinite(e[:, 1]).any() else 0
        x, y = _binned(vrel, e[:, col], 14, "mean")
        return {
            "title": "Residual against strut velocity",
            "xlabel": "strut relative velocity v1 − v2 (m/s)",
            "ylabel": f"mean {'body' if col == 1 else 'wheel'} residual (m)",
            "x": x,
            "y": y,
            "note": "A step of the residual where the strut velocity changes sign points at dry friction",
        }


EFFECTS: tuple[Effect, ...] = (
    TireWarmupEffect(),
    SpeedDampingEffect(),
    ProgressiveStiffnessEffect(),
    TireLiftoffEffect(),
    FlatSpotEffect(),
    SensorDelayEffect(),
    DamperFrictionEffect(),
)
EFFECT_IDS: tuple[str, ...] = tuple(e.id for e in EFFECTS)
ALL_CAUSES: tuple[str, ...] = ("none", "parameter_mismatch", *EFFECT_IDS)


def get_effect(effect_id: str) -> Effect:
    for e in EFFECTS:
        if e.id == effect_id:
            return e
    raise KeyError(f"unknown effect {effect_id!r} (choose from {', '.join(EFFECT_IDS)})")
