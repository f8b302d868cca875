"""The effect interface the diagnosis calls, and effects combined into one simulation.

An effect is the linear model of contract §1 plus one physical mechanism with a few parameters of
its own. It does not simulate anything itself: :meth:`Effect.terms` returns the terms it adds to
the model (a time-varying coefficient, an extra input, a force of the state, an output transform:
:mod:`tire_start_ros.model.terms`) for given parameters, and :meth:`Effect.simulate` runs them
through the one simulator of the model core (:func:`tire_start_ros.model.simulator.simulate_record`).
Beside the terms an effect has its parameters (names, units, bounds), fitting starts, the values
at which it adds only what the node's model has (:meth:`Effect.neutral`), and a signature: numbers
that show its evidence in the data (the report labels them). :class:`Combination` is an effect too:
several effects' terms in one pass, their parameter vectors concatenated.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulator import simulate_record
from tire_start_ros.model.terms import NO_TERMS, Terms


@dataclass(frozen=True)
class Param:
    """One parameter of an effect: name, unit, default bounds; ``log``: fitted in log space;
    ``magnitude``: its departure from the effect's null (:meth:`Effect.null`) is the effect's size
    (:meth:`Effect.departure_z` reads these)."""

    name: str
    unit: str
    lower: float
    upper: float
    log: bool = False
    magnitude: bool = False


class Effect:
    """Base class. Subclasses set ``id``, ``summary``, ``params`` and implement :meth:`terms`,
    :meth:`starts` and :meth:`signature`."""

    id = "none"
    summary = ""
    params: tuple[Param, ...] = ()
    # Whether the effect's terms need the simulator's per-sample loop (a force of the state or a
    # contact): a fit evaluates such an effect ~10x slower than one on the linear fast path.
    per_sample = False
    # Whether :meth:`terms` reads the six constants (``params``). False lets a fit reuse the terms
    # while only the constants move (the columns of a finite-difference Jacobian).
    terms_use_params = True
    # The constant whose level the effect's shape multiplies, when the data barely determine that
    # level without the effect (``speed_damping``: the tire damping). A fit on top of another model
    # then also starts from a scan of that level over its whole range (fit.fit_addition): from the
    # other model's level the effect has no gradient (a shape times a negligible damping).
    level_constant: str | None = None

    # Which form of the effect this is, where it has several (:meth:`variants`); "" the first.
    variant = ""

    def unavailable(self, data: Dataset) -> str | None:
        """Why the effect cannot be tested on this data (None: it can)."""
        return None

    def variants(self, data: Dataset) -> tuple[Effect, ...]:
        """The forms of the effect the diagnosis fits on ``data``, simplest first: a later one is
        its candidate only when it beats the first as an added effect would (``sensor_delay``: one
        delay of each output beside the common one). Default: this one alone."""
        return (self,)

    def from_form(self, other: Effect, data: Dataset, theta: np.ndarray) -> np.ndarray | None:
        """This form's parameters at which it equals ``other`` (another of :meth:`variants`) at
        ``theta``, where this form contains that one (the per-output delay at Δ = 0 is the common
        delay); None where it does not. A swap of forms inside a joint model starts there, so it
        never fits worse than the model it would replace."""
        return None

    def parameters(self, data: Dataset) -> tuple[Param, ...]:
        """The parameters fitted on this data (some effects drop one when a signal is measured)."""
        return self.params

    def prepare(self, data: Dataset, params: QuarterCarParams) -> dict[str, Any]:
        """Data-dependent constants computed once (scales for bounds, trajectories)."""
        return {}

    def bounds(self, ctx: dict[str, Any], data: Dataset) -> list[tuple[float, float]]:
        return [(q.lower, q.upper) for q in self.parameters(data)]

    def starts(self, ctx: dict[str, Any], data: Dataset) -> list[np.ndarray]:
        """Starting points of the fit (a small grid; the best on the fit data is refined)."""
        raise NotImplementedError

    def neutral(self, data: Dataset) -> np.ndarray:
        """The parameters at which the effect adds only what the node's model already has: the
        node's warm-up for ``tire_warmup`` and ``flat_spot`` (see there), nothing for the others."""
        return np.array([max(q.lower, 0.0) if q.lower <= 0.0 <= q.upper else q.lower
                         for q in self.parameters(data)])

    def null(self, data: Dataset) -> np.ndarray:
        """The parameters at which the effect is absent (the linear model). The same as
        :meth:`neutral` except where the node's model has the effect itself (``tire_warmup``,
        ``flat_spot``: neutral is the node's warm-up, null no warm-up)."""
        return self.neutral(data)

    def departure_z(self, data: Dataset, theta: np.ndarray, uncertainty: dict[str, float],
                    cov: np.ndarray | None = None) -> float:
        """How many σ the effect stands from its null: the max over its magnitude parameters of
        |θ − θ_null| / σ (σ the 1σ uncertainty in the parameters' units, by parameter name, as
        ``fit.effect_estimates`` returns them). 0 when no magnitude parameter has a finite σ > 0
        (an undetermined size is no evidence). The diagnosis names an effect only above 2.
        ``cov``: θ's covariance (``fit.effect_covariance``), for effects whose size the data
        determine only in a combination of parameters (``input_gain``); unused here."""
        ps = self.parameters(data)
        null = self.null(data)
        theta = np.asarray(theta, dtype=float)
        best = 0.0
        for j, q in enumerate(ps):
            if not q.magnitude:
                continue
            sigma = float(uncertainty.get(q.name, math.nan))
            if not (math.isfinite(sigma) and sigma > 0.0 and math.isfinite(float(theta[j]))):
                continue
            best = max(best, abs(float(theta[j]) - float(null[j])) / sigma)
        return best

    def describe(self, data: Dataset, theta: np.ndarray) -> dict[str, Any]:
        """A small dict of the effect at ``theta`` for the diagnosis's ``detail`` (e.g.
        {"delay_ms": 24.1}); default: empty."""
        return {}

    def terms(
        self, params: QuarterCarParams, data: Dataset, theta: np.ndarray, ctx: dict[str, Any] | None = None
    ) -> Terms:
        """What the effect adds to the linear model at parameters ``theta``."""
        return NO_TERMS

    def simulate(
        self, params: QuarterCarParams, data: Dataset, theta: np.ndarray, ctx: dict[str, Any] | None = None
    ) -> np.ndarray:
        """[x1, x2] (N, 2) at the samples of ``data``, from rest, inputs held per sample."""
        return simulate_record(params, data.dt, data.inputs, self.terms(params, data, theta, ctx), data.hold)

    def signature(
        self,
        data: Dataset,
        residual: np.ndarray,
        prediction: np.ndarray,
        params: QuarterCarParams | None = None,
        theta: np.ndarray | None = None,
    ) -> dict[str, Any]:
        """The evidence on the held-out data, as numbers: ``kind``, ``x``, ``y`` (optional lines
        ``y_model``, ``y_fit``, ``y_reference``), the quantities and units of x and y, and the facts
        a caption needs. No titles or labels: the report writes those."""
        raise NotImplementedError

    def record_signature(
        self, record: Dataset, params: QuarterCarParams, theta: np.ndarray, fit: Dataset | None = None
    ) -> dict[str, Any] | None:
        """Evidence over a whole record, for effects whose evidence the held-out part alone hides
        (None: :meth:`signature` on the held-out part is shown). ``fit``: the data the candidate
        was fitted on, where its parameters are defined relative to them."""
        return None


