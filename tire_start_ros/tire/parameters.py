"""Warm-up model parameters (group ``warmup``; ``config.schema.all_specs`` collects them).

Defaults are the calibrated values (see thermal.py, pressure.py, coefficients.py, flat_spot.py
for the calibration and its sources); assumptions are marked in the descriptions.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

from tire_start_ros.core.errors import ParameterError
from tire_start_ros.core.specs import ParamSpec

G = "warmup"

WARMUP_PARAMETERS: tuple[ParamSpec, ...] = (
    # Inflation (pressure.py)
    ParamSpec("set_pressure", 0.24e6, "Pa", "gauge pressure the tire was set to (seed: 0.24 MPa)",
              1.0e4, 1.0e6, group=G),
    ParamSpec("set_temperature", 20.0, "degC", "tire air temperature when the pressure was set",
              -60.0, 60.0, group=G),
    ParamSpec("atmospheric_pressure", 101325.0, "Pa", "ambient absolute pressure (ISO 2533)",
              5.0e4, 1.1e5, group=G),
    ParamSpec("tire_volume_compliance", 7.26e-7, "1/Pa",
              "relative tire volume change per Pa of gauge pressure; calibrated to the seed's "
              "20 % cold-soak drop (0 = fixed-volume gas law)", 0.0, 5.0e-6, group=G),
    # Thermal (thermal.py)
    ParamSpec("tire_load", 7109.8, "N", "vertical wheel load, (25 + 700) kg * g (seed Table 2)",
              0.0, 1.0e5, True, group=G),
    ParamSpec("rolling_resistance_coefficient", 0.010, "1",
              "C_rr; assumption inside the 0.007-0.014 range of TRB Special Report 286",
              0.0, 0.1, group=G),
    ParamSpec("tire_heat_capacity", 3.03e4, "J/K",
              "lumped carcass+air heat capacity; calibrated (90 % of the rise in 18 min at 25 m/s)",
              0.0, 1.0e7, True, group=G),
    ParamSpec("tire_heat_loss_parked", 8.42, "W/K",
              "heat-loss conductance when parked; calibrated (cooling time constant 60 min)",
              0.0, 1.0e5, True, group=G),
    ParamSpec("tire_heat_loss_per_speed", 2.25, "W/(K*m/s)",
              "growth of the heat-loss conductance with speed; calibrated (27.5 K rise at 25 m/s)",
              0.0, 1.0e5, group=G),
    # Stiffness and damping laws (coefficients.py)
    ParamSpec("normal_tire_stiffness", 1.5e6, "N/m", "c1 at the normal state (contract assumption)",
              0.0, None, True, group=G),
    ParamSpec("normal_tire_damping", 10.0, "N*s/m", "k1 at the normal state (contract assumption)",
              0.0, None, True, group=G),
    ParamSpec("normal_tire_temperature", 20.0, "degC", "tire temperature of the normal preset",
              -60.0, 120.0, group=G),
    ParamSpec("normal_tire_pressure", 0.24e6, "Pa", "gauge pressure of the normal preset",
              0.0, 1.0e6, True, group=G),
    ParamSpec("adverse_tire_stiffness", 1.7e6, "N/m", "c1 after 10 h at -30 degC (seed Table 2)",
              0.0, None, True, group=G),
    ParamSpec("adverse_tire_damping", 12.0, "N*s/m", "k1 after 10 h at -30 degC (seed Table 2)",
              0.0, None, True, group=G),
    ParamSpec("adverse_tire_temperature", -30.0, "degC", "tire temperature of the adverse preset",
              -60.0, 120.0, group=G),
    ParamSpec("adverse_tire_pressure", 0.192e6, "Pa",
              "gauge pressure of the adverse preset: 20 % below 0.24 MPa (seed, measured)",
              0.0, 1.0e6, True, group=G),
    ParamSpec("tire_reference_state", "normal", "-",
              "the state at which tire_stiffness and tire_damping hold while warmup runs: the "
              "warm-up laws are scaled to pass through them there (normal: normal_tire_temperature "
              "and _pressure; adverse: the cold-soaked adverse state)", group=G,
              choices=("normal", "adverse")),
    ParamSpec("stiffness_pressure_share", 0.7, "1",
              "pneumatic share of c1 at the normal state (MF-Tyre PFZ1 ~ 0.7)", 0.0, 0.99, group=G),
    ParamSpec("damping_pressure_share", 0.2, "1",
              "pneumatic share of k1 at the normal state (assumption: damping changes slightly "
              "with pressure)", 0.0, 0.99, group=G),
    ParamSpec("speed_dependent_damping", False, "",
              "scale k1 with the shape of the seed's formula (1)", group=G),
    ParamSpec("damping_reference_speed", 15.0, "m/s",
              "speed at which the presets' k1 holds (assumption); formula (1) range 1-25 m/s",
              1.0, 25.0, group=G),
    ParamSpec("damping_reference_frequency", 39.0, "Hz",
              "excitation frequency for formula (1): wheel-hop sqrt(c1/m1)/(2 pi) of the normal "
              "preset; range 5-100 Hz", 5.0, 100.0, group=G),
    # Flat spot (flat_spot.py)
    ParamSpec("tire_size", "265/70R16", "", "ISO metric size code (seed: Toyota Hilux)", group=G),
    ParamSpec("rolling_circumference_factor", 3.05, "1",
              "dynamic rolling circumference / overall diameter (ETRTO, radial tires)",
              2.8, 3.1416, group=G),
    ParamSpec("flat_spot_amplitude", 0.5e-3, "m",
              "depth of the parked flat spot at the cold start (assumption)", 0.0, 0.02, group=G),
    ParamSpec("flat_spot_length", 0.18, "m",
              "length of the flat: the parked contact patch, ~ load / (pressure * tread width)",
              0.0, 0.5, True, group=G),
    ParamSpec("flat_spot_recovery_rise", 10.0, "K",
              "temperature rise above the soaked state at which the flat spot is gone (assumption)",
              0.0, 100.0, True, group=G),
)

WARMUP_PARAMETER_NAMES: tuple[str, ...] = tuple(spec.name for spec in WARMUP_PARAMETERS)


@dataclass(frozen=True)
class WarmupParams:
    """Every warm-up parameter, checked against the schema. Build with :meth:`from_values`."""

    set_pressure: float
    set_temperature: float
    atmospheric_pressure: float
    tire_volume_compliance: float
    tire_load: float
    rolling_resistance_coefficient: float
    tire_heat_capacity: float
    tire_heat_loss_parked: float
    tire_heat_loss_per_speed: float
    normal_tire_stiffness: float
    normal_tire_damping: float
    normal_tire_temperature: float
    normal_tire_pressure: float
    adverse_tire_stiffness: float
    adverse_tire_damping: float
    adverse_tire_temperature: float
    adverse_tire_pressure: float
    tire_reference_state: str
    stiffness_pressure_share: float
    damping_pressure_share: float
    speed_dependent_damping: bool
    damping_reference_speed: float
    damping_reference_frequency: float
    tire_size: str
    rolling_circumference_factor: float
    flat_spot_amplitude: float
    flat_spot_length: float
    flat_spot_recovery_rise: float

    @classmethod
    def from_values(cls, values: Mapping[str, object] | None = None) -> WarmupParams:
        """Schema defaults overridden by ``values``; each value checked, the message names it.

        Names outside the warm-up group (the quarter-car constants, node settings) are ignored,
        so the node can pass its whole parameter dict.
        """
        values = dict(values or {})
        specs = {spec.name: spec for spec in WARMUP_PARAMETERS}
        checked = {name: spec.check(values.get(name, spec.default)) for name, spec in specs.items()}
        return cls(**checked)

    def __post_init__(self) -> None:
        # the size code is read only when a tire is built (the first ambient temperature of a node):
        # checked here so that a bad one is refused when it is set, not fatal later (found from outside)
        from tire_start_ros.tire.flat_spot import parse_tire_size

        parse_tire_size(self.tire_size)
        if self.normal_tire_temperature == self.adverse_tire_temperature:
            raise ParameterError(
                "adverse_tire_temperature: must differ from normal_tire_temperature"
            )
        # The laws must pass through both presets with a positive rubber part: check it here,
        # so a bad parameter file is refused when it is read, naming the parameter.
        from tire_start_ros.tire.coefficients import CoefficientLaw

        CoefficientLaw.through_presets(
            "adverse_tire_stiffness", self.stiffness_pressure_share,
            self.normal_tire_stiffness, self.normal_tire_temperature, self.normal_tire_pressure,
            self.adverse_tire_stiffness, self.adverse_tire_temperature, self.adverse_tire_pressure,
        )  # fmt: skip
        CoefficientLaw.through_presets(
            "adverse_tire_damping", self.damping_pressure_share,
            self.normal_tire_damping, self.normal_tire_temperature, self.normal_tire_pressure,
            self.adverse_tire_damping, self.adverse_tire_temperature, self.adverse_tire_pressure,
        )  # fmt: skip

    @property
    def parked_time_constant(self) -> float:
        """τ_parked = C / G_parked (s): how fast a standing tire cools to the air (≈ 1 h calibrated)."""
        g = self.tire_heat_loss_parked
        return self.tire_heat_capacity / g if g > 0.0 else math.inf

    def scaled_to(self, tire_stiffness: float, tire_damping: float) -> WarmupParams:
        """The laws scaled so they pass through (tire_stiffness, tire_damping) at the reference state.

        Both preset anchors of each law are multiplied by one factor, so the shape (the pneumatic
        share and the cold stiffening α of (C1)) is kept and only the level moves: the user's c1 and
        k1 mean what they say at ``tire_reference_state``, and a changed value changes the output.
        """
        adverse = self.tire_reference_state == "adverse"
        c_ref = self.adverse_tire_stiffness if adverse else self.normal_tire_stiffness
        k_ref = self.adverse_tire_damping if adverse else self.normal_tire_damping
        c_scale = float(tire_stiffness) / c_ref
        if float(tire_damping) == 0.0 and k_ref > 0.0:
            raise ParameterError(
                "tire_damping: 0 N*s/m cannot set the level of the warm-up damping law (its anchors "
                "must stay > 0); set warmup false for a tire without damping, or give a small k1 > 0")
        k_scale = float(tire_damping) / k_ref if k_ref > 0.0 else 1.0
        if c_scale == 1.0 and k_scale == 1.0:
            return self
        # The reference anchors become exactly the given c1, k1, so scaling again is a no-op.
        stiffness = {"normal": self.normal_tire_stiffness * c_scale,
                     "adverse": self.adverse_tire_stiffness * c_scale}
        damping = {"normal": self.normal_tire_damping * k_scale,
                   "adverse": self.adverse_tire_damping * k_scale}
        reference = "adverse" if adverse else "normal"
        stiffness[reference] = float(tire_stiffness)
        if k_ref > 0.0:
            damping[reference] = float(tire_damping)
        anchors = {"normal_tire_stiffness": stiffness["normal"],
                   "adverse_tire_stiffness": stiffness["adverse"],
                   "normal_tire_damping": damping["normal"], "adverse_tire_damping": damping["adverse"]}
        # Only the four new anchors need checking (the rest is unchanged); __post_init__ then checks
        # the scaled laws through both presets.
        specs = {spec.name: spec for spec in WARMUP_PARAMETERS}
        return dataclasses.replace(self, **{name: specs[name].check(v) for name, v in anchors.items()})

    def as_dict(self) -> dict[str, float | bool | str]:
        return asdict(self)

    def replace(self, **changes: object) -> WarmupParams:
        """A copy with some values changed, checked like :meth:`from_values`."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ParameterError(f"unknown warm-up parameter(s): {', '.join(sorted(unknown))}")
        return WarmupParams.from_values({**self.as_dict(), **changes})
