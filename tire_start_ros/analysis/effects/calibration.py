"""Effects of the measurement chain: ``input_gain`` (an input's gain and sign), ``sensor_gain``
(an output's scale). Both are linear terms, so they run on the simulator's fast path.

A sign convention or a calibration error is not physics of the car, but without these
candidates the diagnosis explains it with constants far from physical (issue 13: the rig's
actuator force entered with the opposite sign, and a recalibration moved three constants by −67 %
to mimic an 8 % sensor gain).
"""

from __future__ import annotations

import math

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.effects import signatures as sg
from tire_start_ros.analysis.effects.base import Effect, Param
from tire_start_ros.model.terms import ROAD, STRUT, WHEEL, ExtraInput, OutputScale, Terms

INPUTS = (("force", WHEEL), ("road_height", ROAD), ("actuator_force", STRUT))
OUTPUTS = (("x1", 0), ("x2", 1))
# Gains from −3 to 3: a sign convention (−1), calibration errors of tens of %, a lever ratio or a
# wrong gain setting of 2–3 (assumption). A unit error of 1000 (mm for m) is out of range on
# purpose: the data's scale is then wrong as a whole, which a gain of one channel cannot explain.
GAIN_BOUNDS = (-3.0, 3.0)


# Below these standard deviations an input carries no signal a gain could be fitted to: 1 µm of road
# (road profiles are millimetres, ISO 8608; a logger's rounding noise on a flat rig is less) and
# 1 mN of force (wheel loads are kN). Assumptions; found from outside: a road of ~1e-12 m got a
# "determined" gain of 3.0 ± 4e-13 at its bound.
SIGNAL_FLOOR = {"force": 1e-3, "road_height": 1e-6, "actuator_force": 1e-3}


def _present_inputs(data: Dataset) -> list[tuple[str, int]]:
    """The inputs that vary by more than their SIGNAL_FLOOR (a constant input's gain is the offset's)."""
    u = data.inputs
    return [(name, ch) for name, ch in INPUTS if float(np.std(u[:, ch])) > SIGNAL_FLOOR[name]]


def _present_outputs(data: Dataset) -> list[tuple[str, int]]:
    outs = data.outputs
    return [(name, col) for name, col in OUTPUTS if name in outs]


def _gain(name: str) -> Param:
    return Param(f"{name}_gain", "", *GAIN_BOUNDS, magnitude=True)


def _gain_starts(n: int) -> list[np.ndarray]:
    """All at 1, then each gain in turn at −1 (a sign error), 0.7 and 1.4, the others at 1."""
    out = [np.ones(n)]
    for j in range(n):
        for g in (-1.0, 0.7, 1.4):
            th = np.ones(n)
            th[j] = g
            out.append(th)
    return out


def _force_ratio(data: Dataset, theta: np.ndarray,
                 cov: np.ndarray | None = None) -> tuple[float, float] | None:
    """(g_force/g_actuator, its 1σ from ``cov``, NaN without) when both forces have a gain."""
    names = [name for name, _ in _present_inputs(data)]
    if "force" not in names or "actuator_force" not in names or len(names) != len(theta):
        return None
    i, j = names.index("force"), names.index("actuator_force")
    gf, ga = float(theta[i]), float(theta[j])
    if ga == 0.0 or not (math.isfinite(gf) and math.isfinite(ga)):
        return None
    r, sigma = gf / ga, math.nan
    if cov is not None and np.shape(cov) == (len(theta), len(theta)):
        grad = np.zeros(len(theta))
        grad[i], grad[j] = 1.0 / ga, -gf / ga**2
        var = float(grad @ np.asarray(cov, float) @ grad)
        sigma = math.sqrt(var) if math.isfinite(var) and var > 0.0 else math.nan
    return r, sigma


def _largest(names: list[str], theta: np.ndarray) -> int:
    return int(np.argmax(np.abs(np.asarray(theta, float) - 1.0))) if names else 0


