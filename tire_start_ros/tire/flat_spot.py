"""The parked flat spot: a once-per-revolution road-height dip that fades as the tire warms.

The seed's Figure 1 shows the tire after 10 h at −30 °C keeping its flattened contact patch when
driving started. We model it as a road-height input of the quarter car (contract §1, zr):

    zr(φ) = −A · ½(1 + cos(π·ψ/θ))   for |ψ| < θ,   else 0                          (F1)

ψ the revolution phase φ wrapped to (−π, π], 0 when the flat spot is in the contact patch (it
is at the start: the car was parked on it); θ = L/(2·r) the flat spot's angular half-width
for a flat of length L; φ advances by v·dt/r, so the disturbance repeats at f = v/(2π·r).

The amplitude fades with the warming (assumption, consistent with the tire-industry observation
that parking flat spots from nylon/polyester cords recover once the tire is warm):

    A = A_0 · max(0, 1 − ΔT_max / ΔT_recovery)                                      (F2)

ΔT_max the largest rise above the soaked temperature so far, so the recovery is not undone if
the tire cools again (the flat spot does not re-form while driving).

Rolling radius: unloaded radius from the ISO/ETRTO size code, R_0 = D_rim/2 + W·(aspect/100);
the dynamic rolling circumference of a radial tire is ≈ 3.05·(2 R_0) (ETRTO Standards Manual's
factor for radial passenger tires), so r = 3.05/π · R_0 = 0.9708 · R_0. For 265/70R16:
R_0 = 0.2032 + 0.1855 = 0.3887 m, r = 0.3774 m.
"""

from __future__ import annotations

import math
import re

from tire_start_ros.core.errors import ParameterError

INCH = 0.0254  # m
ETRTO_RADIAL_CIRCUMFERENCE_FACTOR = 3.05
_SIZE_CODE = re.compile(r"^\s*(\d{3})\s*/\s*(\d{2,3})\s*Z?R\s*(\d{2}(?:\.\d)?)\s*$", re.IGNORECASE)


def parse_tire_size(code: str) -> tuple[float, float, float]:
    """(section width m, aspect ratio as a fraction, rim diameter m) from e.g. ``265/70R16``."""
    match = _SIZE_CODE.match(code)
    if match is None:
        raise ParameterError(f"tire_size: expected a metric radial size like 265/70R16, got {code!r}")
    width_mm, aspect_percent, rim_inch = match.groups()
    return float(width_mm) / 1000.0, float(aspect_percent) / 100.0, float(rim_inch) * INCH


def unloaded_radius(code: str) -> float:
    """R_0 = D_rim/2 + W·aspect (m)."""
    width, aspect, rim = parse_tire_size(code)
    return rim / 2.0 + width * aspect


def rolling_radius(code: str, circumference_factor: float = ETRTO_RADIAL_CIRCUMFERENCE_FACTOR) -> float:
    """Dynamic rolling radius (m): rolling circumference factor·2R_0 / 2π."""
    return circumference_factor * 2.0 * unloaded_radius(code) / (2.0 * math.pi)


def revolution_frequency(speed_mps: float, rolling_radius_m: float) -> float:
    """Wheel revolutions per second (Hz) at speed v: v / (2π r)."""
    return speed_mps / (2.0 * math.pi * rolling_radius_m)


def remaining_fraction(max_rise: float, recovery_rise: float) -> float:
    """(F2) without A_0: 1 when cold, 0 once the tire has warmed by ``recovery_rise`` K."""
    if recovery_rise <= 0.0:
        return 0.0
    fraction = 1.0 - max_rise / recovery_rise
    return fraction if fraction > 0.0 else 0.0


def flat_spot_height(phase: float, amplitude: float, half_width: float) -> float:
    """(F1): road height (m, ≤ 0) under the tire at revolution phase ``phase`` (rad)."""
    psi = math.remainder(phase, 2.0 * math.pi)  # wraps to [−π, π]
    if amplitude == 0.0 or abs(psi) >= half_width:
        return 0.0
    return -0.5 * amplitude * (1.0 + math.cos(math.pi * psi / half_width))
