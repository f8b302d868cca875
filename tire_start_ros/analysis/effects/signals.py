"""Effects on the signals: an extra road input (``flat_spot``) and a sensor that lags (``sensor_delay``).

Both are linear terms (:class:`~tire_start_ros.model.terms.ExtraInput`,
:class:`~tire_start_ros.model.terms.OutputDelay`), so alone they run on the simulator's fast path.
"""

from __future__ import annotations

import numpy as np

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

    Extra road height (F1) with amplitude A·max(0, 1 − ΔT/ΔT_rec) (F2): phase from the speed
    integral (0 at the record's start: parked on it; assumption), the rolling radius and flat length
    of the record's warm-up settings, ΔT the tire's rise from the measured TPMS or the warm-up model
    of tire/. The dip is averaged over each sample (the held input of the sample's step).
    Parameters: A (m, the depth at the record's start), ΔT_rec (K, log-scaled).

    ``FlatSpotEffect(node_schedule=True)``: the dip as the node applies it instead: (F1) at the
    node's phase after each sample's tire step, held to the next sample, the rise from the node's
    tire (tire/schedule.py). At :meth:`neutral` (A = the depth the soak set, ΔT_rec = the
    settings' ``flat_spot_recovery_rise``) this is the node's flat spot.
    """

    id = "flat_spot"
    summary = "once-per-revolution disturbance fading as the tire warms"
    params = (Param("amplitude", "m", 0.0, 5e-3), Param("recovery_rise", "K", 0.5, 500.0, log=True))

    def __init__(self, node_schedule: bool = False) -> None:
        self.node_schedule = node_schedule

    def unavailable(self, data):
        return None if data.speed is not None else "flat_spot skipped: the data have no vehicle/speed"

    def neutral(self, data):
        wp = warmup_settings(data)
        depth = wp.flat_spot_amplitude
        if data.ambient_c is not None:
            depth = TireWarmup.cold_start(float(np.clip(data.ambient_c[0], -60.0, 60.0)), data.soak_hours,
                                          wp).flat_spot_depth
        return np.array([depth, wp.flat_spot_recovery_rise])

    def prepare(self, data, params):
        if self.node_schedule:
            tr = node_trajectory(data)
            return {"rise": tr.max_rise, "shape": tr.tire.flat_spot_shape(tr.phase)}
        try:
            rise = warmup_trajectory(data)["rise"]
        except ValueError:
            rise = np.zeros(data.n)  # no ambient: no fade (assumption)
        return {"rise": rise}

    def starts(self, ctx, data):
        return [np.array([0.0, 10.0])] + [
            np.array([a, r]) for a in (2e-4, 5e-4, 1.5e-3) for r in (3.0, 10.0, 100.0)
        ]

    def road(self, data, theta, ctx=None) -> np.ndarray:
        """The dip's road height per sample (m, ≤ 0) at parameters ``theta``."""
        if ctx is None or len(ctx["rise"]) != data.n:
            ctx = self.prepare(data, None)
        amplitude, recovery = float(theta[0]), float(theta[1])
        if self.node_schedule:
            fade = np.clip(1.0 - ctx["rise"] / max(recovery, 1e-9), 0.0, 1.0)
            return -amplitude * fade * ctx["shape"]
        return flat_spot_profile(data, ctx["rise"], amplitude, recovery)

    def terms(self, params, data, theta, ctx=None):
        return Terms(inputs=(ExtraInput(ROAD, self.road(data, theta, ctx)),))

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

    def terms(self, params, data, theta, ctx=None):
        return Terms(outputs=(OutputDelay(max(float(theta[0]), 0.0)),))

    def signature(self, data, residual, prediction, params=None, theta=None):
        col = 0 if data.x1 is not None else 1
        y = data.x1 if col == 0 else data.x2
        yh = prediction[:, col]
        if params is not None:
            yh = linear_outputs(params, data.dt, data.inputs)[:, col]
        lags = np.arange(-10, 21)
        return {
            "kind": "lag_correlation",
            "x": (lags * data.dt * 1e3).tolist(),
            "y": sg.lag_correlation(np.asarray(y), yh, lags),
            "x_quantity": "lag of the measurement behind the model", "x_unit": "ms",
            "y_quantity": "correlation of sample differences", "y_unit": "",
            "output": "x1" if col == 0 else "x2", "sample_ms": data.dt * 1e3,
        }