class InputGainEffect(Effect):
    """``input_gain``: a measured input enters with another gain or sign than assumed.

    u_j → g_j·u_j for every input present in the data (inputs that do not vary beyond SIGNAL_FLOOR
    have no parameter), as an extra input (g_j − 1)·u_j on its channel. Parameters g_j
    (dimensionless, −3 .. 3, 1: as assumed, −1: the sign convention reversed). A gain on the
    force inputs alone trades with the six constants: all of them scaled by 1/g give the same
    outputs, the road's response included (it depends on their ratios only), so the constants'
    plausibility prior decides, and a recalibration that scaled them all is flagged as possibly this
    gain (``choose.common_scale_note``). A gain on the road height is identifiable; of the two
    forces (the wheel's and the actuator's) only the ratio of their gains is, as the constants'
    common scale moves both: its departure from 1 counts as the effect's size too
    (:meth:`departure_z`).
    """

    id = "input_gain"
    terms_use_params = False
    summary = "a measured input enters with another gain or sign than assumed"

    def unavailable(self, data):
        return None if _present_inputs(data) else "input_gain skipped: no input is present"

    def parameters(self, data):
        return tuple(_gain(name) for name, _ in _present_inputs(data))

    def neutral(self, data):
        return np.ones(len(self.parameters(data)))

    def prepare(self, data, params):
        return {"inputs": _present_inputs(data)}

    def starts(self, ctx, data):
        return _gain_starts(len(ctx["inputs"]) if ctx else len(self.parameters(data)))

    def terms(self, params, data, theta, ctx=None):
        present = ctx["inputs"] if ctx is not None and "inputs" in ctx else _present_inputs(data)
        u = data.inputs
        extra = tuple(ExtraInput(ch, (float(g) - 1.0) * u[:, ch])
                      for (_, ch), g in zip(present, theta, strict=True) if float(g) != 1.0)
        return Terms(inputs=extra)

    def departure_z(self, data, theta, uncertainty, cov=None):
        """The largest of each gain's |g − 1|/σ and, with both forces present and ``cov`` given,
        |r − 1|/σ_r of their ratio r = g_force/g_actuator (σ_r to first order from ``cov``).

        Why the ratio: both force gains trade with the constants' common scale (the class
        docstring), so neither alone is determined where their ratio is. Found from outside: a
        wheel force logged at 0.85× the truth beside a correct actuator force fitted gains 1.10 ±
        0.11 and 0.936 ± 0.093, each under 1σ from 1, their ratio 1.176 the truth's, and the
        diagnosis named a sensor delay of −0.27 ms instead."""
        best = super().departure_z(data, theta, uncertainty)
        ratio = _force_ratio(data, theta, cov)
        if ratio is not None and ratio[1] > 0.0:
            best = max(best, abs(ratio[0] - 1.0) / ratio[1])
        return best

    def describe(self, data, theta):
        names = [name for name, _ in _present_inputs(data)]
        if len(names) != len(theta):
            return {"gains": [round(float(g), 4) for g in theta]}
        j = _largest(names, theta)
        out = {"input": names[j], "gain": round(float(theta[j]), 4),
               "gains": {n: round(float(g), 4) for n, g in zip(names, theta, strict=True)}}
        ratio = _force_ratio(data, theta)
        if ratio is not None:
            out["force_to_actuator_gain_ratio"] = round(ratio[0], 4)
        return out

    def signature(self, data, residual, prediction, params=None, theta=None):
        e, output = sg.first_residual(residual)
        present = _present_inputs(data)
        if not present:
            return {}
        fitted = theta is not None and len(theta) == len(present)
        j = _largest([n for n, _ in present], theta) if fitted else 0
        name, ch = present[j]
        x, y = sg.binned(data.inputs[:, ch], e, 12, "mean")
        return {
            "kind": "residual_vs_input", "x": x, "y": y,
            "x_quantity": name, "x_unit": "m" if name == "road_height" else "N",
            "y_quantity": f"mean {output} residual", "y_unit": "m", "output": output, "input": name,
        }


class SensorGainEffect(Effect):
    """``sensor_gain``: a measured output is scaled against the truth, y = g·x (+ offset).

    One gain per measured output (dimensionless, −3 .. 3: a calibration error of a few %, a lever
    ratio, a sensor mounted the other way round at −1). The offsets are not parameters of this
    effect: the diagnosis fits one offset per measured output as a nuisance parameter for every
    model, so here it fits the gains only. Where every output is scaled alike and the wheel force
    is the only input, the gains trade with the constants (as ``input_gain``'s).
    """

    id = "sensor_gain"
    terms_use_params = False
    summary = "a measured output is scaled (and offset) against the truth"

    def unavailable(self, data):
        return None if _present_outputs(data) else "sensor_gain skipped: no output is measured"

    def parameters(self, data):
        return tuple(_gain(name) for name, _ in _present_outputs(data))

    def neutral(self, data):
        return np.ones(len(self.parameters(data)))

    def prepare(self, data, params):
        return {"outputs": _present_outputs(data)}

    def starts(self, ctx, data):
        n = len(ctx["outputs"]) if ctx else len(self.parameters(data))
        out = _gain_starts(n)
        return out + [np.full(n, g) for g in (0.9, 1.1)] if n > 1 else out

    def terms(self, params, data, theta, ctx=None):
        present = ctx["outputs"] if ctx is not None and "outputs" in ctx else _present_outputs(data)
        scales = tuple(OutputScale(col, float(g)) for (_, col), g in zip(present, theta, strict=True))
        return Terms(outputs=scales)

    def describe(self, data, theta):
        names = [name for name, _ in _present_outputs(data)]
        if len(names) != len(theta):
            return {"gains": [round(float(g), 4) for g in theta]}
        j = _largest(names, theta)
        return {"output": names[j], "gain": round(float(theta[j]), 4),
                "gains": {n: round(float(g), 4) for n, g in zip(names, theta, strict=True)}}

    def signature(self, data, residual, prediction, params=None, theta=None):
        e, output = sg.first_residual(residual)
        col = 0 if output == "x1" else 1
        x, y = sg.binned(np.asarray(prediction, float)[:, col], e, 12, "mean")
        return {
            "kind": "residual_vs_prediction", "x": x, "y": y,
            "x_quantity": f"predicted {output}", "x_unit": "m",
            "y_quantity": f"mean {output} residual", "y_unit": "m", "output": output,
        }
