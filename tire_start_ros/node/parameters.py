"""ROS parameters of suspension_node from the one parameter table (:func:`all_specs`).

Every schema entry becomes a ROS parameter with a descriptor (description with the unit, the range,
read-only for settings that cannot change while the node runs). :func:`validate` is what the
on-set-parameters callback runs: each value through ``ParamSpec.check``, the string choices, then
the merged dict through a throw-away ``RealtimeSuspension`` so cross-field problems are caught too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from tire_start_ros.config.node_parameters import READ_ONLY
from tire_start_ros.config.schema import ParamSpec, all_specs, range_text
from tire_start_ros.model.params import ParameterError
from tire_start_ros.model.realtime import RealtimeSuspension

INT64_MAX = 2**63 - 1

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    unit = "" if spec.unit in ("", "-") else f" [{spec.unit}]"
    rng = range_text(spec)
    d = ParameterDescriptor(
        name=spec.name,
        type=_TYPES[spec.kind],
        description=f"{spec.description}{unit}",
        additional_constraints=(f"range: {rng}" if rng else ""),
        read_only=spec.name in READ_ONLY,
    )
    if spec.kind is float:
        # Integers are accepted for doubles (`-p soak_hours:=10`); ParamSpec.check converts them.
        d.dynamic_typing = True
        if spec.minimum is not None or spec.maximum is not None:
            lo = -math.inf if spec.minimum is None else float(spec.minimum)
            hi = math.inf if spec.maximum is None else float(spec.maximum)
            d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif spec.kind is int and (spec.minimum is not None or spec.maximum is not None):
        lo = -INT64_MAX if spec.minimum is None else int(spec.minimum)
        hi = INT64_MAX if spec.maximum is None else int(spec.maximum)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


def declare_all(node: Any) -> dict[str, Any]:
    """Declare every schema parameter on the node; returns the values (overrides applied)."""
    specs = all_specs()
    node.declare_parameters("", [(name, spec.default, descriptor(spec)) for name, spec in specs.items()])
    return {name: node.get_parameter(name).value for name in specs}


def validate(current: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    """The merged, checked parameter dict, or ParameterError naming the parameter at fault."""
    specs = all_specs()
    merged = dict(current)
    for name, value in changes.items():
        spec = specs.get(name)
        if spec is None:
            continue  # use_sim_time and other rclpy parameters
        merged[name] = spec.check(value)
    RealtimeSuspension(merged)  # cross-field checks of the model and the warm-up (throw-away)
    return merged


__all__ = ["READ_ONLY", "ParameterError", "declare_all", "descriptor", "range_text", "validate"]
