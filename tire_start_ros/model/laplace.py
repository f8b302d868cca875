"""The seed's Laplace-domain solution (eqs. 4-7), generalised to road and actuator inputs.

With P1(s) = m1 s^2 + (k1+k2) s + c1 + c2, P2(s) = m2 s^2 + k2 s + c2, Q(s) = k2 s + c2, the
characteristic polynomial is B(s) = P1 P2 - Q^2 (the denominator of eqs. 5-6). Solving eq. 4 with
the inputs of contract §1 gives, for each output i and input u, X_i(s) = A_iu(s) / B(s) * U(s):

    X1/F  = P2            X1/zr = P2 (k1 s + c1)        X1/Fa = -m2 s^2
    X2/F  = Q             X2/zr = Q  (k1 s + c1)        X2/Fa = m1 s^2 + k1 s + c1

(X1/F and X2/F are the seed's eqs. 5 and 6). All are strictly proper, so each kernel
K_iu(t) = sum_j A_iu(s_j) / B'(s_j) * exp(s_j t) (eq. 7, the second expansion theorem) is a
regular function with no impulse at t = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as P

from tire_start_ros.model.params import QuarterCarParams

OUTPUTS = ("x1", "x2")
INPUTS = ("force", "road_height", "actuator_force")

# Two poles closer than this (relative to their size) make 1/B'(s_j) amplify rounding by the
# inverse of the gap; below it the residue form is not used (see :func:`poles_are_distinct`).
REPEATED_POLE_TOLERANCE = 1e-6


def _poly(*coeffs_high_first: float) -> np.ndarray:
    """Coefficients in numpy.polynomial order (lowest power first)."""
    return np.array(coeffs_high_first[::-1], dtype=float)


def characteristic_polynomial(p: QuarterCarParams) -> np.ndarray:
    """B(s) = P1(s) P2(s) - Q(s)^2, lowest power first."""
    P1 = _poly(p.m1, p.k1 + p.k2, p.c1 + p.c2)
    P2 = _poly(p.m2, p.k2, p.c2)
    Q = _poly(p.k2, p.c2)
    return P.polysub(P.polymul(P1, P2), P.polymul(Q, Q))


def numerators(p: QuarterCarParams) -> dict[tuple[str, str], np.ndarray]:
    """A_iu(s) for each (output, input), lowest power first."""
    P1 = _poly(p.m1, p.k1 + p.k2, p.c1 + p.c2)
    P2 = _poly(p.m2, p.k2, p.c2)
    Q = _poly(p.k2, p.c2)
    tire = _poly(p.k1, p.c1)
    return {
        ("x1", "force"): P2,
        ("x2", "force"): Q,
        ("x1", "road_height"): P.polymul(P2, tire),
        ("x2", "road_height"): P.polymul(Q, tire),
        ("x1", "actuator_force"): P.polysub(Q, P2),  # = -m2 s^2
        ("x2", "actuator_force"): P.polysub(P1, Q),  # = m1 s^2 + k1 s + c1
    }


def transfer_function(
    p: QuarterCarParams, output: str = "x1", input: str = "force"
) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) highest power first, as ``scipy.signal.TransferFunction`` takes them."""
    num = numerators(p)[(output, input)]
    return np.trim_zeros(num[::-1], "f"), characteristic_polynomial(p)[::-1]


def poles(p: QuarterCarParams) -> np.ndarray:
    """The four roots s_j of B(s), sorted by |s| (body mode first, then wheel hop)."""
    roots = np.roots(characteristic_polynomial(p)[::-1])
    return roots[np.lexsort((roots.imag, np.abs(roots)))]


def poles_are_distinct(s: np.ndarray, tol: float = REPEATED_POLE_TOLERANCE) -> bool:
    """True when no two poles lie within ``tol`` of each other, relative to their magnitude."""
    for i in range(len(s)):
        for j in range(i + 1, len(s)):
            scale = max(abs(s[i]), abs(s[j]), 1e-300)
            if abs(s[i] - s[j]) < tol * scale:
                return False
    return True


def residues(p: QuarterCarParams, s: np.ndarray | None = None) -> dict[tuple[str, str], np.ndarray]:
    """r_j = A_iu(s_j) / B'(s_j) for each (output, input): the weights of the kernel's exponentials.

    Raises ValueError for (near-)repeated poles, where B'(s_j) -> 0; callers then use the
    matrix-exponential kernel (:class:`tire_start_ros.model.kernels.Kernel` does this itself).
    """
    s = poles(p) if s is None else s
    if not poles_are_distinct(s):
        raise ValueError("poles are (nearly) repeated: residues A(s_j)/B'(s_j) are undefined")
    dB_at = np.polyval(P.polyder(characteristic_polynomial(p))[::-1], s)
    return {key: np.polyval(num[::-1], s) / dB_at for key, num in numerators(p).items()}


@dataclass(frozen=True)
class Mode:
    """One oscillation mode from a complex-conjugate pole pair s = -zeta*wn +/- i*wd."""

    natural_frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float

    @property
    def period_s(self) -> float:
        return 1.0 / self.damped_frequency_hz if self.damped_frequency_hz > 0 else float("inf")


def modes(p: QuarterCarParams) -> list[Mode]:
    """The body and wheel-hop modes (slowest first) from the poles with positive imaginary part.

    An overdamped pair (two real poles) is reported as one mode with zero damped frequency.
    """
    s = poles(p)
    out: list[Mode] = []
    upper = [z for z in s if z.imag > 1e-12 * abs(z)]
    for z in upper:
        wn = abs(z)
        out.append(Mode(wn / (2 * np.pi), z.imag / (2 * np.pi), -z.real / wn))
    real = sorted((z.real for z in s if abs(z.imag) <= 1e-12 * abs(z)), key=abs)
    for a, b in zip(real[::2], real[1::2], strict=False):
        wn = float(np.sqrt(a * b))
        out.append(Mode(wn / (2 * np.pi), 0.0, -(a + b) / (2 * wn)))
    return sorted(out, key=lambda m: m.natural_frequency_hz)
