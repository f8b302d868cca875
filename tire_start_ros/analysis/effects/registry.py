"""The effects the diagnosis tries, by id (contract §5), and the causes it can name."""

from __future__ import annotations

from tire_start_ros.analysis.effects.base import Effect
from tire_start_ros.analysis.effects.calibration import InputGainEffect, SensorGainEffect
from tire_start_ros.analysis.effects.coefficients import SpeedDampingEffect, TireWarmupEffect
from tire_start_ros.analysis.effects.nonlinear import (
    DamperFrictionEffect,
    ProgressiveStiffnessEffect,
    TireLiftoffEffect,
)
from tire_start_ros.analysis.effects.signals import FlatSpotEffect, SensorDelayEffect
from tire_start_ros.analysis.effects.strut import BumpStopEffect, DamperAsymmetryEffect

EFFECTS: tuple[Effect, ...] = (
    TireWarmupEffect(),
    SpeedDampingEffect(),
    ProgressiveStiffnessEffect(),
    TireLiftoffEffect(),
    FlatSpotEffect(),
    SensorDelayEffect(),
    DamperFrictionEffect(),
    DamperAsymmetryEffect(),
    BumpStopEffect(),
    InputGainEffect(),
    SensorGainEffect(),
)
EFFECT_IDS: tuple[str, ...] = tuple(e.id for e in EFFECTS)
# `unexplained` after the effects: the diagnosis's choose step names it when structure remains
# that no candidate, alone or together, explains (contract §5).
ALL_CAUSES: tuple[str, ...] = ("none", "parameter_mismatch", *EFFECT_IDS, "unexplained")


def get_effect(effect_id: str) -> Effect:
    for e in EFFECTS:
        if e.id == effect_id:
            return e
    raise KeyError(f"unknown effect {effect_id!r} (choose from {', '.join(EFFECT_IDS)})")
