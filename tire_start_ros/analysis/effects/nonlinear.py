"""Effects that make the model nonlinear: forces of the state, evaluated per sample.

* ``progressive_stiffness``: a tire-force law (the tire stiffens with compression);
* ``tire_liftoff``: a contact that cannot pull (the wheel leaves the road);
* ``damper_friction``: a strut force law (dry friction).

Each returns a :class:`~tire_start_ros.model.terms.StateForce` or a
:class:`~tire_start_ros.model.terms.Contact`; the simulator evaluates them per (sub)step with the
exact ZOH step of the stepper, the force held over the step (a fixed point on the whole record does
not contract for liftoff or friction).
"""

from __future__ import annotations

import math

import numpy as np

from tire_start_ros.analysis.effects import signatures as sg
from tire_start_ros.analysis.effects.base import Effect, Param
from tire_start_ros.model import state_space
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulator import linear_states, physical_states, simulate_record
from tire_start_ros.model.terms import NO_TERMS, STRUT, WHEEL, Contact, ForceLaw, StateForce, Terms

G = 9.80665  # standard gravity, m/s² (ISO 80000-3)


def tire_force(p: QuarterCarParams, z: np.ndarray, zr: np.ndarray) -> np.ndarray:
    """The dynamic tire force (model/state_space.py) of internal states z from ``linear_states``."""
    x = physical_states(p, z, zr)
    return state_space.tire_force(p, x[:, 0], x[:, 1], zr)


def strut_force(p: QuarterCarParams, z: np.ndarray, zr: np.ndarray) -> np.ndarray:
    """The strut's spring + damper force of internal states z from ``linear_states``."""
    x = physical_states(p, z, zr)
    return state_space.strut_force(p, x[:, 0], x[:, 1], x[:, 2], x[:, 3])


class ProgressiveTireForce(StateForce):
    """c1·q_s·(b2·q² + b3·q³), q = (zr − x1)/q_s clipped to ±2: the tire force beyond the linear one."""

    channel = WHEEL
    through_tire = True
    midpoint = True

    def __init__(self, quadratic: float, cubic: float) -> None:
        self.quadratic, self.cubic = float(quadratic), float(cubic)

    def substeps(self, params: QuarterCarParams, dt: float) -> int:
        """ω·h ≤ 0.5 at the wheel hop."""
        return max(1, int(math.ceil(math.sqrt((params.c1 + params.c2) / params.m1) * dt / 0.5)))

    def law(self, params: QuarterCarParams, h: float) -> ForceLaw:
        qs = (params.m1 + params.m2) * G / params.c1
        inv, k, b2, b3 = 1.0 / qs, params.c1 * qs, self.quadratic, self.cubic

        def force(x1: float, v1: float, x2: float, v2: float, zr: float) -> float:
            q = (zr - x1) * inv
            q = 2.0 if q > 2.0 else (-2.0 if q < -2.0 else q)
            return k * q * q * (b2 + b3 * q)

        return force


class StrutFriction(StateForce):
    """Ff·tanh((v1 − v2)/v0) inside the strut, limited to μ|v1 − v2|/h (μ the reduced mass) so it
    cannot reverse the relative velocity within one step (stick), which keeps the explicit hold
    stable at any step."""

    channel = STRUT

    def __init__(self, friction_force: float, smoothing_velocity: float) -> None:
        self.friction_force = float(friction_force)
        self.smoothing_velocity = max(float(smoothing_velocity), 1e-9)

    def law(self, params: QuarterCarParams, h: float) -> ForceLaw:
        mu = params.m1 * params.m2 / (params.m1 + params.m2)
        ff, v0, per_speed = self.friction_force, self.smoothing_velocity, mu / h
        tanh = math.tanh

        def force(x1: float, v1: float, x2: float, v2: float, zr: float) -> float:
            vrel = v1 - v2
            fr = ff * tanh(vrel / v0)
            lim = per_speed * abs(vrel)
            return lim if fr > lim else (-lim if fr < -lim else fr)

        return force


def friction_outputs(p: QuarterCarParams, dt: float, u: np.ndarray, friction_force: float,
                     smoothing_velocity: float) -> np.ndarray:
    """[x1, x2] with dry friction in the strut (the simulator with one :class:`StrutFriction`)."""
    return simulate_record(p, dt, u, Terms(forces=(StrutFriction(friction_force, smoothing_velocity),)))


