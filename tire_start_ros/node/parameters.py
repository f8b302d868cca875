"""ROS parameters of suspension_node from the one parameter table (:func:`all_specs`).

Every schema entry becomes a ROS parameter with a descriptor (description with the unit, the range,
read-only for settings that cannot change while the node runs). Each keeps its declared type
(``dynamic_typing`` off): :func:`coerce_parameters`, the pre-set-parameters callback, turns an integer
or a numeric string given for a double into that double before rclpy checks the type (``ros2 param
set ... 1500000`` and ``ros2 param set ... 1.6e6``, which the CLI's YAML 1.1 reads as a string), and
:func:`coerce_overrides` does the same for ``-p`` and ``--params-file`` values, which do not pass
through that callback. :func:`settings_for` is what the on-set-parameters callback runs: the merged
values into typed settings (each value checked once, the cross-field checks once); the node keeps
that object and applies it in the post-set callback.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, MutableMapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.parameter import Parameter

from tire_start_ros.config.node_parameters import READ_ONLY
from tire_start_ros.config.schema import all_specs
from tire_start_ros.config.settings import Settings, settings_from_values
from tire_start_ros.core.errors import ParameterError
from tire_start_ros.core.specs import INT64_MAX, ParamSpec, range_text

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
        # Static type: integers and numeric strings become doubles before rclpy's type check
        # (coerce_parameters, coerce_overrides), so the value, `param describe` and `param dump`
        # always say double.
        if spec.minimum is not None or spec.maximum is not None:
            lo = -math.inf if spec.minimum is None else float(spec.minimum)
            hi = math.inf if spec.maximum is None else float(spec.maximum)
            d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif spec.kind is int and (spec.minimum is not None or spec.maximum is not None):
        lo = -INT64_MAX if spec.minimum is None else int(spec.minimum)
        hi = INT64_MAX if spec.maximum is None else int(spec.maximum)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


def _coerced(name: str, value: Any, spec: ParamSpec, log: Callable[[str], None]) -> Any:
    """The value in the parameter's declared type where that is exact (else unchanged), logged
    when a string was read as a number."""
    new = spec.coerce(value)
    if type(new) is not type(value) and isinstance(value, str):
        log(f"{name}: read the string {value!r} as the number {new!r} (ros2 param set/load read "
            "numbers such as 1.6e6 with YAML 1.1, which makes them strings)")
    return new


def coerce_parameters(params: list[Parameter], log: Callable[[str], None]) -> list[Parameter]:
    """The pre-set-parameters callback's work: each schema parameter in its declared type.

    What cannot be converted exactly is passed on as it is, for rclpy's type check and the
    on-set-parameters callback to refuse with a reason.
    """
    specs = all_specs()
    out = []
    for p in params:
        spec = specs.get(p.name)
        new = p.value if spec is None else _coerced(p.name, p.value, spec, log)
        out.append(p if type(new) is type(p.value) else Parameter(p.name, value=new))
    return out


def coerce_overrides(overrides: MutableMapping[str, Parameter], log: Callable[[str], None]) -> None:
    """The same conversion for start-up values (``-p``, ``--params-file``, ``parameter_overrides``).

    rclpy applies these in ``declare_parameters`` without the pre-set callback, and with static
    types it would refuse ``-p soak_hours:=10`` or ``tire_damping: 10`` in a file; it keeps them in
    ``Node._parameter_overrides`` (name -> Parameter), which this rewrites in place.
    """
    specs = all_specs()
    for name, p in list(overrides.items()):
        spec = specs.get(name)
        if spec is not None:
            new = _coerced(name, p.value, spec, log)
            if type(new) is not type(p.value):
                overrides[name] = Parameter(name, value=new)


def refusal_reason(name: str, value: Any) -> str | None:
    """The schema's reason (naming the parameter) for a value it refuses; None if it accepts it
    or the parameter is not one of the schema's."""
    spec = all_specs().get(name)
    if spec is None:
        return None
    try:
        spec.check(value)
    except ParameterError as exc:
        return str(exc)
    return None


def declare_all(node: Any) -> dict[str, Any]:
    """Declare every schema parameter on the node; returns the values (overrides applied)."""
    specs = all_specs()
    coerce_overrides(node._parameter_overrides, node.get_logger().info)  # noqa: SLF001 - see there
    node.declare_parameters("", [(name, spec.default, descriptor(spec)) for name, spec in specs.items()])
    return {name: node.get_parameter(name).value for name in specs}


def settings_for(current: Mapping[str, Any], changes: Mapping[str, Any]) -> Settings:
    """The typed settings after ``changes`` (names outside the table, use_sim_time say, ignored).

    Each value is checked once and the cross-field checks run once, in
    :func:`~tire_start_ros.config.settings.settings_from_values`; the object is what the node then
    applies (no throw-away model). Raises ParameterError naming the parameter at fault.
    """
    return settings_from_values({**current, **changes})


__all__ = ["READ_ONLY", "ParameterError", "coerce_overrides", "coerce_parameters", "declare_all",
           "descriptor", "range_text", "refusal_reason", "settings_for"]
