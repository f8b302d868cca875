"""Effects on the signals: an extra road input (``flat_spot``) and a sensor that lags (``sensor_delay``).

Both are linear terms (:class:`~tire_start_ros.model.terms.ExtraInput`,
:class:`~tire_start_ros.model.terms.OutputDelay`), so alone they run on the simulator's fast path.
"""

from __future__ import annotations

import math

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.effects import signatures as sg
from tire_start_ros.analysis.effects.base import Effect, Param
from tire_start_ros.analysis.effects.tire_track import (
    flat_spot_profile,
    node_trajectory,
    warmup_settings,
    warmup_trajectory,
    wheel_revolution_hz,
)
from tire_start_ros.model.simulator import linear_outputs
from tire_start_ros.model.terms import ROAD, ExtraInput, OutputDelay, Terms
from tire_start_ros.tire.warmup import TireWarmup


class FlatSpotEffect(Effect):
    """``flat_spot``: once-per-revolution road dip of a tire flattened while parked (tire/flat_spot.py).

    Extra road height (F1), a raised cosine over the dip's angular half width ψ_w = w·L/(2 r) (L
    the settings' flat length, r the rolling radius), with amplitude A·max(0, 1 − ΔT/ΔT_rec)^n
    (F2 for n = 1): phase φ0 + the speed integral, ΔT the tire's rise from the measured TPMS or the
    warm-up model of tire/. The dip is averaged over each sample (the held input of the sample's
    step). Needs vehicle/speed.

    Parameters and ranges (the fit's, :meth:`parameters`):

    * A (m, 0 .. 5 mm): flat spots of parked passenger-car tires are a few tenths of a mm of
      radial run-out, nylon-cord tires after a cold soak up to ~1 mm (assumption, the order of
      tire/'s 0.5 mm default); 5 mm leaves room for a rig's cam or a damaged tire;
    * ΔT_rec (K, 0.5 .. 500, log): the rise over which it recovers, from a fraction of a kelvin to
      never within the record;
    * w (0.2 .. 5, log): the dip's width against the settings' flat length (the contact patch of a
      parked tire, 0.1–0.2 m for a car: a dent much shorter, a flat spot up to a quarter turn);
    * n (0.25 .. 4, log): the fade law's exponent (1: linear, tire/'s; large: close to an
      exponential recovery; small: a flat spot that stays until it vanishes late). Assumption: it
      fades monotonically with the temperature rise;
    * φ0 (rad, −π .. π): the phase at the record's start (0: parked on it, tire/'s assumption; a
      record cut from a longer drive starts anywhere).

    ``FlatSpotEffect(node_schedule=True)``: the dip as the node applies it instead: (F1) at the
    node's phase after each sample's tire step, held to the next sample, the rise from the node's
    tire (tire/schedule.py), parameters A and ΔT_rec only. At :meth:`neutral` (A = the depth the
    soak set, ΔT_rec = the settings' ``flat_spot_recovery_rise``, w = n = 1, φ0 = 0) this is the
    node's flat spot.
    """

    id = "flat_spot"
    terms_use_params = False
    summary = "once-per-revolution disturbance fading as the tire warms"
    params = (
        Param("amplitude", "m", 0.0, 5e-3, magnitude=True),
        Param("recovery_rise", "K", 0.5, 500.0, log=True),
        Param("width_factor", "", 0.2, 5.0, log=True),
        Param("fade_exponent", "", 0.25, 4.0, log=True),
        Param("phase", "rad", -math.pi, math.pi),
    )

    def __init__(self, node_schedule: bool = False) -> None:
        self.node_schedule = node_schedule

    def parameters(self, data):
        return self.params[:2] if self.node_schedule else self.params

    def unavailable(self, data):
        return None if data.speed is not None else "flat_spot skipped: the data have no vehicle/speed"

    def neutral(self, data):
        wp = warmup_settings(data)
        depth = wp.flat_spot_amplitude
        if data.ambient_c is not None:
            depth = TireWarmup.cold_start(float(np.clip(data.ambient_c[0], -60.0, 60.0)), data.soak_hours,
                                          wp).flat_spot_depth
        node = np.array([depth, wp.flat_spot_recovery_rise])
        return node if self.node_schedule else np.concatenate([node, [1.0, 1.0, 0.0]])

    def null(self, data):
        out = self.neutral(data)
        out[0] = 0.0
        return out

    def prepare(self, data, params):
        if self.node_schedule:
            tr = node_trajectory(data)
            return {"rise": tr.max_rise, "shape": tr.tire.flat_spot_shape(tr.phase)}
        try:
            rise = warmup_trajectory(data)["rise"]
        except ValueError:
            rise = np.zeros(data.n)  # no ambient: no fade (assumption)
        return {"rise": rise, "data": data}

    def starts(self, ctx, data):
        if self.node_schedule:
            return [np.array([0.0, 10.0])] + [
                np.array([a, r]) for a in (2e-4, 5e-4, 1.5e-3) for r in (3.0, 10.0, 100.0)
            ]
        phases = (0.0, 0.5 * math.pi, math.pi - 1e-6, -0.5 * math.pi)
        return [np.array([0.0, 10.0, 1.0, 1.0, 0.0])] + [
            np.array([a, r, 1.0, 1.0, ph]) for a in (3e-4, 1e-3) for r in (3.0, 10.0, 100.0) for ph in phases
        ]

    def road(self, data, theta, ctx=None) -> np.ndarray:
        """The dip's road height per sample (m, ≤ 0) at parameters ``theta``."""
        if ctx is None or len(ctx["rise"]) != data.n or ctx.get("data", data) is not data:
            ctx = self.prepare(data, None)  # another record than the one ctx was prepared on
        amplitude, recovery = float(theta[0]), float(theta[1])
        if self.node_schedule:
            fade = np.clip(1.0 - ctx["rise"] / max(recovery, 1e-9), 0.0, 1.0)
            return -amplitude * fade * ctx["shape"]
        # (A, ΔT_rec) alone: tire/'s shape and fade, parked on it (the node's two parameters)
        width, fade_exp, phase = (float(v) for v in theta[2:5]) if len(theta) >= 5 else (1.0, 1.0, 0.0)
        return flat_spot_profile(data, ctx["rise"], amplitude, recovery, width_factor=width,
                                 fade_exponent=fade_exp, phase=phase, rows=ctx.get("rows"), memo=ctx)

    def terms(self, params, data, theta, ctx=None):
        return Terms(inputs=(ExtraInput(ROAD, self.road(data, theta, ctx)),))

    def describe(self, data, theta):
        out = {"amplitude_mm": round(float(theta[0]) * 1e3, 3), "recovery_rise_k": round(float(theta[1]), 2)}
        if not self.node_schedule:
            out.update(width_factor=round(float(theta[2]), 3), fade_exponent=round(float(theta[3]), 3),
                       phase_rad=round(float(theta[4]), 3))
        return out

    def signature(self, data, residual, prediction, params=None, theta=None):
        e, output = sg.first_residual(residual)
        f, pxx = sg.residual_spectrum(e, data.dt)
        speed = np.asarray(data.speed)
        moving = speed > 1.0
        rev = float(np.median(wheel_revolution_hz(speed[moving], data))) if moving.any() else 0.0
        return {
            "kind": "residual_spectrum", "x": f, "y": pxx,
            "x_quantity": "frequency", "x_unit": "Hz",
            "y_quantity": f"PSD of the {output} residual", "y_unit": "m^2/Hz", "output": output,
            "revolution_hz": rev,
        }


