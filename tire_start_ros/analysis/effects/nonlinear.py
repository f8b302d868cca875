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
from tire_start_ros.model.terms import (
    NO_TERMS,
    PROGRESSIVE_TIRE,
    STRUT,
    STRUT_FRICTION,
    WHEEL,
    CompiledLaw,
    Contact,
    StateForce,
    Terms,
)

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
    """c1·q_s·(b2·q² + b3·q³), q = (zr − x1)/q_s clipped to ±``CLIP``: the tire force beyond the
    linear one (the clip keeps a cubic from reversing the force far outside the fitted range; at
    q = 4 a doubling b2 = 1 already gives 5 × the linear force)."""

    channel = WHEEL
    through_tire = True
    midpoint = True
    CLIP = 4.0

    def __init__(self, quadratic: float, cubic: float) -> None:
        self.quadratic, self.cubic = float(quadratic), float(cubic)

    def substeps(self, params: QuarterCarParams, dt: float) -> int:
        """ω·h ≤ 0.5 at the wheel hop, the tire's tangent stiffness taken at q = 2 (a deep
        compression of a rough road: the held force would lag a stiffer tire)."""
        tangent = max(1.0, 1.0 + 4.0 * abs(self.quadratic) + 12.0 * abs(self.cubic))
        return max(1, int(math.ceil(math.sqrt((params.c1 * tangent + params.c2) / params.m1) * dt / 0.5)))

    def compiled(self, params: QuarterCarParams, h: float) -> CompiledLaw:
        qs = (params.m1 + params.m2) * G / params.c1
        return PROGRESSIVE_TIRE, (1.0 / qs, params.c1 * qs, self.quadratic, self.cubic, self.CLIP)


def wheel_substeps(params: QuarterCarParams, dt: float, wh: float = 0.25) -> int:
    """Substeps so that ω·h ≤ ``wh`` at the wheel hop ω = √((c1 + c2)/m1): a force held over a step
    (friction switching sign, a damping that changes with the direction) lags by half a step, and
    the wheel hop sets how fast the strut velocity reverses. 0.25 rad: the Coulomb friction of
    tests/test_effects_truth.py within ~10 % of its contribution; at the diagnosis's decimated rate
    (20 × the highest mode, ω·dt ≈ 0.31) that is 2 substeps."""
    return max(1, int(math.ceil(math.sqrt((params.c1 + params.c2) / params.m1) * dt / wh)))


