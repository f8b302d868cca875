"""The six constants of the quarter car (contract §1) and their validation.

Symbols follow the seed paper's equation (2): m1, m2 masses; c1, c2 stiffnesses; k1, k2 (the seed's
kappa1, kappa2) damping coefficients.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from tire_start_ros.core.errors import ParameterError
from tire_start_ros.core.specs import ParamSpec

# Fastest mode accepted, rad/s (see QuarterCarParams._check_time_scales).
MAX_RATE = 2.5e7
_MAX_RATE_SQ = MAX_RATE**2
# Largest constant accepted, SI units (kg, N/m, N*s/m): products of four stay far from overflow.
MAX_MAGNITUDE = 1e15
# The fields of QuarterCarParams in order (checked below the class).
_FIELD_NAMES = ("wheel_mass", "body_mass", "tire_stiffness", "suspension_stiffness", "tire_damping",
                "suspension_damping")


@dataclass(frozen=True)
class QuarterCarParams:
    """Physical constants of the two-mass suspension, SI units.

    wheel_mass (m1, kg), body_mass (m2, kg), tire_stiffness (c1, N/m),
    suspension_stiffness (c2, N/m), tire_damping (k1, N*s/m), suspension_damping (k2, N*s/m).
    """

    wheel_mass: float
    body_mass: float
    tire_stiffness: float
    suspension_stiffness: float
    tire_damping: float
    suspension_damping: float

    def __post_init__(self) -> None:
        values = (self.wheel_mass, self.body_mass, self.tire_stiffness, self.suspension_stiffness,
                  self.tire_damping, self.suspension_damping)
        m1, m2, c1, c2, k1, k2 = values
        # A fit builds tens of thousands: plain floats in range pass with one test, the rest
        # (another type, out of range, NaN) go through the checks below that name the field.
        if (all(type(v) is float for v in values) and 0.0 < m1 <= MAX_MAGNITUDE and 0.0 < m2 <= MAX_MAGNITUDE
                and 0.0 < c1 <= MAX_MAGNITUDE and 0.0 < c2 <= MAX_MAGNITUDE and 0.0 <= k1 <= MAX_MAGNITUDE
                and 0.0 <= k2 <= MAX_MAGNITUDE):
            self._check_time_scales()
            return
        for name in _FIELD_NAMES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"{name}: expected a number, got {value!r}")
            value = float(value)
            object.__setattr__(self, name, value)
            if not math.isfinite(value):
                raise ParameterError(f"{name}: must be finite, got {value}")
        for name in ("wheel_mass", "body_mass", "tire_stiffness", "suspension_stiffness"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f"{name}: must be > 0, got {getattr(self, name)}")
        for name in ("tire_damping", "suspension_damping"):
            if getattr(self, name) < 0.0:
                raise ParameterError(f"{name}: must be >= 0, got {getattr(self, name)}")
        for name in _FIELD_NAMES:
            if getattr(self, name) > MAX_MAGNITUDE:
                raise ParameterError(f"{name}: {getattr(self, name):g} is beyond {MAX_MAGNITUDE:g} in SI "
                                     "units: not a physical suspension; check the units")
        self._check_time_scales()

    def _check_time_scales(self) -> None:
        """Refuse constants whose fastest mode no suspension has (and no float survives).

        Each rate below bounds a pole's magnitude: sqrt((c1 + c2)/m1) and sqrt(c2/m2) the natural
        frequencies, (k1 + k2)/m1 and k2/m2 the damping rates (rad/s). A car's wheel hop is near
        250 rad/s; MAX_RATE is 1e5 times that. Beyond it the constants are a unit error (grams
        for kilograms, say), and the characteristic polynomial overflows long before 1e300.
        """
        m1, m2, c1, c2, k1, k2 = (self.wheel_mass, self.body_mass, self.tire_stiffness,
                                  self.suspension_stiffness, self.tire_damping, self.suspension_damping)
        inside = 1.0 - 1e-9  # clearly inside the limit: no need for the exact test below (a fit asks often)
        if (c1 + c2 <= _MAX_RATE_SQ * m1 * inside and c2 <= _MAX_RATE_SQ * m2 * inside
                and k1 + k2 <= MAX_RATE * m1 * inside and k2 <= MAX_RATE * m2 * inside):
            return
        rates = {
            "wheel_mass, tire_stiffness, suspension_stiffness": math.sqrt(
                (c1 + c2) / m1) if m1 > 0 else math.inf,
            "body_mass, suspension_stiffness": math.sqrt(c2 / m2),
            "wheel_mass, tire_damping, suspension_damping": (k1 + k2) / m1,
            "body_mass, suspension_damping": k2 / m2,
        }
        for names, rate in rates.items():
            if not rate <= MAX_RATE:  # also catches inf and nan
                raise ParameterError(
                    f"{names}: these constants give a mode of {rate:.3g} rad/s (limit {MAX_RATE:.3g}): "
                    "not a physical suspension; check the units")

    # Short aliases for the equations only (the seed's symbols).
    @property
    def m1(self) -> float:
        return self.wheel_mass

    @property
    def m2(self) -> float:
        return self.body_mass

    @property
    def c1(self) -> float:
        return self.tire_stiffness

    @property
    def c2(self) -> float:
        return self.suspension_stiffness

    @property
    def k1(self) -> float:
        return self.tire_damping

    @property
    def k2(self) -> float:
        return self.suspension_damping

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def with_tire(self, tire_stiffness: float, tire_damping: float) -> QuarterCarParams:
        """The same car with other tire coefficients (what the warm-up model changes)."""
        return QuarterCarParams(self.wheel_mass, self.body_mass, tire_stiffness, self.suspension_stiffness,
                                tire_damping, self.suspension_damping)


MODEL_PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(QuarterCarParams))
assert MODEL_PARAMETER_NAMES == _FIELD_NAMES

# The six constants' outside (contract §1); defaults are the normal (warm) preset,
# msg_config/normal.yaml. config.schema.all_specs collects this list.
MODEL_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("wheel_mass", 25.0, "kg", "m1: unsprung mass (wheel)", 0.0, None, True),
    ParamSpec("body_mass", 700.0, "kg", "m2: sprung mass per wheel", 0.0, None, True),
    ParamSpec("tire_stiffness", 1.5e6, "N/m", "c1: tire radial stiffness; with warmup on, c1 at "
              "tire_reference_state (the warm-up law is scaled through it)", 0.0, None, True),
    ParamSpec("suspension_stiffness", 2.2e4, "N/m", "c2: suspension spring", 0.0, None, True),
    ParamSpec("tire_damping", 10.0, "N*s/m", "k1: tire damping (the seed's kappa1); with warmup "
              "on, k1 at tire_reference_state (the law is scaled through it)", 0.0),
    ParamSpec("suspension_damping", 2.0e3, "N*s/m", "k2: suspension damper (kappa2)", 0.0),
)
assert tuple(spec.name for spec in MODEL_PARAMETERS) == MODEL_PARAMETER_NAMES
