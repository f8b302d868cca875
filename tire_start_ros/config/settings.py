"""Typed settings, built once from a flat parameter dict: what each part of the product is given.

The node, the command line and the tests hold one flat dict of schema names (ROS parameters are
flat); :func:`settings_from_values` checks every value once against its spec, runs the cross-field
checks once (the quarter car's time scales, the warm-up laws through both presets), and hands out:

- :class:`~tire_start_ros.model.params.QuarterCarParams`: the six constants;
- :class:`~tire_start_ros.tire.parameters.WarmupParams`: the warm-up settings, the laws scaled
  through c1 and k1 at ``tire_reference_state`` (so a refused scaling is refused here, when the
  values are checked, not later in the model);
- :class:`RealtimeSettings`: how the real-time model runs and what it publishes when;
- :class:`NodeSettings`: the node's transport and reporting (QoS, executor, recording), which
  the model never sees.

Validate, then apply: the node builds a :class:`Settings` in its on-set-parameters callback and
applies that same object once the change is accepted (ros2/demos ``set_parameters_callback.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from tire_start_ros.config.schema import all_specs
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES, QuarterCarParams
from tire_start_ros.tire.parameters import WARMUP_PARAMETER_NAMES, WarmupParams


@dataclass(frozen=True)
class RealtimeSettings:
    """The real-time model's settings (group ``node`` of the table; README, parameter table)."""

    warmup: bool = True  # run the tire warm-up model (false: c1, k1 constant)
    soak_hours: float = 10.0  # h parked in the first ambient temperature before the start
    coefficient_update_period: float = 0.1  # s of stamp time between c1, k1 hand-overs (0: every sample)
    max_input_gap: float = 0.5  # s: a longer wheel-force gap is counted
    output_decimation: int = 1  # publish every n-th sample
    tire_state_rate: float = 10.0  # Hz of stamp time of the tire-state topics (0: with every sample)

    @classmethod
    def from_values(cls, values: Mapping[str, Any] | None = None) -> RealtimeSettings:
        """Schema defaults overridden by ``values`` (other names ignored), each value checked."""
        return _checked(cls, values)


@dataclass(frozen=True)
class NodeSettings:
    """suspension_node's own settings: ROS transport, executor, recording and /diagnostics."""

    input_qos: str = "sensor_data"  # sensor_data | reliable | best_effort
    input_depth: int = 1000
    output_reliability: str = "reliable"  # reliable | best_effort
    output_depth: int = 10
    executor: str = "events"  # events | single_threaded
    record: str = ""  # bag path ("" = no recording)
    diagnostics_period: float = 1.0  # s, wall time
    stale_timeout: float = 1.0  # s, wall time
    max_lag: float = 0.02  # s
    frame_id: str = ""

    @classmethod
    def from_values(cls, values: Mapping[str, Any] | None = None) -> NodeSettings:
        """Schema defaults overridden by ``values`` (other names ignored), each value checked."""
        return _checked(cls, values)


REALTIME_SETTING_NAMES: tuple[str, ...] = tuple(f.name for f in fields(RealtimeSettings))
NODE_SETTING_NAMES: tuple[str, ...] = tuple(f.name for f in fields(NodeSettings))


@dataclass(frozen=True)
class Settings:
    """Everything one node (or replay) runs with, typed; ``values`` is the checked flat dict."""

    params: QuarterCarParams
    warmup: WarmupParams  # the laws already scaled through params' c1, k1 at tire_reference_state
    realtime: RealtimeSettings
    node: NodeSettings
    values: Mapping[str, Any]

    @property
    def model(self) -> tuple[QuarterCarParams, WarmupParams, RealtimeSettings]:
        """The arguments of ``RealtimeSuspension(params, warmup, settings)``: no node settings."""
        return self.params, self.warmup, self.realtime


def check_values(values: Mapping[str, Any]) -> dict[str, Any]:
    """Every schema parameter, checked once: the value given (converted to its type) or the default.

    Names outside the schema (``use_sim_time`` and other rclpy parameters) are left out. Raises
    ParameterError naming the parameter.
    """
    specs = all_specs()
    return {name: spec.check(values[name]) if name in values else spec.default
            for name, spec in specs.items()}


def settings_from_values(values: Mapping[str, Any] | None = None) -> Settings:
    """The typed settings of a flat parameter dict (missing names take the schema defaults).

    Each value is checked once; the cross-field checks run once, in the dataclasses' constructors.
    Raises ParameterError naming the parameter at fault.
    """
    checked = check_values(values or {})
    params = QuarterCarParams(**{n: checked[n] for n in MODEL_PARAMETER_NAMES})
    warmup = WarmupParams(**{n: checked[n] for n in WARMUP_PARAMETER_NAMES})
    return Settings(
        params=params,
        warmup=scaled_warmup(warmup, params, bool(checked["warmup"])),
        realtime=RealtimeSettings(**{n: checked[n] for n in REALTIME_SETTING_NAMES}),
        node=NodeSettings(**{n: checked[n] for n in NODE_SETTING_NAMES}),
        values=checked,
    )


def scaled_warmup(warmup: WarmupParams, params: QuarterCarParams, on: bool) -> WarmupParams:
    """The warm-up laws scaled through c1 and k1 (:meth:`WarmupParams.scaled_to`); with warm-up off
    and k1 = 0 (a tire without damping, the seed's constant model) unscaled: no law runs then, and
    none can be scaled to zero."""
    if not on and params.k1 == 0.0:
        return warmup
    return warmup.scaled_to(params.c1, params.k1)


def _checked(cls: type, values: Mapping[str, Any] | None) -> Any:
    specs = all_specs()
    values = values or {}
    return cls(**{f.name: specs[f.name].check(values.get(f.name, specs[f.name].default))
                  for f in fields(cls)})


def _names_match_the_table() -> None:
    """Every schema name belongs to exactly one typed object, and the defaults written here are
    the table's (checked at import, so the two cannot drift apart)."""
    specs = all_specs()
    groups = (MODEL_PARAMETER_NAMES, WARMUP_PARAMETER_NAMES, REALTIME_SETTING_NAMES, NODE_SETTING_NAMES)
    names = [n for g in groups for n in g]
    if sorted(names) != sorted(specs) or len(set(names)) != len(names):
        raise RuntimeError("the typed settings and the parameter table name different parameters")
    for cls in (RealtimeSettings, NodeSettings):
        for f in fields(cls):
            if f.default != specs[f.name].default:
                raise RuntimeError(f"{cls.__name__}.{f.name}: default {f.default!r} is not the table's")


_names_match_the_table()
