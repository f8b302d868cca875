"""Effects on the tire coefficients: c1(t), k1(t) of the linear model follow the tire.

* ``tire_warmup``: c1, k1 follow the tire's temperature and pressure, the laws (C1) of
  tire/coefficients.py;
* ``speed_damping``: k1 follows the speed with the shape of the seed's formula (1) (C2).

Both return a :class:`~tire_start_ros.model.terms.Coefficients` term: factors per sample, held
over segments fixed by the data, not by the fitted parameters (warm-up: 0.5 s, or the node's
update instants; speed: a new one when formula (1)'s factor moved by 2 %; ≤ 160, ≥ 20 ms).
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.effects import signatures as sg
from tire_start_ros.analysis.effects.base import Effect, Param
from tire_start_ros.analysis.effects.tire_track import (
    measured_tire,
    node_trajectory,
    warmup_settings,
    warmup_trajectory,
)
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.terms import Coefficients, Terms
from tire_start_ros.tire.coefficients import FORMULA_1_SPEED_RANGE, formula_1_speed_exponent
from tire_start_ros.tire.warmup import TireWarmup

MAX_SEGMENTS = 160
# tire_warmup's scale never beyond this either way (TireWarmupEffect: the law's shape then says nothing).
SCALE_LIMIT = 10.0
MIN_SEGMENT_S = 0.02
# Formula (1)'s speed exponent at tire/'s default reference frequency (39 Hz): 0.114 ln f − 1.196.
SPEED_EXPONENT = formula_1_speed_exponent(39.0)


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


def pneumatic_scale(trajectory: dict[str, np.ndarray]) -> float:
    """The warm-up scale s closest (least squares) to an all-pneumatic tire over a trajectory.

    That tire's c1 ∝ gauge pressure: c1(t)/c̄1 − 1 = p(t)/p̄ − 1. Projected onto the law's net
    change dc1(t) (both about their means); 0 when the trajectory has no change."""
    d = trajectory["dc1"] - np.mean(trajectory["dc1"])
    p = np.asarray(trajectory["pressure"], float)
    mean_p = float(np.mean(p))
    dd = float(np.dot(d, d))
    if not (dd > 0.0 and mean_p > 0.0):
        return 0.0
    return float(np.dot(p / mean_p - 1.0, d) / dd)


def uniform_segments(n: int, dt: float, length_s: float = 0.5) -> list[int]:
    return list(range(0, n, max(int(round(length_s / dt)), int(math.ceil(n / MAX_SEGMENTS)), 1)))


class TireWarmupEffect(Effect):
    """``tire_warmup``: c1 and k1 follow the tire's temperature and pressure (tire/coefficients.py).

    c1(t) = c1·(1 + s·(Δc(t) − mean Δc)), k1(t) likewise, Δc = c1_law(T, p)/c1_law(reference) − 1
    with the laws (C1) of tire/ and the record's warm-up settings, the mean over the fit data (so
    c1, k1 stay the mean levels). T(t), p(t) are the measured TPMS when present; else the warm-up
    model from a cold soak of ``soak_hours`` at the first ambient reading, its heat capacity scaled
    by a fitted factor h (a real tire warms faster or slower than the calibrated one: assumption
    that the *shape* of the first-order warm-up holds). Parameters: s (dimensionless, 1 = the laws
    of tire/ exactly), h (dimensionless, log-scaled, only without TPMS).

    Ranges: s up to 3: the laws of tire/ up to three times as strong (their coefficients come
    from few measurements: assumption). Below 0, a tire whose stiffness follows the opposite
    trend (its pressure rise wins over its rubber's softening): down to −1, or further, down to
    the *all-pneumatic* tire of the record (:func:`pneumatic_scale`: c1 ∝ gauge pressure, a
    pressure sensitivity d ln c1/d ln p = 1, i.e. MF-Swift's PFZ1 = 1 against its typical
    identified 0.7, Besselink et al. 2010, and rubber that does not soften; assumption: no tire
    is more sensitive to pressure). The law's net change is a difference of its two
    parts (a warm-up from −5 °C with the pressure following the gas law: −3.5 % net, +16 %
    pressure), so that tire can lie several law-widths the other way (without TPMS: the widest
    over five heat capacities of h's range). Where the law's net change has the pressure's sign
    (a warm start), that tire lies on the law's side and the upper bound reaches it instead.
    Never beyond ±``SCALE_LIMIT``: where the law's net change vanishes its shape says nothing,
    and a scale of 8 with a 1σ of 1000 says only that the warm-up is not in the record.
    h ∈ [0.005, 20]: a warm-up time constant from seconds (a test record) to hours.

    ``TireWarmupEffect(node_update_period=P)``: the node's schedule instead (the tire stepped at
    every sample, c1, k1 handed over every P s of stamp time and held, the model's tire even with
    TPMS), and no mean removed: c1, k1 are then the values at ``tire_reference_state``, as the
    node's tire_stiffness and tire_damping. At s = h = 1 this is the node's warm-up.
    """

    id = "tire_warmup"
    terms_use_params = False
    summary = "c1 and k1 follow the tire temperature/pressure"
    params = (Param("scale", "", -1.0, 3.0, magnitude=True),
              Param("heat_capacity_factor", "", 0.005, 20.0, log=True))

    def __init__(self, node_update_period: float | None = None) -> None:
        self.node_update_period = node_update_period

    def measured(self, data: Dataset) -> bool:
        return self.node_update_period is None and measured_tire(data)

    def unavailable(self, data: Dataset) -> str | None:
        if self.measured(data) or (data.ambient_c is not None and data.speed is not None):
            return None
        return (
            "tire_warmup skipped: needs measured/tire_temperature and tire_pressure, "
            "or ambient/temperature and vehicle/speed"
        )

    def parameters(self, data: Dataset) -> tuple[Param, ...]:
        return self.params[:1] if self.measured(data) else self.params

    def neutral(self, data: Dataset) -> np.ndarray:
        return np.ones(len(self.parameters(data)))

    def null(self, data: Dataset) -> np.ndarray:
        """s = 0: constant c1, k1 (the heat capacity then does nothing)."""
        out = self.neutral(data)
        out[0] = 0.0
        return out

    def describe(self, data: Dataset, theta: np.ndarray) -> dict[str, Any]:
        out = {"scale": round(float(theta[0]), 4)}
        if len(theta) > 1:
            out["heat_capacity_factor"] = round(float(theta[1]), 5)
        return out

    def prepare(self, data: Dataset, params: QuarterCarParams) -> dict[str, Any]:
        """The trajectory cache, and the all-pneumatic tire's scales over the heat capacities the
        fit may choose (a faster warm-up spans more temperature, where the law's two parts part
        further): the bounds' (least, greatest)."""
        ctx: dict[str, Any] = {"cache": {}, "fit": data}
        h_lo, h_hi = self.params[1].lower, self.params[1].upper
        # one h with TPMS; one on the node's schedule too (it steps the tire per sample: five are dear)
        fixed = self.measured(data) or self.node_update_period is not None
        heats = [1.0] if fixed else np.geomspace(h_lo, h_hi, 5).tolist()
        try:
            scales = [pneumatic_scale(self._trajectory(data, h, ctx)) for h in heats]
        except ValueError:  # no warm-up inputs: unavailable() says so
            scales = [0.0]
        ctx["pneumatic_scales"] = (min(scales), max(scales))
        return ctx

    def bounds(self, ctx: dict[str, Any], data: Dataset) -> list[tuple[float, float]]:
        """The scale's range widened to the record's all-pneumatic tire (class docstring), a
        quarter beyond it, so that such a tire is fitted inside the range, not at its bound."""
        out = super().bounds(ctx, data)
        least, greatest = ctx.get("pneumatic_scales", (0.0, 0.0))
        lo, hi = out[0]
        out[0] = (max(-SCALE_LIMIT, min(lo, 1.25 * least)), min(SCALE_LIMIT, max(hi, 1.25 * greatest)))
        return out

    def _trajectory(self, data: Dataset, h: float, ctx: dict[str, Any] | None) -> dict[str, np.ndarray]:
        cache = ctx.setdefault("cache", {}) if ctx is not None else {}
        # exact h: a rounded key would break the finite-difference Jacobian. An entry serves only
        # the very object it was made for (a weak reference, not to keep large records alive): an
        # id alone is reused once its object is freed, and a later data set got another's trajectory.
        key = (id(data), float(h))
        hit = cache.get(key)
        if hit is None or hit[0]() is not data:
            if len(cache) > 64:
                cache.clear()
            hit = cache[key] = (weakref.ref(data), self._compute(data, h, cache))
        return hit[1]

    def _compute(self, data: Dataset, h: float, memo: dict | None = None) -> dict[str, np.ndarray]:
        if self.node_update_period is None:
            return warmup_trajectory(data, h, memo)
        tr = node_trajectory(data, self.node_update_period, h)
        c_ref, k_ref = TireWarmup(warmup_settings(data, h)).reference_coefficients
        applied = np.column_stack([tr.applied_stiffness, tr.applied_damping])
        changes = np.flatnonzero(np.any(np.diff(applied, axis=0) != 0.0, axis=1)) + 1
        return {"temperature": tr.temperature_c, "pressure": tr.pressure_pa,
                "dc1": tr.applied_stiffness / c_ref - 1.0,
                "dk1": tr.applied_damping / k_ref - 1.0 if k_ref > 0.0 else 0.0 * tr.applied_damping,
                "starts": np.concatenate([[0], changes])}

    def starts(self, ctx: dict[str, Any], data: Dataset) -> list[np.ndarray]:
        """A grid on the law's side; on the opposite side one start at the all-pneumatic tire
        when the range reaches beyond −1 (from the law's side a fit may stop at s ≈ 0)."""
        scales = [0.5, 1.0, 2.0]
        sp = float(ctx.get("pneumatic_scales", (0.0, 0.0))[0])
        if sp < -1.0:
            scales.append(max(sp, -SCALE_LIMIT))
        if self.measured(data):
            return [np.array([s]) for s in (0.0, *scales)]
        return [np.array([0.0, 1.0])] + [
            np.array([s, h]) for s in scales for h in (0.01, 0.03, 0.1, 0.3, 1.0, 3.0)
        ]

    def factors(self, data: Dataset, theta: np.ndarray, ctx: dict[str, Any] | None,
                reference: Dataset | None = None) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """(c1 factor, k1 factor, trajectory) per sample at parameters ``theta``."""
        h = 1.0 if self.measured(data) else float(theta[1])
        tr = self._trajectory(data, h, ctx)
        s = float(theta[0])
        if self.node_update_period is not None:
            mc = mk = 0.0
        else:  # relative to the mean over the fit data, so the constants keep their meaning (mean level)
            if reference is None:
                reference = ctx["fit"] if ctx is not None and "fit" in ctx else data
            ref = tr if reference is data else self._trajectory(reference, h, ctx)
            mc, mk = float(np.mean(ref["dc1"])), float(np.mean(ref["dk1"]))
        c1f = np.maximum(1.0 + s * (tr["dc1"] - mc), 0.05)
        k1f = np.maximum(1.0 + s * (tr["dk1"] - mk), 0.0)
        return c1f, k1f, tr

    def terms(self, params, data, theta, ctx=None):
        c1f, k1f, tr = self.factors(data, theta, ctx)
        starts = tr["starts"] if "starts" in tr else uniform_segments(data.n, data.dt)
        return Terms(Coefficients(tuple(int(a) for a in starts), c1f, k1f))

    def record_signature(self, record, params, theta, fit=None):
        """Tire stiffness estimated window by window against tire temperature, with the fitted law.

        The warm-up changes c1 most early in a drive, before the held-out part, so this uses the
        whole record: the points are c1 estimated per window with the other constants fixed
        (:func:`signatures.windowed_tire_stiffness`), ``y_model`` the candidate's c1(T),
        ``y_reference`` the constant c1 of ``params``: the candidate's own fitted level, which
        the windows are estimated around (not the preset's c1)."""
        h = 1.0 if self.measured(record) else float(theta[1])
        try:
            c1f, _, tr = self.factors(record, theta, None, reference=fit if fit is not None else record)
        except ValueError:
            return None
        starts, est = sg.windowed_tire_stiffness(record, params)
        ends = list(starts[1:]) + [record.n]
        c1_model = params.c1 * c1f
        x = [float(np.mean(tr["temperature"][a:b])) for a, b in zip(starts, ends, strict=True)]
        model = [float(np.mean(c1_model[a:b])) for a, b in zip(starts, ends, strict=True)]
        return {
            "kind": "stiffness_per_window",
            "x": x,
            "y": [float(v) for v in est],
            "y_model": model,
            "y_reference": [float(params.c1)] * len(x),
            "x_quantity": "tire temperature", "x_unit": "degC",
            "y_quantity": "tire stiffness c1", "y_unit": "N/m",
            "windows": len(x),
            "span_k": float(max(x) - min(x)) if x else 0.0,
            "measured_temperature": self.measured(record),
            "heat_capacity_factor": h,
        }

    def signature(self, data, residual, prediction, params=None, theta=None):
        h = 1.0 if (theta is None or self.measured(data)) else float(theta[1])
        try:
            temp = self._compute(data, h)["temperature"]
        except ValueError:
            return {}
        e, output = sg.first_residual(residual)
        window_s = 2.0
        win = max(10, int(round(window_s / data.dt)))
        nw = len(e) // win
        x = [float(np.mean(temp[i * win : (i + 1) * win])) for i in range(nw)]
        y = [float(np.sqrt(np.nanmean(e[i * win : (i + 1) * win] ** 2))) for i in range(nw)]
        return {
            "kind": "residual_vs_temperature", "x": x, "y": y,
            "x_quantity": "tire temperature", "x_unit": "degC",
            "y_quantity": f"RMS {output} residual per window", "y_unit": "m",
            "window_s": window_s, "output": output, "measured_temperature": self.measured(data),
        }


class SpeedDampingEffect(Effect):
    """``speed_damping``: k1 depends on speed with the shape of the seed's formula (1).

    k1(V) = k1·(V/V_ref)^(a·e) / (mean over the fit data of the same factor), e = 0.114·ln f_ref −
    1.196 (formula (1) at the reference frequency of the warm-up settings, 39 Hz: e = −0.778),
    V_ref the settings' ``damping_reference_speed`` (15 m/s), V clipped to formula (1)'s 1..25 m/s.
    Parameter: a (dimensionless exponent scale, 1 = formula (1)'s shape, 0 = no speed dependence).
    The level k1 is refitted with the constants.

    Range a ∈ [−3, 3]: over formula (1)'s 1..25 m/s the factor spans (25)^(0.778 a), a factor of
    12 at a = 1 and ~2000 at a = 3, beyond any tire damping measured (formula (1)'s own data span
    about a decade; assumption); negative a (damping rising with speed) as far, for a rig or a
    tire outside formula (1)'s population.
    """

    id = "speed_damping"
    terms_use_params = False
    level_constant = "tire_damping"
    summary = "k1 depends on speed (formula (1))"
    params = (Param("exponent_scale", "", -3.0, 3.0, magnitude=True),)

    def describe(self, data, theta):
        return {"exponent_scale": round(float(theta[0]), 4)}

    def unavailable(self, data):
        return None if data.speed is not None else "speed_damping skipped: the data have no vehicle/speed"

    def prepare(self, data, params):
        return {"fit": data}

    def starts(self, ctx, data):
        return [np.array([a]) for a in (0.0, -0.5, 0.5, 1.0, 2.0)]

    def factor(self, data: Dataset, a: float) -> np.ndarray:
        wp = warmup_settings(data)
        v_ref = min(max(wp.damping_reference_speed, FORMULA_1_SPEED_RANGE[0]), FORMULA_1_SPEED_RANGE[1])
        v = np.clip(np.asarray(data.speed, float), *FORMULA_1_SPEED_RANGE)
        return (v / v_ref) ** (a * formula_1_speed_exponent(wp.damping_reference_frequency))

    def terms(self, params, data, theta, ctx=None):
        a = float(theta[0])
        ref = ctx["fit"] if ctx is not None and "fit" in ctx else data
        # Normalised by the mean factor over the fit data, so k1 keeps its meaning (mean level).
        factor = self.factor(data, a)
        k1f = factor / float(np.mean(factor if ref is data else self.factor(ref, a)))
        return Terms(Coefficients(self._starts(data, ctx), None, k1f))

    def _starts(self, data: Dataset, ctx: dict[str, Any] | None) -> tuple[int, ...]:
        """The segment starts, from the data only (the same for every trial: kept in ``ctx``)."""
        kept = ctx.get("starts") if ctx is not None else None
        if kept is not None and kept[0] is data:
            return kept[1]
        min_len = max(1, int(round(MIN_SEGMENT_S / data.dt)))
        starts = tuple(segments(np.ones(data.n), self.factor(data, 1.0), min_len))
        if ctx is not None:
            ctx["starts"] = (data, starts)
        return starts

    def signature(self, data, residual, prediction, params=None, theta=None):
        e, output = sg.first_residual(residual)
        x, y = sg.binned(np.asarray(data.speed, float), e, 10, "rms")
        return {
            "kind": "residual_vs_speed", "x": x, "y": y,
            "x_quantity": "speed", "x_unit": "m/s",
            "y_quantity": f"RMS {output} residual", "y_unit": "m", "output": output,
        }
