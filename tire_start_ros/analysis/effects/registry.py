"""The effects the diagnosis tries, by id (contract §5), and the causes it can name."""

from __future__ import annotations

from tire_start_ros.analysis.effects.base import Effect
from tire_start_ros.analysis.effects.coefficients import SpeedDampingEffect, TireWarmupEffect
from tire_start_ros.analysis.effects.nonlinear import (
    DamperFrictionEffect,
    ProgressiveStiffnessEffect,
    TireLiftoffEffect,
)
from tire_start_ros.analysis.effects.signals import FlatSpotEffect, SensorDelayEffect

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