class StrutFriction(StateForce):
    """Ff·tanh((v1 − v2)/v0) inside the strut, limited to μ|v1 − v2|/h (μ the reduced mass) so it
    cannot reverse the relative velocity within one step (stick), which keeps the explicit hold
    stable at any step."""

    channel = STRUT

    def __init__(self, friction_force: float, smoothing_velocity: float, steps_per_sample: int = 1) -> None:
        self.friction_force = float(friction_force)
        self.smoothing_velocity = max(float(smoothing_velocity), 1e-9)
        self.steps_per_sample = max(1, int(steps_per_sample))

    def substeps(self, params: QuarterCarParams, dt: float) -> int:
        return self.steps_per_sample

    def compiled(self, params: QuarterCarParams, h: float) -> CompiledLaw:
        mu = params.m1 * params.m2 / (params.m1 + params.m2)
        return STRUT_FRICTION, (self.friction_force, self.smoothing_velocity, mu / h)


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
    (m1 + m2)·g/c1 the static compression of a linear tire. Parameters b2, b3 (dimensionless).
    A power-law tire F ∝ Q^n about its static deflection Q_s = n·q_s has b2 = (n − 1)/(2n)
    (n ≈ 1.3–1.5 for pneumatic tires: b2 ≈ 0.12–0.17; assumption).

    Range: at one static deflection beyond static (q = q_s) the force is c1·q_s·(1 + b2 + b3), so
    b2 ∈ [−0.5, 1] with b3 ∈ [−0.5, 0.5] reaches a doubling of the linear force there (b2 + b3 = 1:
    a tire that stiffens strongly, a rig's rubber pad) and a softening to half (a tire whose
    sidewall buckles; assumption, rare); the clip of q at ±4 q_s covers it. A quadratic alone
    beyond b2 = 0.5 has a negative tangent stiffness in extension (q < −q_s/(2 b2)): with
    b3 ≥ b2²/3 it stays positive, so the doubling of a physical tire is b2 = b3 = 0.5.
    """

    id = "progressive_stiffness"
    terms_use_params = False
    summary = "tire force grows faster than linearly with deflection"
    params = (Param("quadratic", "", -0.5, 1.0, magnitude=True),
              Param("cubic", "", -0.5, 0.5, magnitude=True))
    per_sample = True

    def starts(self, ctx, data):
        return [np.array([b, 0.0]) for b in (0.0, -0.2, 0.2, 0.5, 1.0)] + [np.array([0.3, 0.3])]

    def describe(self, data, theta):
        b2, b3 = float(theta[0]), float(theta[1])
        return {"quadratic": round(b2, 4), "cubic": round(b3, 4),
                "force_ratio_at_static_deflection": round(1.0 + b2 + b3, 4)}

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
    wheel flies without tire spring and damper. Parameter: F_s (N, log-scaled).

    Range: from min(0.3 σ, W/20) to max(30 σ, 20 W), σ the RMS dynamic tire force and W = (m1 + m2)·g
    the static load of the recalibrated model: it holds a car's corner (≈ 4 kN) and a desktop rig
    (≈ 30 N) whatever the excitation, a measurement frame whose static load is not the masses'
    (a preloaded rig, a wheel on a spring plate: assumption) down to a twentieth, and at the upper
    end a tire that never lifts off. Starts: W itself and a scan in σ, where lift-off begins.
    """

    id = "tire_liftoff"
    terms_use_params = False
    summary = "the tire leaves the road: contact force cannot pull"
    params = (Param("static_load", "N", 1.0, 1e7, log=True, magnitude=True),)
    per_sample = True

    def prepare(self, data, params):
        z = linear_states(params, data.dt, data.inputs, data.hold)
        return {"sigma": float(np.std(tire_force(params, z, data.road_height))) or 1.0,
                "weight": (params.m1 + params.m2) * G}

    def bounds(self, ctx, data):
        s, w = ctx["sigma"], ctx.get("weight", ctx["sigma"])
        return [(min(0.3 * s, w / 20.0), max(30.0 * s, 20.0 * w))]

    def starts(self, ctx, data):
        out = [np.array([k * ctx["sigma"]]) for k in (29.0, 0.7, 1.0, 1.5, 2.2, 3.2)]
        if "weight" in ctx:
            out.insert(1, np.array([ctx["weight"]]))
        return out

    def neutral(self, data):
        return np.array([math.inf])  # an infinite static load never lifts off

    def departure_z(self, data, theta, uncertainty, cov=None):
        """In 1/F_s (0 at the neutral infinite load): |1/F_s| / (σ_F/F_s²) = F_s/σ_F."""
        load, sigma = float(theta[0]), float(uncertainty.get("static_load", math.nan))
        if not (math.isfinite(load) and math.isfinite(sigma) and sigma > 0.0):
            return 0.0
        return abs(load) / sigma

    def describe(self, data, theta):
        return {"static_load_n": round(float(theta[0]), 2)}

    def terms(self, params, data, theta, ctx=None):
        load = float(theta[0])
        return Terms(contact=Contact(load)) if math.isfinite(load) else NO_TERMS

    def signature(self, data, residual, prediction, params=None, theta=None):
        if params is None:
            return {}
        z = linear_states(params, data.dt, data.inputs, data.hold)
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
    """``damper_friction``: dry (Coulomb) friction Ff·sign(v1 − v2) in the strut, or a smooth one.

    Ff·tanh((v1 − v2)/v0), limited per step so it cannot reverse the relative velocity (stick),
    held over substeps of ω·h ≤ 0.25 at the wheel hop (:func:`wheel_substeps`). Parameters and
    ranges:

    * Ff (N, 0 .. 5 σ_F, σ_F the RMS strut force of the recalibrated model): seal and guide
      friction of passenger-car dampers is 20–200 N against strut forces of 1–3 kN RMS on a rough
      road (Dixon, The Shock Absorber Handbook, 2nd ed. 2007, ch. on friction; the numbers are an
      assumption of their order), a worn strut or a rig's linear bearing more: several σ_F;
    * v0 (m/s, log, 1e-4 .. max(RMS strut velocity, 2e-4)): 1e-4 m/s is Coulomb friction for
      this model (the stick limit takes over), the RMS strut velocity a friction so smooth it is
      almost a viscous damper (which the constants then share).
    """

    id = "damper_friction"
    summary = "dry friction in the strut"
    params = (Param("friction_force", "N", 0.0, 1e6, magnitude=True),
              Param("smoothing_velocity", "m/s", 1e-4, 1.0, log=True))
    per_sample = True
    COULOMB_V0 = 1e-4

    def prepare(self, data, params):
        z = linear_states(params, data.dt, data.inputs, data.hold)
        x = physical_states(params, z, data.road_height)
        rms_v = float(np.std(x[:, 1] - x[:, 3])) or 1e-3
        return {
            "rms_velocity": rms_v,
            "v0": 0.05 * rms_v,
            "sigma": float(np.std(strut_force(params, z, data.road_height))) or 1.0,
        }

    def bounds(self, ctx, data):
        return [(0.0, 5.0 * ctx["sigma"]),
                (self.COULOMB_V0, max(ctx["rms_velocity"], 2.0 * self.COULOMB_V0))]

    def starts(self, ctx, data):
        s, v = ctx["sigma"], ctx["rms_velocity"]
        smoothing = (2.0 * self.COULOMB_V0, 0.05 * v, 0.5 * v)
        grid = [np.array([k * s, v0]) for k in (0.03, 0.1, 0.3) for v0 in smoothing]
        return [np.array([0.0, 0.05 * v]), *grid]

    def terms(self, params, data, theta, ctx=None):
        if len(theta) > 1:
            v0 = float(theta[1])
        else:  # the force alone: the smoothing of the old parametrisation, 5 % of the RMS strut velocity
            v0 = (ctx if ctx is not None else self.prepare(data, params))["v0"]
        friction = StrutFriction(float(theta[0]), v0, wheel_substeps(params, data.dt))
        return Terms(forces=(friction,))

    def describe(self, data, theta):
        return {"friction_force_n": round(float(theta[0]), 2), "smoothing_velocity_mps": float(theta[1])}

    def signature(self, data, residual, prediction, params=None, theta=None):
        if params is None:
            return {}
        z = linear_states(params, data.dt, data.inputs, data.hold)
        x = physical_states(params, z, data.road_height)
        return sg.residual_against("residual_vs_strut_velocity", x[:, 1] - x[:, 3], residual,
                                   "strut relative velocity v1 − v2", "m/s")