class SensorDelayEffect(Effect):
    """``sensor_delay``: the measurements lag the inputs by τ (s); τ < 0: the inputs lag (the
    outputs lead, contract §5).

    y(t_n) = x(t_n − τ), exact for held inputs: x(t_{n−m−1} + (dt − f)) = C(Φ(dt−f) z_{n−m−1} +
    Γ(dt−f) u_{n−m−1}) with τ = m·dt + f; for τ < 0, C(Φ(f) z_{n+m} + Γ(f) u_{n+m}) with |τ| = m·dt
    + f, the last |τ| of the record (whose inputs lie beyond it) held (model/simulator.py).

    ``SensorDelayEffect(per_output=True)`` (:meth:`variants`, with both outputs measured): each
    sensor its own delay, τ1 for x1 and τ2 for x2 (two loggers, or one sensor behind a filter),
    fitted as their mean τ = (τ1 + τ2)/2 (``delay``) and their difference Δ = τ2 − τ1
    (``delay_difference``); one sensor alone lagging is |Δ| = 2|τ|. The diagnosis takes it
    instead of the common delay only when it passes the test an added effect passes (a lower
    criterion by the significance margin, Δ determined): found from outside, an 8 ms lag of x1
    alone, which one common delay could not fit, was named ``input_gain``; a free Δ on every record
    fitted a coloured noise's wiggle (x1 −1.3 ms, x2 +1.0 ms).

    Range: |τ| ≤ b = min(0.1 s, 5 % of the fit record), |Δ| ≤ b (either sensor alone may lag by up
    to b). 100 ms covers the sensor and logging chains contract §5 names (a CAN or ROS transport
    with buffering, an anti-alias filter of a few Hz, a clock offset between two loggers):
    assumption, there is no single source for a bound; the 5 % keeps the held end of a short
    record from dominating its fit. Either sign: a mis-stamped input is as common as a late
    sensor (assumption).

    Fitting starts: the whole range of τ is scanned (at Δ = 0; a delay is a linear term, a trial
    costs one fast simulation), seeded by the lag of the best correlation between the sample
    differences of the measured and the recalibrated model's outputs (:meth:`prepare`), refined
    to a fraction of a sample by a parabola through the peak (a recalibration may have moved the
    wheel mode to mimic the delay, but the difference correlation still peaks near it); per
    output, also the same seed of each output: both at their own lag, and each alone.
    """

    id = "sensor_delay"
    terms_use_params = False
    summary = "the measurements lag the inputs"
    params = (Param("delay", "s", -0.1, 0.1, magnitude=True),
              Param("delay_difference", "s", -0.1, 0.1, magnitude=True))
    MAX_DELAY_S = 0.1
    RECORD_FRACTION = 0.05
    SCAN_POINTS = 21

    def __init__(self, per_output: bool = False) -> None:
        self.per_output = per_output
        self.variant = "per_output" if per_output else ""

    def variants(self, data: Dataset) -> tuple[Effect, ...]:
        """The common delay, and with both outputs measured a delay of each output's own."""
        if self.per_output or data.x1 is None or data.x2 is None:
            return (self,)
        return (self, SensorDelayEffect(per_output=True))

    def from_form(self, other: Effect, data: Dataset, theta: np.ndarray) -> np.ndarray | None:
        """The per-output form at Δ = 0 with the common delay's τ."""
        if self.per_output and isinstance(other, SensorDelayEffect) and not other.per_output:
            return np.array([float(theta[0]), 0.0])
        return None

    def max_delay(self, data: Dataset) -> float:
        return min(self.MAX_DELAY_S, self.RECORD_FRACTION * data.n * data.dt)

    def parameters(self, data):
        return self.params if self.per_output else self.params[:1]

    def bounds(self, ctx, data):
        b = self.max_delay(data)
        return [(-b, b)] * len(self.parameters(data))

    def neutral(self, data):
        return np.zeros(len(self.parameters(data)))

    def output_delays(self, data: Dataset, theta: np.ndarray) -> tuple[float, float]:
        """(τ1, τ2) in s at ``theta``."""
        tau = float(theta[0])
        half = 0.5 * float(theta[1]) if len(theta) > 1 else 0.0
        return tau - half, tau + half

    def prepare(self, data, params):
        if params is None:
            return {"seed": 0.0, "output_seeds": (0.0, 0.0)}
        model = linear_outputs(params, data.dt, data.inputs, data.hold)
        ctx = {"seed": self.seed(data, model)}
        if self.per_output:
            ctx["output_seeds"] = (self.seed(data, model, (0,)), self.seed(data, model, (1,)))
        return ctx

    def seed(self, data: Dataset, model: np.ndarray, outputs: tuple[int, ...] = (0, 1)) -> float:
        """The lag (s) of the best correlation of sample differences of ``outputs`` (0: x1, 1:
        x2), measured against ``model``'s [x1, x2] (the linear model at the recalibrated
        constants), over the whole range; 0 when nothing is measured."""
        b = self.max_delay(data)
        k_max = max(1, int(math.floor(b / data.dt)))
        lags = np.arange(-k_max, k_max + 1)
        total = np.zeros(len(lags))
        for col, y in ((0, data.x1), (1, data.x2)):
            if col not in outputs or y is None or not np.all(np.isfinite(y)) or np.std(model[:, col]) == 0.0:
                continue
            total += np.asarray(sg.lag_correlation(np.asarray(y, float), model[:, col], lags))
        if not np.any(total):
            return 0.0
        i = int(np.argmax(total))
        frac = 0.0
        if 0 < i < len(lags) - 1:  # parabola through the peak and its neighbours
            a, c, e = total[i - 1], total[i], total[i + 1]
            den = a - 2.0 * c + e
            frac = float(np.clip(0.5 * (a - e) / den, -0.5, 0.5)) if den < 0.0 else 0.0
        return float(np.clip((lags[i] + frac) * data.dt, -b, b))

    def starts(self, ctx, data):
        b = self.max_delay(data)
        seed = float(ctx.get("seed", 0.0)) if ctx else 0.0
        grid = [v for v in np.linspace(-b, b, self.SCAN_POINTS) if v != 0.0]
        if not self.per_output:
            return [np.array([v]) for v in (seed, 0.0, *grid)]
        s1, s2 = ctx.get("output_seeds", (0.0, 0.0)) if ctx else (0.0, 0.0)
        own = [((s1 + s2) / 2.0, s2 - s1), (s1 / 2.0, -s1), (s2 / 2.0, s2)]  # both, x1 alone, x2 alone
        out = [np.array([v, 0.0]) for v in (seed, 0.0, *grid)]
        return out + [np.clip(np.array(p), -b, b) for p in own if p[1] != 0.0]

    def terms(self, params, data, theta, ctx=None):
        tau1, tau2 = self.output_delays(data, theta)
        if tau1 == tau2:
            return Terms(outputs=(OutputDelay(tau1),))
        return Terms(outputs=(OutputDelay(tau1, 0), OutputDelay(tau2, 1)))

    def describe(self, data, theta):
        out = {"delay_ms": round(float(theta[0]) * 1e3, 2)}
        if len(theta) > 1:
            tau1, tau2 = self.output_delays(data, theta)
            out.update(x1_delay_ms=round(tau1 * 1e3, 2), x2_delay_ms=round(tau2 * 1e3, 2))
        return out

    def signature(self, data, residual, prediction, params=None, theta=None):
        col = 0 if data.x1 is not None else 1
        y = data.x1 if col == 0 else data.x2
        yh = prediction[:, col]
        if params is not None:
            yh = linear_outputs(params, data.dt, data.inputs, data.hold)[:, col]
        k = max(1, int(round(self.max_delay(data) / data.dt)))
        lags = np.arange(-k, k + 1)
        return {
            "kind": "lag_correlation",
            "x": (lags * data.dt * 1e3).tolist(),
            "y": sg.lag_correlation(np.asarray(y), yh, lags),
            "x_quantity": "lag of the measurement behind the model", "x_unit": "ms",
            "y_quantity": "correlation of sample differences", "y_unit": "",
            "output": "x1" if col == 0 else "x2", "sample_ms": data.dt * 1e3,
        }


