"""The effect library: extensions of the constant-coefficient quarter car (contract §1, §5).

Every effect is the linear model of contract §1 plus one physical mechanism with a few parameters
of its own: a small object (:mod:`.base`) that returns the *terms* it adds to the model for given
parameters, simulated by the model core's one simulator (:mod:`tire_start_ros.model.simulator`).

* :mod:`.coefficients`: ``tire_warmup``, ``speed_damping`` (c1(t), k1(t) over segments);
* :mod:`.nonlinear`: ``progressive_stiffness``, ``tire_liftoff``, ``damper_friction`` (forces of
  the state, per sample);
* :mod:`.signals`: ``flat_spot`` (an extra road input), ``sensor_delay`` (an output delay, either
  sign);
* :mod:`.strut`: ``damper_asymmetry``, ``bump_stop`` (strut forces of the state, per sample);
* :mod:`.calibration`: ``input_gain``, ``sensor_gain`` (the measurement chain, linear);
* :mod:`.tire_track`: the tire's trajectory over a record (the node's schedule and the fit's);
* :mod:`.signatures`: the helpers of the evidence; :mod:`.registry`: ``EFFECTS``, ``get_effect``.

Several effects simulate together in one pass: ``combined([a, b])`` is an Effect too. Effects that
need a signal the data lack (speed, ambient temperature or TPMS) report why in
:meth:`Effect.unavailable`, and the diagnosis skips them with a note.
"""

from tire_start_ros.analysis.effects.base import Combination, Effect, Param, combined
from tire_start_ros.analysis.effects.calibration import InputGainEffect, SensorGainEffect
from tire_start_ros.analysis.effects.coefficients import (
    SPEED_EXPONENT,
    SpeedDampingEffect,
    TireWarmupEffect,
    segments,
    uniform_segments,
)
from tire_start_ros.analysis.effects.nonlinear import (
    DamperFrictionEffect,
    G,
    ProgressiveStiffnessEffect,
    TireLiftoffEffect,
    friction_outputs,
    liftoff_outputs,
    strut_force,
    tire_force,
)
from tire_start_ros.analysis.effects.registry import ALL_CAUSES, EFFECT_IDS, EFFECTS, get_effect
from tire_start_ros.analysis.effects.signals import FlatSpotEffect, SensorDelayEffect
from tire_start_ros.analysis.effects.strut import (
    AsymmetricDamping,
    BumpStop,
    BumpStopEffect,
    DamperAsymmetryEffect,
)
from tire_start_ros.analysis.effects.tire_track import (
    flat_spot_profile,
    node_trajectory,
    warmup_trajectory,
    wheel_revolution_hz,
)
from tire_start_ros.model.simulator import linear_outputs, linear_states, physical_states

__all__ = [
    "ALL_CAUSES", "EFFECTS", "EFFECT_IDS", "G", "SPEED_EXPONENT", "AsymmetricDamping", "BumpStop",
    "BumpStopEffect", "Combination", "DamperAsymmetryEffect", "DamperFrictionEffect",
    "Effect", "FlatSpotEffect", "InputGainEffect", "Param", "ProgressiveStiffnessEffect",
    "SensorDelayEffect", "SensorGainEffect",
    "SpeedDampingEffect", "TireLiftoffEffect", "TireWarmupEffect", "combined", "flat_spot_profile",
    "friction_outputs", "get_effect", "liftoff_outputs", "linear_outputs", "linear_states",
    "node_trajectory", "physical_states", "segments", "strut_force", "tire_force",
    "uniform_segments", "warmup_trajectory", "wheel_revolution_hz",
]
