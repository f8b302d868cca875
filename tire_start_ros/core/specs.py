"""A parameter's outside (name, default, unit, range, meaning) and its one validation.

Each layer defines its own list of specs (the six constants in ``model/params.py``, the warm-up
settings in ``tire/parameters.py``, the node's in ``config/node_parameters.py``);
``config.schema.all_specs`` collects them.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from tire_start_ros.core.errors import ParameterError

# A number as text: what YAML 1.2 (and ROS's own parameter parser) reads as a number, ASCII only.
_NUMBER_TEXT = re.compile(r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?")
_INTEGER_TEXT = re.compile(r"[-+]?[0-9]+")
INT64_MAX = 2**63 - 1


def number_from_text(text: str) -> int | float | None:
    """The finite number a string spells (``1.6e6``, ``-5``, ``2500.``), else None.

    ``ros2 param set`` and ``ros2 param load`` read values with PyYAML (YAML 1.1), which makes
    ``1.6e6`` (no dot, or no exponent sign) a string; this reads it as the number it is.
    """
    if _INTEGER_TEXT.fullmatch(text):
        return int(text)
    if _NUMBER_TEXT.fullmatch(text):
        value = float(text)
        return value if math.isfinite(value) else None
    return None


@dataclass(frozen=True)
class ParamSpec:
    """A parameter's outside: what it is called, what it means and which values it accepts."""

    name: str
    default: float | int | bool | str
    unit: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    group: str = "model"
    choices: tuple[str, ...] = ()  # the allowed values of a string setting (empty: any string)

    @property
    def kind(self) -> type:
        return type(self.default)

    def coerce(self, value: object) -> object:
        """The value in this parameter's type where that is exact, else the value unchanged.

        A double parameter takes an integer (``-p soak_hours:=10``) or a string that spells a finite
        number (``'1.6e6'`` from ``ros2 param set``); an integer parameter takes an integral double
        or integer text. Anything else is left for :meth:`check` to refuse with its reason.
        """
        kind = self.kind
        if kind not in (int, float) or isinstance(value, bool):
            return value
        number = number_from_text(value) if isinstance(value, str) else value
        if kind is float and isinstance(number, (int, float)):
            try:
                return float(number)
            except OverflowError:  # an integer beyond the doubles: check() refuses it
                return value
        if kind is int:
            if isinstance(number, int):
                return number
            if isinstance(number, float) and number.is_integer() and abs(number) <= INT64_MAX:
                return int(number)
        return value

    def check(self, value: object) -> float | int | bool | str:
        """Return the value converted to this parameter's type, or raise naming the problem."""
        kind = self.kind
        value = self.coerce(value)
        if kind is int and isinstance(value, str) and number_from_text(value) is not None:
            value = number_from_text(value)  # '1.5' for an integer: "expected an integer" below
        if kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"{self.name}: expected true or false, got {value!r}")
            return value
        if kind is str:
            if not isinstance(value, str):
                raise ParameterError(f"{self.name}: expected a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ParameterError(f"{self.name}: must be one of {', '.join(self.choices)}, got {value!r}")
            return value
        unit = "" if self.unit in ("", "-") else f" {self.unit}"  # "-": a pure number
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            in_unit = f" ({self.unit})" if unit else ""
            raise ParameterError(f"{self.name}: expected a number{in_unit}, got {value!r}")
        if kind is int:
            if isinstance(value, float) and not value.is_integer():
                raise ParameterError(f"{self.name}: expected an integer, got {value!r}")
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(f"{self.name}: must be finite, got {value}")
        if self.minimum is not None:
            if self.exclusive_minimum and value <= self.minimum:
                raise ParameterError(f"{self.name}: must be > {self.minimum:g}{unit}, got {value}")
            if value < self.minimum:
                raise ParameterError(f"{self.name}: must be >= {self.minimum:g}{unit}, got {value}")
        if self.maximum is not None and value > self.maximum:
            raise ParameterError(f"{self.name}: must be <= {self.maximum:g}{unit}, got {value}")
        return value


def range_text(spec: ParamSpec, separator: str = " | ") -> str:
    """``> 0``, ``0 <= x <= 60``, ``a | b`` (choices), or "" for an unbounded value."""
    if spec.choices:
        return separator.join(spec.choices)
    lo, hi = spec.minimum, spec.maximum
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f"{'>' if spec.exclusive_minimum else '>='} {lo:g}"
    if lo is None:
        return f"<= {hi:g}"
    return f"{lo:g} {'<' if spec.exclusive_minimum else '<='} x <= {hi:g}"