def liftoff_outputs(p: QuarterCarParams, dt: float, u: np.ndarray, static_load: float) -> np.ndarray:
    """[x1, x2] with a tire that cannot pull (the simulator with a :class:`Contact`)."""
    return simulate_record(p, dt, u, Terms(contact=Contact(static_load)))


class ProgressiveStiffnessEffect(Effect):
    """``progressive_stiffness``: the tire force grows faster than linearly with compression.

    F_tire = c1·q·(1 + b2·q/q_s + b3·q²/q_s²), q = zr − x1 the compression beyond static, q_s =
    (m1 + m2)·g/c1 the static compression of a linear tire. A power-law tire F ∝ Q^n has
    b2 = (n − 1)/2 (n ≈ 1.3–1.5 for pneumatic tires; assumption). Parameters b2, b3 (dimensionless).
    """

    id = "progressive_stiffness"
    summary = "tire force grows faster than linearly with deflection"
    params = (Param("quadratic", "", -0.8, 0.8), Param("cubic", "", -0.5, 0.5))

    def starts(self, ctx, data):
        return [np.array([b, 0.0]) for b in (0.0, -0.2, 0.2, 0.5)]

    def terms(self, params, data, theta, ctx=None):
        return Terms(forces=(ProgressiveTireForce(float(theta[0]), float(theta[1])),))

    def signature(self, data, residual, prediction, params=None, theta=None):
        e, output = sg.first_residual(residual)
        q = (data.road_height - prediction[:, 0]) * 1e3
        x, y = sg.binned(q, e, 12, "mean")
        return {
            "kind": "residual_vs_compression", "x": x, "y": y,
            "x_quantity": "predicted tire compression", "x_unit": "mm",
            "y_quantity": f"mean {output} residual", "y_unit": "m", "output": output,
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

    def neutral(self, data):
        return np.array([math.inf])  # an infinite static load never lifts off

    def terms(self, params, data, theta, ctx=None):
        load = float(theta[0])
        return Terms(contact=Contact(load)) if math.isfinite(load) else NO_TERMS

    def signature(self, data, residual, prediction, params=None, theta=None):
        if params is None:
            return {}
        z = linear_states(params, data.dt, data.inputs)
        load = float(theta[0]) if theta is not None else 0.0
        contact = (load + tire_force(params, z, data.road_height)) / 1e3
        e, output = sg.first_residual(residual)
        x, y = sg.binned(contact, e, 12, "rms")
        return {
            "kind": "residual_vs_contact_force", "x": x, "y": y,
            "x_quantity": "linear model's contact force", "x_unit": "kN",
            "y_quantity": f"RMS {output} residual", "y_unit": "m", "output": output,
            "static_load": load,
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
        x = physical_states(params, z, data.road_height)
        return {
            "v0": 0.05 * float(np.std(x[:, 1] - x[:, 3])) or 1e-3,
            "sigma": float(np.std(strut_force(params, z, data.road_height))) or 1.0,
        }

    def bounds(self, ctx, data):
        return [(0.0, 5.0 * ctx["sigma"])]

    def starts(self, ctx, data):
        return [np.array([k * ctx["sigma"]]) for k in (0.0, 0.03, 0.1, 0.3)]

    def terms(self, params, data, theta, ctx=None):
        v0 = ctx["v0"] if ctx is not None else self.prepare(data, params)["v0"]
        return Terms(forces=(StrutFriction(float(theta[0]), v0),))

    def signature(self, data, residual, prediction, params=None, theta=None):
        if params is None:
            return {}
        z = linear_states(params, data.dt, data.inputs)
        x = physical_states(params, z, data.road_height)
        e = np.asarray(residual, float)
        col = 1 if np.isfinite(e[:, 1]).any() else 0
        xs, ys = sg.binned(x[:, 1] - x[:, 3], e[:, col], 14, "mean")
        output = "x2" if col == 1 else "x1"
        return {
            "kind": "residual_vs_strut_velocity", "x": xs, "y": ys,
            "x_quantity": "strut relative velocity v1 − v2", "x_unit": "m/s",
            "y_quantity": f"mean {output} residual", "y_unit": "m", "output": output,
        }
