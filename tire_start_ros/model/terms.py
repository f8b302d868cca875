"""What a record's simulation may add to the linear quarter car: terms (model/simulator.py runs them).

The model core knows nothing of the tire model or of the analysis: a term holds numbers (arrays
per sample, constants) or a force law of the state. Inputs are the channels of contract §1's
u = [F, zr, Fa]: ``WHEEL`` (a force on the wheel, up +), ``ROAD`` (road height) and ``STRUT`` (the
actuator channel: + on the body, − on the wheel, i.e. a force inside the strut).

* :class:`Coefficients`: c1(t), k1(t) as factors on the constants, held piecewise constant over
  segments (exact ZOH per segment, positions and velocities continuous across a change);
* :class:`ExtraInput`: an additive input on a channel (linear);
* :class:`StateForce`: a force law of the state, evaluated per (sub)step and held over it (the
  exact ZOH step of the stepper, the force as an input), given as a law kind and its parameters
  (the compiled loop of model/compiled_loop.py); :class:`Contact`: the tire cannot pull;
* :class:`OutputDelay`, :class:`OutputScale`: what the sensor does to the outputs.

Terms add up (``a + b``), so several effects simulate in one pass.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tire_start_ros.model.params import QuarterCarParams

WHEEL, ROAD, STRUT = 0, 1, 2
CHANNELS = {"wheel": WHEEL, "road": ROAD, "strut": STRUT}

# A force law bound to the constants and the step: (x1, v1, x2, v2, zr) -> force (N), plain floats.
ForceLaw = Callable[[float, float, float, float, float], float]

# The law kinds of the compiled loop (their formulas: model/compiled_loop.py, whose cached machine
# code has them built in: change them there too), with the parameter vector each takes
# (StateForce.compiled):
PROGRESSIVE_TIRE = 1  # [1/q_s, c1·q_s, b2, b3, clip]: c1·q_s·q²·(b2 + b3·q), q = (zr − x1)/q_s clipped
STRUT_FRICTION = 2  # [Ff, v0, μ/h]: Ff·tanh((v1 − v2)/v0) limited to (μ/h)·|v1 − v2|
ASYMMETRIC_DAMPING = 3  # [Δk compression, Δk rebound]: Δk·(v1 − v2), by the sign of v1 − v2
BUMP_STOP = 4  # [k, s_c, s_e]: k·(s − s_c) above s_c, k·(s − s_e) below s_e, s = x1 − x2
CompiledLaw = tuple[int, tuple[float, ...]]


@dataclass(frozen=True)
class Coefficients:
    """c1(t) = c1·c1_factor[n], k1(t) = k1·k1_factor[n] (None: 1), held over segments.

    Segment j covers samples [starts[j], starts[j+1]) and holds the mean of c1(t) (at least
    1 N/m) and of k1(t) (at least 0) over them. The starts must come from the data, not from
    fitted parameters (else the simulation is a staircase in them and finite differences stall).
    """

    starts: tuple[int, ...]
    c1_factor: np.ndarray | None = None
    k1_factor: np.ndarray | None = None

    def __post_init__(self) -> None:
        starts = tuple(sorted({int(s) for s in self.starts} | {0}))
        object.__setattr__(self, "starts", starts)

    def __add__(self, other: Coefficients) -> Coefficients:
        """Both at once: the union of the segment starts, the product of the factors."""

        def product(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
            return b if a is None else a if b is None else a * b

        return Coefficients(self.starts + other.starts, product(self.c1_factor, other.c1_factor),
                            product(self.k1_factor, other.k1_factor))

    def segment_values(self, params: QuarterCarParams, n: int) -> tuple[list[int], np.ndarray, np.ndarray]:
        """The bounds (S + 1 sample indices) of the non-empty segments of an n-sample record and each
        segment's c1 and k1 (N/m, N·s/m): the numbers of :meth:`segments` without a constants
        object per segment (the simulator's batched path builds its matrices from these)."""
        bounds, c1_mean, k1_mean = self._factor_means(n)
        c1 = np.full(len(bounds), params.c1) if c1_mean is None else np.maximum(params.c1 * c1_mean, 1.0)
        k1 = np.full(len(bounds), params.k1) if k1_mean is None else np.maximum(params.k1 * k1_mean, 0.0)
        return [*bounds, n], c1, k1

    def _factor_means(self, n: int) -> tuple[list[int], np.ndarray | None, np.ndarray | None]:
        """The segment starts below n and each segment's mean factor, kept per n: they do not
        depend on the constants, which a fit varies many times over the same coefficients."""
        memo = self.__dict__.setdefault("_means", {})
        hit = memo.get(n)
        if hit is None:
            bounds = [s for s in self.starts if s < n] or [0]
            lengths = np.diff([*bounds, n])

            def mean(f: np.ndarray | None) -> np.ndarray | None:
                if f is None:
                    return None
                if len(f) < n:
                    raise ValueError(f"a coefficient factor has {len(f)} samples, the record {n}")
                return np.add.reduceat(np.asarray(f[:n], dtype=float), bounds) / lengths

            hit = memo[n] = (bounds, mean(self.c1_factor), mean(self.k1_factor))
        return hit

    def segments(self, params: QuarterCarParams, n: int) -> list[tuple[int, int, QuarterCarParams]]:
        """(start, stop, constants) of every non-empty segment of an n-sample record."""
        bounds, c1, k1 = self.segment_values(params, n)
        return [(bounds[j], bounds[j + 1], params.with_tire(float(c1[j]), float(k1[j])))
                for j in range(len(c1))]


@dataclass(frozen=True)
class ExtraInput:
    """An input added to a channel, per sample (a road-height dip, a force): linear."""

    channel: int
    values: np.ndarray


class StateForce:
    """A force law of the physical state, evaluated at the start of every (sub)step and held over
    it: the step itself stays the exact ZOH step of the linear model, the force an input of it.

    ``channel``: ``WHEEL`` (on the wheel; ``through_tire`` marks a part of the tire force, which
    vanishes while the wheel flies under :class:`Contact`) or ``STRUT`` (inside the strut).
    ``midpoint``: for smooth laws, evaluate at the state half a step ahead (the exact half step
    under the other forces and the law's own last value), so the held force is its mean over the
    step to second order; off (the value at the step's start) for laws with a kink or a limit that
    depends on the start (friction, which must not reverse the relative velocity within a step).

    A subclass gives :meth:`compiled` (a law kind of this module and its parameters: the loop runs
    as machine code) or, for a law the compiled loop does not know, :meth:`law` (the same loop
    then runs as plain Python, far slower: for tests and trials of a new law).
    """

    channel: int = STRUT
    through_tire: bool = False
    midpoint: bool = False

    def substeps(self, params: QuarterCarParams, dt: float) -> int:
        """Substeps per sample this law needs to be accurate (1: the sample step)."""
        return 1

    def compiled(self, params: QuarterCarParams, h: float) -> CompiledLaw | None:
        """(law kind, parameter vector) for steps of h seconds, or None: no compiled form."""
        return None

    def law(self, params: QuarterCarParams, h: float) -> ForceLaw:
        """The law as a plain-float function for steps of h seconds, for a law with no compiled
        form (the loop then runs as plain Python)."""
        raise NotImplementedError(f"{type(self).__name__} defines neither compiled() nor law()")


@dataclass(frozen=True)
class Contact:
    """The tire cannot pull: while static_load + c1 (zr − x1) ≤ 0 the wheel flies (no tire spring
    or damper; the dynamic tire force is then −static_load, displacements being from static
    equilibrium). A step in which the sign changes is split at the crossing (linear interpolation,
    rounded to 1/``fractions`` of the step) and finished in the other mode."""

    static_load: float
    fractions: int = 8


@dataclass(frozen=True)
class OutputDelay:
    """The outputs are the exact state at t_n − delay (s): a sensor that lags (delay > 0), or
    inputs that lag the outputs (delay < 0: the outputs lead, contract §5). ``output`` (0: x1,
    1: x2): only that output's sensor lags; None: both."""

    delay: float
    output: int | None = None


@dataclass(frozen=True)
class OutputScale:
    """Output ``output`` (0: x1, 1: x2) measured as gain·x + offset."""

    output: int
    gain: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Terms:
    """Everything a simulation adds to the linear model; ``a + b`` holds both."""

    coefficients: Coefficients | None = None
    inputs: tuple[ExtraInput, ...] = ()
    forces: tuple[StateForce, ...] = field(default=())
    contact: Contact | None = None
    outputs: tuple[OutputDelay | OutputScale, ...] = ()

    def __add__(self, other: Terms) -> Terms:
        if self.contact is not None and other.contact is not None:
            raise ValueError("two contact terms in one simulation")
        if self.coefficients is None or other.coefficients is None:
            coefficients = self.coefficients or other.coefficients
        else:
            coefficients = self.coefficients + other.coefficients
        return Terms(coefficients, self.inputs + other.inputs, self.forces + other.forces,
                     self.contact or other.contact, self.outputs + other.outputs)

    @property
    def delays(self) -> tuple[float, float]:
        """The total signed delay (s) of x1 and of x2 (several delays add)."""
        return tuple(float(sum(t.delay for t in self.outputs if isinstance(t, OutputDelay)
                               and t.output in (None, j))) for j in (0, 1))  # type: ignore[return-value]

    @property
    def per_sample(self) -> bool:
        """Whether the simulation needs the per-sample loop (a force of the state or a contact)."""
        return bool(self.forces) or self.contact is not None

    def window(self, a: int, b: int) -> Terms:
        """The terms of samples [a, b) of the record, for a simulation of that window alone (the
        per-sample arrays sliced, the coefficient segments cut at a; a segment's constants are then
        the mean over its part inside the window)."""
        coefficients = None
        if self.coefficients is not None:
            c = self.coefficients

            def cut(f: np.ndarray | None) -> np.ndarray | None:
                return None if f is None else f[a:b]

            coefficients = Coefficients(tuple(s - a for s in c.starts if a < s < b), cut(c.c1_factor),
                                        cut(c.k1_factor))
        inputs = tuple(ExtraInput(e.channel, e.values[a:b]) for e in self.inputs)
        return Terms(coefficients, inputs, self.forces, self.contact, self.outputs)


NO_TERMS = Terms()
