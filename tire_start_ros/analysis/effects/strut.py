"""Effects in the strut beyond a linear spring and damper: ``damper_asymmetry``, ``bump_stop``.

Both are forces of the state inside the strut (:class:`~tire_start_ros.model.terms.StateForce` on
the ``STRUT`` channel: + on the body, − on the wheel, as the strut's spring and damper), so they
run on the simulator's per-sample loop, evaluated at the mid-step state (continuous laws with a
kink) with enough substeps for the held force to stay accurate. Strut travel s = x1 − x2
(compression positive: the wheel moves towards the body), its rate v1 − v2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tire_start_ros.analysis.effects import signatures as sg
from tire_start_ros.analysis.effects.base import Effect, Param
from tire_start_ros.analysis.effects.nonlinear import wheel_substeps
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulator import linear_states, physical_states
from tire_start_ros.model.terms import ASYMMETRIC_DAMPING, BUMP_STOP, STRUT, CompiledLaw, StateForce, Terms


def _reduced_mass(p: QuarterCarParams) -> float:
    return p.m1 * p.m2 / (p.m1 + p.m2)


class AsymmetricDamping(StateForce):
    """(k_side − k2)·(v1 − v2): the strut damps compression with k_c = 2 k2/(1 + ρ) and rebound with
    k_r = ρ·k_c, so k2 stays the mean of the two (ρ = k_r/k_c)."""

    channel = STRUT
    midpoint = True

    def __init__(self, ratio: float) -> None:
        self.ratio = float(ratio)

    def extra(self, params: QuarterCarParams) -> tuple[float, float]:
        """(extra damping in compression, in rebound), N·s/m."""
        k_c = 2.0 * params.k2 / (1.0 + self.ratio)
        return k_c - params.k2, self.ratio * k_c - params.k2

    def substeps(self, params: QuarterCarParams, dt: float) -> int:
        """|Δk|·h/μ ≤ 0.25 (the held damping force stays a small correction of the exact step)
        and ω·h ≤ 0.35 at the wheel hop (the strut velocity reverses that fast; the law is taken
        at the mid-step state, second order: 98 % of its contribution at 0.31 rad, 1 substep at
        the diagnosis's decimated rate)."""
        dk = max(abs(v) for v in self.extra(params))
        return max(wheel_substeps(params, dt, 0.35), int(math.ceil(dk * dt / (0.25 * _reduced_mass(params)))))

    def compiled(self, params: QuarterCarParams, h: float) -> CompiledLaw:
        return ASYMMETRIC_DAMPING, self.extra(params)


class BumpStop(StateForce):
    """ratio·c2·(s − s_c) beyond the compression clearance s_c, ratio·c2·(s + s_e) beyond the
    extension clearance s_e (s = x1 − x2), 0 between: a linear stop (a real jounce bumper is
    progressive: its mean stiffness over the travel it is used; assumption)."""

    channel = STRUT
    midpoint = True

    def __init__(self, compression: float, extension: float, ratio: float) -> None:
        self.compression, self.extension, self.ratio = float(compression), float(extension), float(ratio)

    def substeps(self, params: QuarterCarParams, dt: float) -> int:
        """ω·h ≤ 0.5 at the wheel with the stop engaged."""
        k = params.c1 + params.c2 * (1.0 + max(self.ratio, 0.0))
        return max(1, int(math.ceil(math.sqrt(k / params.m1) * dt / 0.5)))

    def compiled(self, params: QuarterCarParams, h: float) -> CompiledLaw:
        return BUMP_STOP, (self.ratio * params.c2, self.compression, -self.extension)


def _strut_motion(data: Any, params: QuarterCarParams) -> tuple[np.ndarray, np.ndarray]:
    """Strut travel x1 − x2 (m) and rate v1 − v2 (m/s) of the linear model at ``params``."""
    z = linear_states(params, data.dt, data.inputs, data.hold)
    x = physical_states(params, z, data.road_height)
    return x[:, 0] - x[:, 2], x[:, 1] - x[:, 3]


class DamperAsymmetryEffect(Effect):
    """``damper_asymmetry``: the strut damps rebound and compression differently.

    Parameter ρ = k_rebound / k_compression (log-scaled, 1/8 .. 8), the level k2 (their mean) refitted
    with the constants. Passenger-car dampers are built with rebound damping well above
    compression, ratios of about 2–4 (Dixon, The Shock Absorber Handbook, 2nd ed., 2007; Gillespie,
    Fundamentals of Vehicle Dynamics, 1992: the ranges are taken as an assumption of their order);
    the bounds allow twice that either way, so a rig's damper, a damper mounted the other way
    round or a sign convention of the travel (ρ < 1) are inside.
    """

    id = "damper_asymmetry"
    terms_use_params = False
    summary = "the strut damps rebound and compression differently"
    params = (Param("rebound_compression_ratio", "", 0.125, 8.0, log=True, magnitude=True),)
    per_sample = True

    def neutral(self, data):
        return np.ones(1)

    def starts(self, ctx, data):
        return [np.array([r]) for r in (1.0, 2.0, 3.0, 0.5, 5.0)]

    def terms(self, params, data, theta, ctx=None):
        return Terms(forces=(AsymmetricDamping(float(theta[0])),))

    def describe(self, data, theta):
        return {"rebound_compression_ratio": round(float(theta[0]), 4)}

    def signature(self, data, residual, prediction, params=None, theta=None):
        if params is None:
            return {}
        _, rate = _strut_motion(data, params)
        return sg.residual_against("residual_vs_strut_velocity", rate, residual,
                                   "strut relative velocity v1 − v2", "m/s")


class BumpStopEffect(Effect):
    """``bump_stop``: the suspension travel meets a stop; the stiffness rises beyond a clearance.

    Parameters: the compression clearance s_c and the extension clearance s_e (m, from the static
    position, 0 .. 6 σ_s with σ_s the RMS strut travel of the recalibrated model: at 6 σ_s a side is
    never reached, so one-sided stops are inside), and the stop's stiffness against the
    suspension spring, ratio = k_stop/c2 (0 .. 50; 0: no stop). Jounce bumpers of passenger cars
    engage after some tens of mm and reach several to tens of times the coil rate near full
    compression; a rebound stop or a rig's end stop is stiffer still, up to a hard stop that 50 × c2
    approximates for this model (assumption: no single source; the order of the values in
    Gillespie 1992 and Dixon 2007).
    """

    id = "bump_stop"
    terms_use_params = False
    summary = "the suspension travel meets a stop: stiffness rises beyond a travel"
    params = (
        Param("compression_clearance", "m", 0.0, 1.0),
        Param("extension_clearance", "m", 0.0, 1.0),
        Param("stiffness_ratio", "", 0.0, 50.0, magnitude=True),
    )
    per_sample = True
    FAR = 6.0  # RMS travels: beyond it a side is never reached

    def prepare(self, data, params):
        travel, _ = _strut_motion(data, params)
        return {"travel": float(np.std(travel)) or 1e-3}

    def bounds(self, ctx, data):
        far = self.FAR * ctx["travel"]
        return [(0.0, far), (0.0, far), (0.0, 50.0)]

    def neutral(self, data):
        return np.zeros(3)

    # Start clearances (RMS travels of the recalibrated model) and stiffness ratios, both sides and
    # each side alone. The fit error is sharp in them (a stop passed often moves the whole
    # trajectory after it), so a stop is found from a start near it only: one passed 0.5 % of the
    # time lies near 3 travels (session 22), one the linear car passes 20 % of the time each way
    # near 0.7 (session 23: from starts of 1 travel and more such generator records were fitted at
    # ratios of 2-6 for 10, x2 67-85 % against the truth's 99 %; with the close starts, 3 of 4 at
    # the truth).
    CLOSE_TRAVELS = (0.5, 0.75)
    CLOSE_RATIOS = (3.0, 10.0, 30.0)

    def starts(self, ctx, data):
        s, far = ctx["travel"], self.FAR * ctx["travel"]
        out = [np.array([far, far, 0.0])]
        for k in (1.0, 2.0):
            for ratio in (5.0, 20.0):
                out += [np.array([k * s, k * s, ratio]), np.array([k * s, far, ratio]),
                        np.array([far, k * s, ratio])]
        out += [np.array([k * s, k * s, 10.0]) for k in (1.5, 3.0)]
        out += [np.array([k * s, k * s, ratio]) for k in self.CLOSE_TRAVELS for ratio in self.CLOSE_RATIOS]
        return out

    def terms(self, params, data, theta, ctx=None):
        if float(theta[2]) == 0.0:
            return Terms()
        return Terms(forces=(BumpStop(float(theta[0]), float(theta[1]), float(theta[2])),))

    def describe(self, data, theta):
        return {"compression_clearance_mm": round(float(theta[0]) * 1e3, 3),
                "extension_clearance_mm": round(float(theta[1]) * 1e3, 3),
                "stiffness_ratio": round(float(theta[2]), 3)}

    def signature(self, data, residual, prediction, params=None, theta=None):
        travel = (np.asarray(prediction, float)[:, 0] - np.asarray(prediction, float)[:, 1]) * 1e3
        return sg.residual_against("residual_vs_strut_travel", travel, residual,
                                   "predicted strut travel x1 − x2", "mm")
