"""The six constants of the quarter car (contract §1) and their validation.

Symbols follow the seed paper's equation (2): m1, m2 masses; c1, c2 stiffnesses; k1, k2 (the seed's
kappa1, kappa2) damping coefficients.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace


class ParameterError(ValueError):
    """A parameter value that the model cannot use. The message names the parameter."""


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
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"{f.name}: expected a number, got {value!r}")
            value = float(value)
            object.__setattr__(self, f.name, value)
            if not math.isfinite(value):
                raise ParameterError(f"{f.name}: must be finite, got {value}")
        for name in ("wheel_mass", "body_mass", "tire_stiffness", "suspension_stiffness"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f"{name}: must be > 0, got {getattr(self, name)}")
        for name in ("tire_damping", "suspension_damping"):
            if getattr(self, name) < 0.0:
                raise ParameterError(f"{name}: must be >= 0, got {getattr(self, name)}")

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
        return replace(self, tire_stiffness=tire_stiffness, tire_damping=tire_damping)


MODEL_PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(QuarterCarParams))