class Combination(Effect):
    """Several effects at once: their terms added into one simulation, their parameter vectors
    concatenated (names prefixed with the effect's id), their contexts kept apart."""

    def __init__(self, effects: Iterable[Effect]) -> None:
        self.effects = tuple(effects)
        if len(self.effects) < 2:
            raise ValueError("a combination needs at least two effects")
        ids = [e.id for e in self.effects]
        if len(set(ids)) != len(ids):
            raise ValueError(f"an effect appears twice in {' + '.join(ids)}")
        self.id = "+".join(ids)
        self.summary = "; ".join(e.summary for e in self.effects)
        self.params = tuple(replace(q, name=f"{e.id}.{q.name}") for e in self.effects for q in e.params)
        self.per_sample = any(e.per_sample for e in self.effects)
        self.terms_use_params = any(e.terms_use_params for e in self.effects)

    def _split(self, data: Dataset, theta: np.ndarray) -> list[np.ndarray]:
        theta = np.asarray(theta, dtype=float)
        out, k = [], 0
        for e in self.effects:
            m = len(e.parameters(data))
            out.append(theta[k : k + m])
            k += m
        if k != len(theta):
            raise ValueError(f"{self.id}: {len(theta)} parameters given, {k} expected")
        return out

    @staticmethod
    def _part(ctx: dict[str, Any] | None, i: int) -> dict[str, Any] | None:
        return None if ctx is None else ctx["parts"][i]

    def unavailable(self, data: Dataset) -> str | None:
        return next((why for e in self.effects if (why := e.unavailable(data))), None)

    def parameters(self, data: Dataset) -> tuple[Param, ...]:
        return tuple(replace(q, name=f"{e.id}.{q.name}") for e in self.effects for q in e.parameters(data))

    def prepare(self, data: Dataset, params: QuarterCarParams) -> dict[str, Any]:
        return {"parts": [e.prepare(data, params) for e in self.effects]}

    def bounds(self, ctx: dict[str, Any], data: Dataset) -> list[tuple[float, float]]:
        return [b for i, e in enumerate(self.effects) for b in e.bounds(ctx["parts"][i], data)]

    def starts(self, ctx: dict[str, Any], data: Dataset) -> list[np.ndarray]:
        """Each effect's grid with the others at their first start (not the full product)."""
        grids = [e.starts(ctx["parts"][i], data) for i, e in enumerate(self.effects)]
        first = [g[0] for g in grids]
        out = [np.concatenate(first)]
        for i, grid in enumerate(grids):
            for th in grid[1:]:
                out.append(np.concatenate([th if j == i else first[j] for j in range(len(grids))]))
        return out

    def neutral(self, data: Dataset) -> np.ndarray:
        return np.concatenate([e.neutral(data) for e in self.effects])

    def null(self, data: Dataset) -> np.ndarray:
        return np.concatenate([e.null(data) for e in self.effects])

    def departure_z(self, data: Dataset, theta: np.ndarray, uncertainty: dict[str, float],
                    cov: np.ndarray | None = None) -> float:
        """The largest of the parts' (their uncertainties by the unprefixed names, their blocks of
        ``cov``)."""
        best, k = 0.0, 0
        for e, th in zip(self.effects, self._split(data, theta), strict=True):
            prefix = f"{e.id}."
            sub = {k_[len(prefix):]: v for k_, v in uncertainty.items() if k_.startswith(prefix)}
            block = None if cov is None else cov[k : k + len(th), k : k + len(th)]
            best = max(best, e.departure_z(data, th, sub, block))
            k += len(th)
        return best

    def describe(self, data: Dataset, theta: np.ndarray) -> dict[str, Any]:
        """Every part's description by effect id."""
        thetas = self._split(data, theta)
        return {e.id: e.describe(data, th) for e, th in zip(self.effects, thetas, strict=True)}

    def terms(self, params, data, theta, ctx=None):
        total = NO_TERMS
        for i, (e, th) in enumerate(zip(self.effects, self._split(data, theta), strict=True)):
            total = total + e.terms(params, data, th, self._part(ctx, i))
        return total

    def signature(self, data, residual, prediction, params=None, theta=None):
        """Every part's signature under ``parts`` (by effect id); x, y of the first part."""
        thetas = self._split(data, theta) if theta is not None else [None] * len(self.effects)
        parts = {e.id: e.signature(data, residual, prediction, params, th)
                 for e, th in zip(self.effects, thetas, strict=True)}
        first = parts[self.effects[0].id]
        return {**first, "kind": "combination", "parts": parts}


def combined(effects: Iterable[Effect]) -> Combination:
    """The effects simulated together in one pass (an :class:`Effect` itself)."""
    return Combination(effects)
