"""Step 2 of the diagnosis: the fits, by simulation error on the fit data.

* **Recalibration.** The six constants in log space (bounded by ``FACTOR_BOUNDS`` of the nominal
  value) plus one offset per measured output (nuisance, bounded by ±``OFFSET_BOUND`` output standard
  deviations), by ``scipy.optimize.least_squares`` with the outputs scaled by their standard
  deviation. The nominal constants with offsets only are its reference.
* **Plausibility prior.** A constant far from its nominal value is possible but not believable
  without strong evidence: each log factor has a Gaussian prior of 1σ ``PRIOR_LOG_SD`` (an
  assumption, see there). It enters the least squares as extra rows weighted so that the cost is
  the negative log posterior up to a factor (the data's noise variance and effective sample size
  from an unpenalised recalibration), and the criterion as Σ(ln factor/σ)², so an explanation that
  keeps the masses physical wins over one that needs a wheel of 0.1 kg.
* **Candidates.** Every effect fitted jointly with the six constants and the offsets. Its starts
  (a scan of the effect's own parameters) are scored three times, with the constants and offsets
  of the recalibration, the nominal constants with their offsets, and the seed model itself
  (nominal, no offsets): an effect the recalibration has partly absorbed, e.g. a delay mimicked
  by heavier masses, starts better from the nominal constants, and one whose mean the offsets
  took, e.g. a bump stop that lifts the body's mean travel, from the seed model (found by the
  sweep: three stops of 60 fitted from the offsets' start ended with the wheel and the tire
  stiffness 6-17 % low at 2.5-8x the truth's cost, and were `none` or `unexplained`). The best few
  (``GRID_STARTS``) are refined jointly, and the best of each other base too where it beats the
  recalibration's; the lowest penalised simulation error is kept.
* **Additions.** :func:`fit_addition` fits one more effect on top of a fitted model (forward
  selection): from the kept model with the new effect at its null (so never worse than the kept
  model), and warm-started from both fits; an effect with a ``level_constant`` also from a scan of
  that constant. The prior is weighed against the kept model's residual (:func:`prior_weighed_by`).
* **Uncertainty** of every fitted parameter from the Jacobian, (JᵀJ)⁻¹σ², inflated by N/N_eff for
  the residual's autocorrelation.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from tire_start_ros.analysis import stats
from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis.prepare import highest_mode_hz
from tire_start_ros.analysis.effects import Combination, Effect, combined, linear_outputs
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES, QuarterCarParams
from tire_start_ros.model.simulator import simulate_record
from tire_start_ros.model.terms import NO_TERMS

# log bounds of the recalibration: (lower factor, upper factor) of the nominal value
FACTOR_BOUNDS = {
    "wheel_mass": (0.1, 10.0),
    "body_mass": (0.1, 10.0),
    "tire_stiffness": (0.05, 20.0),
    "suspension_stiffness": (0.05, 20.0),
    "tire_damping": (0.01, 100.0),
    "suspension_damping": (0.01, 100.0),
}
OFFSET_BOUND = 5.0  # output standard deviations
TAIL_S = 0.1  # simulated beyond each fit window: the largest lead of the outputs (sensor_delay)
# The plausibility prior (assumption): 1σ of ln(fitted/nominal). Masses and springs of a car or a rig
# are known to a few tens of percent (a body's payload, a tire's pressure: 1σ of a factor 1.5); the
# dampers least (cold oil, wear; the tire's damping is barely identifiable: a factor 2.5).
PRIOR_LOG_SD = {
    "wheel_mass": math.log(1.5),
    "body_mass": math.log(1.5),
    "tire_stiffness": math.log(1.5),
    "suspension_stiffness": math.log(1.5),
    "tire_damping": math.log(2.5),
    "suspension_damping": math.log(2.5),
}
# Beyond this many σ of the prior a constant is named in a note (found from outside: a lagging damper
# was fitted with the body at 13 % of its mass and its springs alike, without a word).
IMPLAUSIBLE_SIGMAS = 3.0
# The constants a maker measures: the masses (weighed) and the springs (rated; the tire's at its
# pressure). Named causes whose final model needs one of them outside UNPHYSICAL_SIGMAS of the prior
# (its 95 % interval, 0.44-2.25 × nominal) or at a bound, pinned there by the data (UNPHYSICAL_Z of
# its own σ), are not a physical explanation: the verdict is then unexplained (run.py; found from
# outside: a damper lagging its velocity by 10 ms was named sensor_delay + sensor_gain with the body
# at 0.133 × its mass and 0.136 × its spring, 5 σ; at 5 ms, 0.35 ×, 2.6 σ). Over 95 sweep records
# and 46 outside ones (session 19) no named cause needed one beyond 0.93 σ: the threshold leaves a
# factor two. The dampers are left out (assumption): the seed's tire damping, 10 N·s/m, is a choice
# of the paper, not a measurement, and right answers fit it at 19-96 ×; a damper's oil at −30 °C is
# several times as viscous as warm.
ANCHORED = ("wheel_mass", "body_mass", "tire_stiffness", "suspension_stiffness")
UNPHYSICAL_SIGMAS = 2.0
UNPHYSICAL_Z = 3.0
N_CONSTANTS = len(MODEL_PARAMETER_NAMES)
# Joint fits run from this many of the best grid points (local minima, e.g. warm-up scale against
# heat capacity); one for the other effects.
GRID_STARTS = {"tire_warmup": 3, "flat_spot": 3}
# Function evaluations of the joint fit: effects simulated by a per-sample loop get fewer.
MAX_NFEV_JOINT = 80
MAX_NFEV_LOOP = 10
# Starts refined per fit on top of another model (fit_addition), and the levels of a scan of a
# barely determined constant (level_scan: 9 over 0.01..100x, a factor √10 apart).
ADDITION_STARTS = 2
LEVEL_SCAN_POINTS = 9
FAILED_RESIDUAL = 1e3  # the residual of a simulation that fails or diverges
# Simulations kept for reuse: a Jacobian evaluates the base point, then N_CONSTANTS columns, then the
# offsets' columns (which reuse the base point's simulation).
SIM_MEMO_SIZE = N_CONSTANTS + 4


def factor_ranges(names: list[str]) -> str:
    """The refit ranges of constants, for the reader: "0.01..100, 0.1..10" (factors of nominal)."""
    return ", ".join(f"{FACTOR_BOUNDS[n][0]:g}..{FACTOR_BOUNDS[n][1]:g}" for n in names)


@dataclass
class Model:
    """A point in the fit: the constants' log factors, the offsets, the effect's internal parameters."""

    name: str
    effect: Effect | None
    x: np.ndarray  # [log factors (6), offsets (n_out), effect internal params]
    k: int  # number of fitted parameters
    ctx: dict[str, Any] = field(default_factory=dict)
    cov: np.ndarray | None = None
    fit_seconds: float = 0.0


class Problem:
    """Parameter transforms and the simulation-error residual on the fit data."""

    def __init__(self, nominal: QuarterCarParams, fit: Dataset, outputs: list[str],
                 windows: list[tuple[int, int, int]] | None = None):
        self.nominal = nominal
        self.fit = fit
        # (simulated from, counted from, to): where the fit error is counted (prepare.fit_windows)
        self.windows = windows or [(0, 0, fit.n)]
        # the measured samples in each window (every one, or every output_every-th: Dataset)
        self.counted = [fit.measured_rows(a, b) for _, a, b in self.windows]
        self.n_rows = sum(len(c) for c in self.counted)  # residual samples per output
        self.tail = int(math.ceil(TAIL_S / fit.dt))
        self.u = fit.inputs  # (N, 3), built once: Dataset.inputs stacks the columns on every call
        self.rows = None if len(self.windows) == 1 else np.concatenate(
            [np.arange(a0, min(fit.n, b + self.tail)) for a0, _, b in self.windows])
        self.outputs = outputs
        self.cols = [0 if o == "x1" else 1 for o in outputs]
        self.ref = np.array(
            [
                max(getattr(nominal, n), 1e-6)
                if n != "tire_damping" and n != "suspension_damping"
                else (getattr(nominal, n) if getattr(nominal, n) > 0 else 1.0)
                for n in MODEL_PARAMETER_NAMES
            ]
        )
        self.lb = np.log([FACTOR_BOUNDS[n][0] for n in MODEL_PARAMETER_NAMES])
        self.ub = np.log([FACTOR_BOUNDS[n][1] for n in MODEL_PARAMETER_NAMES])
        self.y = {o: np.concatenate([np.asarray(getattr(fit, o), float)[c] for c in self.counted])
                  for o in outputs}
        self.scale = {o: float(np.std(self.y[o])) or 1.0 for o in outputs}
        self.prior_sd = np.array([PRIOR_LOG_SD[n] for n in MODEL_PARAMETER_NAMES])
        self.prior_weight = 0.0  # set by :func:`recalibrate` (0: no prior rows)
        # A finite-difference Jacobian moves one entry of x at a time: while only the constants move,
        # an effect whose terms do not read them (Effect.terms_use_params) has the same terms; while
        # only an offset moves, the simulation is the same. Both are reused (exactly the same numbers).
        self._terms_memo: tuple[Any, Any, bytes, Any] | None = None
        self._sim_memo: dict[tuple[int, int, bytes], tuple[Any, Any, np.ndarray]] = {}

    def prior_penalty(self, x: np.ndarray) -> float:
        """Σ (ln factor / σ)² of the six constants: −2 ln of the prior, up to a constant."""
        return float(np.sum((np.asarray(x[:N_CONSTANTS]) / self.prior_sd) ** 2))

    @property
    def n_out(self) -> int:
        return len(self.outputs)

    @property
    def first_effect_index(self) -> int:
        return N_CONSTANTS + self.n_out

    def params(self, x: np.ndarray) -> QuarterCarParams:
        return QuarterCarParams(*(self.ref * np.exp(np.clip(x[:6], self.lb - 1e-9, self.ub + 1e-9))).tolist())

    def effect_theta(self, effect: Effect, data: Dataset, xe: np.ndarray) -> np.ndarray:
        ps = effect.parameters(data)
        return np.array([math.exp(v) if q.log else v for v, q in zip(xe, ps, strict=True)])

    def effect_internal(self, effect: Effect, data: Dataset, theta: np.ndarray) -> np.ndarray:
        ps = effect.parameters(data)
        return np.array([math.log(max(v, 1e-300)) if q.log else v for v, q in zip(theta, ps, strict=True)])

    def effect_bounds(self, effect: Effect, ctx: dict, data: Dataset) -> tuple[np.ndarray, np.ndarray]:
        ps = effect.parameters(data)
        b = effect.bounds(ctx, data)
        lo = [math.log(lo_) if q.log else lo_ for (lo_, _), q in zip(b, ps, strict=True)]
        hi = [math.log(hi_) if q.log else hi_ for (_, hi_), q in zip(b, ps, strict=True)]
        return np.array(lo), np.array(hi)

    def constant_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the six log factors and the offsets."""
        off = np.full(self.n_out, OFFSET_BOUND)
        return np.concatenate([self.lb, -off]), np.concatenate([self.ub, off])

    def predict(self, m: Model, data: Dataset, x: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) outputs [x1, x2] of model m (at x) simulated over ``data``, offsets added.

        The effect's parameters are those of the fit data (``parameters(self.fit)``), whatever
        ``data`` is: an input absent from the fit part has no parameter in the other data either."""
        x = m.x if x is None else x
        p = self.params(x)
        if m.effect is None:
            y = linear_outputs(p, data.dt, data.inputs, data.hold)
        else:
            theta = self.effect_theta(m.effect, self.fit, x[self.first_effect_index :])
            y = m.effect.simulate(p, data, theta, m.ctx)
        return self._offset(np.array(y, float), x)

    def _offset(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        for j, o in enumerate(self.outputs):
            y[:, self.cols[j]] += x[6 + j] * self.scale[o]
        return y

    def predict_fit(self, m: Model, x: np.ndarray) -> np.ndarray:
        """(n_rows, 2) outputs of m at x on the fit windows, each window simulated alone from rest
        after its burn-in (and a tail after it, for a sensor that leads); offsets added."""
        xe = x[self.first_effect_index :]
        key = (id(m.effect), id(m.ctx), np.asarray(x[:N_CONSTANTS], float).tobytes() + xe.tobytes())
        hit = self._sim_memo.get(key)
        if hit is not None and hit[0] is m.effect and hit[1] is m.ctx:
            return self._offset(hit[2].copy(), x)
        y = self._simulate_windows(m, x, xe)
        if len(self._sim_memo) >= SIM_MEMO_SIZE:
            self._sim_memo.pop(next(iter(self._sim_memo)))
        self._sim_memo[key] = (m.effect, m.ctx, y)
        return self._offset(y.copy(), x)

    def _simulate_windows(self, m: Model, x: np.ndarray, xe: np.ndarray) -> np.ndarray:
        """(n_rows, 2) outputs of m at x on the fit windows, before the offsets."""
        p = self.params(x)
        data, n = self.fit, self.fit.n
        terms = NO_TERMS if m.effect is None else self._terms(m, p, xe)
        if len(self.windows) == 1 and self.windows[0] == (0, 0, n):  # the whole fit part, as predict()
            if m.effect is None:
                y = linear_outputs(p, data.dt, self.u, data.hold)
            else:
                y = simulate_record(p, data.dt, self.u, terms, data.hold)
            return np.array(y, float)[self.counted[0]]
        parts = []
        for (a0, _, b), rows in zip(self.windows, self.counted, strict=True):
            b1 = min(n, b + self.tail)
            y = simulate_record(p, data.dt, self.u[a0:b1], terms.window(a0, b1), data.hold)
            parts.append(np.asarray(y)[rows - a0])
        return np.concatenate(parts)

    def _terms(self, m: Model, p: QuarterCarParams, xe: np.ndarray) -> Any:
        """m's effect terms on the fit data; the last ones again when only the constants moved."""
        memo, key = self._terms_memo, xe.tobytes()
        reusable = not m.effect.terms_use_params
        if reusable and memo is not None and memo[0] is m.effect and memo[1] is m.ctx and memo[2] == key:
            return memo[3]
        terms = m.effect.terms(p, self.fit, self.effect_theta(m.effect, self.fit, xe), m.ctx)
        if reusable:
            self._terms_memo = (m.effect, m.ctx, key, terms)
        return terms

    def residual(self, m: Model, x: np.ndarray) -> np.ndarray:
        """Scaled simulation errors of every output, then the prior's rows (when weighted)."""
        prior = self.prior_weight * np.asarray(x[:N_CONSTANTS]) / self.prior_sd if self.prior_weight else ()
        try:
            y = self.predict_fit(m, x)
        except (ValueError, FloatingPointError, OverflowError, np.linalg.LinAlgError):
            return np.concatenate([np.full(len(self.outputs) * self.n_rows, FAILED_RESIDUAL), prior])
        r = np.concatenate(
            [(self.y[o] - y[:, self.cols[j]]) / self.scale[o] for j, o in enumerate(self.outputs)]
        )
        if not np.all(np.isfinite(r)):
            r = np.full_like(r, FAILED_RESIDUAL)
        return np.concatenate([r, prior]) if self.prior_weight else r

    def cost(self, m: Model, x: np.ndarray | None = None) -> float:
        return float(np.sum(self.residual(m, m.x if x is None else x) ** 2))


def solve(prob: Problem, m: Model, free: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_nfev: int) -> Model:
    """least_squares over the entries ``free`` of m.x (the others held); sets m.x, m.cov, m.fit_seconds."""
    x_all = m.x.copy()

    def fun(z: np.ndarray) -> np.ndarray:
        xx = x_all.copy()
        xx[free] = z
        return prob.residual(m, xx)

    z0 = np.clip(x_all[free], lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    t0 = time.perf_counter()
    res = least_squares(
        fun, z0, bounds=(lo, hi), method="trf", x_scale="jac", diff_step=1e-4, max_nfev=max_nfev
    )
    x_all[free] = res.x
    m.x = x_all
    m.fit_seconds += time.perf_counter() - t0
    m.cov = _covariance(prob, res, free, len(x_all))
    return m


def _covariance(prob: Problem, res: Any, free: np.ndarray, n_all: int) -> np.ndarray:
    """(JᵀJ)⁻¹σ² · N/N_eff over the free entries; NaN for the held ones."""
    J = res.jac
    dof = max(len(res.fun) - len(res.x), 1)
    s2 = 2.0 * res.cost / dof
    neff = sum(
        stats.effective_samples(res.fun[j * prob.n_rows : (j + 1) * prob.n_rows])
        for j in range(len(prob.outputs))
    )
    try:
        cov = np.linalg.pinv(J.T @ J) * s2 * (len(res.fun) / max(neff, 1.0))
    except np.linalg.LinAlgError:
        cov = np.full((len(res.x), len(res.x)), np.nan)
    full = np.full((n_all, n_all), np.nan)
    full[np.ix_(free, free)] = cov
    return full


def sd(m: Model, i: int) -> float:
    """1σ of entry i of m.x (NaN when not determined)."""
    var = m.cov[i, i] if m.cov is not None else float("nan")
    return math.sqrt(var) if np.isfinite(var) and var >= 0 else float("nan")


def nominal_model(prob: Problem) -> Model:
    """The seed's model: nominal constants, no offsets, nothing fitted."""
    return Model("nominal", None, np.zeros(prob.first_effect_index), 0)


def recalibrate(prob: Problem) -> tuple[Model, Model]:
    """(nominal constants + offsets, recalibrated constants + offsets); sets the prior's weight.

    An unpenalised recalibration first gives the noise variance s² of the scaled residual and its
    effective sample size; the prior's rows get the weight √(s²·N/N_eff), then the recalibration is
    refined with them (the cost is then s²·N/N_eff times the negative log posterior)."""
    no = prob.n_out
    offs = np.arange(N_CONSTANTS, N_CONSTANTS + no)
    nom_off = solve(
        prob,
        Model("nominal+offsets", None, np.zeros(prob.first_effect_index), no),
        offs,
        np.full(no, -OFFSET_BOUND),
        np.full(no, OFFSET_BOUND),
        50,
    )
    recal = Model("recalibrated", None, nom_off.x.copy(), prob.first_effect_index)
    lo, hi = prob.constant_bounds()
    free = np.arange(prob.first_effect_index)
    prob.prior_weight = 0.0
    recal = solve(prob, recal, free, lo, hi, 200)
    prob.prior_weight = prior_weight(prob, recal)
    return nom_off, solve(prob, recal, free, lo, hi, 100)


def prior_weight(prob: Problem, m: Model) -> float:
    """√(s²·N/N_eff) of the data rows of m's residual (see :func:`recalibrate`)."""
    r = prob.residual(m, m.x)[: prob.n_out * prob.n_rows]
    n = prob.n_rows
    neff = sum(stats.effective_samples(r[j * n : (j + 1) * n]) for j in range(prob.n_out))
    s2 = float(np.mean(r**2))
    return math.sqrt(max(s2, 1e-300) * len(r) / max(neff, 1.0))


def quick_mode_hz(nominal: QuarterCarParams, data: Dataset, outputs: list[str]) -> float:
    """The highest mode of a quick recalibration on ``data`` (what the decimation must resolve)."""
    prob = Problem(nominal, data, outputs)
    m = Model("quick", None, np.zeros(prob.first_effect_index), prob.first_effect_index)
    lo, hi = prob.constant_bounds()
    m = solve(prob, m, np.arange(prob.first_effect_index), lo, hi, 60)
    return highest_mode_hz(prob.params(m.x))


def at_bound(prob: Problem, m: Model) -> list[str]:
    """The constants whose log factor stopped within 1e-3 of its bound."""
    return [
        n
        for i, n in enumerate(MODEL_PARAMETER_NAMES)
        if min(m.x[i] - prob.lb[i], prob.ub[i] - m.x[i]) < 1e-3
    ]


def implausible(m: Model, at_bound_names: list[str]) -> dict[str, float]:
    """name → factor of nominal of the constants (not at a bound) beyond ``IMPLAUSIBLE_SIGMAS`` of
    the plausibility prior: possible, but a fit of this model rather than a measurement."""
    return {n: math.exp(float(m.x[i])) for i, n in enumerate(MODEL_PARAMETER_NAMES)
            if n not in at_bound_names and abs(float(m.x[i])) > IMPLAUSIBLE_SIGMAS * PRIOR_LOG_SD[n]}


def unphysical(prob: Problem, m: Model) -> dict[str, float]:
    """name → factor of nominal of the ``ANCHORED`` constants of m at a bound, or beyond
    ``UNPHYSICAL_SIGMAS`` of the prior and more than ``UNPHYSICAL_Z`` of their own σ from nominal."""
    bound = set(at_bound(prob, m))
    out = {}
    for i, n in enumerate(MODEL_PARAMETER_NAMES):
        x, s = float(m.x[i]), sd(m, i)
        far = abs(x) > UNPHYSICAL_SIGMAS * PRIOR_LOG_SD[n]
        pinned = far and np.isfinite(s) and abs(x) > UNPHYSICAL_Z * s
        if n in ANCHORED and (n in bound or pinned):
            out[n] = math.exp(x)
    return out


def moved_beside(m: Model, skip: list[str], percent: float, z: float) -> dict[str, tuple[float, float]]:
    """name → (change %, 1σ %) of the constants of a model with causes that moved by more than
    ``percent`` and ``z`` σ from nominal (``skip``: those named otherwise, at a bound or implausible)."""
    out = {}
    for i, n in enumerate(MODEL_PARAMETER_NAMES):
        s = sd(m, i)
        if n in skip or not (np.isfinite(s) and s > 0):
            continue
        change = 100.0 * math.expm1(float(m.x[i]))
        if abs(change) > percent and abs(float(m.x[i])) > z * s:
            out[n] = (change, 100.0 * s)
    return out


def effect_at_bound(prob: Problem, m: Model) -> list[str]:
    """The effect parameters that stopped within 1σ (at least 1e-3 of the range) of a limit of
    their range that is not the effect's null: the data would put them there or beyond, so the
    value is a lower (upper) bound of the truth, not an estimate. Limits at the null are left out:
    an effect fitted to its absence is not at a bound of its physics."""
    if m.effect is None:
        return []
    data, first = prob.fit, prob.first_effect_index
    try:
        lo, hi = prob.effect_bounds(m.effect, m.ctx, data)
        null = prob.effect_internal(m.effect, data, m.effect.null(data))
    except (KeyError, ValueError, IndexError):  # bounds that need a context this model lacks
        return []
    out = []
    for j, q in enumerate(m.effect.parameters(data)):
        x, s = m.x[first + j], sd(m, first + j)
        tol = max(1e-3 * (hi[j] - lo[j]), s if math.isfinite(s) else 0.0)
        limits = [lim for lim in (lo[j], hi[j]) if abs(null[j] - lim) > 1e-9 * max(1.0, abs(lim))]
        if any(abs(x - lim) <= tol for lim in limits):
            out.append(q.name)
    return out


def fit_candidate(prob: Problem, eff: Effect, recal: Model, nominal: Model | None = None) -> Model:
    """The effect fitted jointly with the constants and offsets, from the recalibration and (when
    given) from the nominal constants with offsets and from the seed model (module docstring)."""
    fit_data = prob.fit
    ctx = eff.prepare(fit_data, prob.params(recal.x))
    if prob.rows is not None:  # the samples the windows simulate: effects may evaluate only those
        for part in ctx["parts"] if isinstance(eff, Combination) else [ctx]:
            part["rows"] = prob.rows
    ps = eff.parameters(fit_data)
    elo, ehi = prob.effect_bounds(eff, ctx, fit_data)
    m = Model(eff.id, eff, np.concatenate([recal.x, np.zeros(len(ps))]), recal.k + len(ps), ctx)
    first = prob.first_effect_index
    # The starts of the effect's own parameters scored with the constants held (at each base); the
    # joint fit then runs from the best few and keeps the lowest cost on the fit data.
    bases = [recal.x[:first]] + ([nominal.x[:first], np.zeros(first)] if nominal is not None else [])
    thetas = [np.clip(prob.effect_internal(eff, fit_data, th), elo, ehi) for th in eff.starts(ctx, fit_data)]
    scored = []
    for b, base in enumerate(bases):
        for xe in thetas:
            x = np.concatenate([base, xe])
            scored.append((prob.cost(m, x), b, len(scored), x))
    scored.sort(key=lambda c: (c[0], c[2]))
    picks = scored[: GRID_STARTS.get(eff.id, 1)]
    for b in range(1, len(bases)):  # the best start of the other base too, when it beats the first's
        best_b = next((c for c in scored if c[1] == b), None)
        best_0 = next((c for c in scored if c[1] == 0), None)
        if best_b is not None and best_b not in picks and best_0 is not None and best_b[0] < best_0[0]:
            picks.append(best_b)
    if eff.level_constant is not None:  # and from the level scan, when it beats the recalibration's
        x = level_scan(prob, m, eff.level_constant, [np.concatenate([recal.x[:first], xe]) for xe in thetas])
        c = prob.cost(m, x)
        if c < scored[0][0] and not any(np.array_equal(x, p[3]) for p in picks):
            picks.append((c, len(bases), len(scored), x))
    clo, chi = prob.constant_bounds()
    lo, hi = np.concatenate([clo, elo]), np.concatenate([chi, ehi])
    return _best_of(prob, m, [c[3] for c in picks], lo, hi, _max_nfev(eff))


def _max_nfev(eff: Effect) -> int:
    """Effects simulated by the per-sample loop get fewer evaluations (each costs ~10x more)."""
    return MAX_NFEV_LOOP if eff.per_sample else MAX_NFEV_JOINT


def _best_of(prob: Problem, m: Model, starts: list[np.ndarray], lo: np.ndarray, hi: np.ndarray,
             max_nfev: int) -> Model:
    """m refined jointly (all entries free) from each start; the lowest cost wins."""
    best, best_cost, seconds = None, math.inf, 0.0
    for x0 in starts:
        trial = Model(m.name, m.effect, np.array(x0, float), m.k, m.ctx)
        trial = solve(prob, trial, np.arange(len(x0)), lo, hi, max_nfev)
        seconds += trial.fit_seconds
        cost = prob.cost(trial)
        if cost < best_cost:
            best, best_cost = trial, cost
    if best is None:
        raise ValueError(f"{m.name}: no start to fit from")
    best.fit_seconds = seconds
    return best


def refine(prob: Problem, m: Model) -> Model:
    """m refit from itself (all entries free) with the prior weighed against m's own residual, as
    :func:`fit_addition` weighs it: the model a trial on top is compared with (forward selection),
    so that what a trial gains is its effect's, not the extra iterations' or the lighter prior's."""
    with prior_weighed_by(prob, m):
        clo, chi = prob.constant_bounds()
        elo, ehi = prob.effect_bounds(m.effect, m.ctx, prob.fit)
        lo, hi = np.concatenate([clo, elo]), np.concatenate([chi, ehi])
        return _best_of(prob, m, [m.x.copy()], lo, hi, _max_nfev(m.effect))


@contextlib.contextmanager
def prior_weighed_by(prob: Problem, m: Model) -> Iterator[None]:
    """The prior weighed against m's residual while inside (as :func:`recalibrate` weighs it against
    the recalibration's), restored afterwards; no prior stays no prior."""
    saved = prob.prior_weight
    if saved:
        prob.prior_weight = prior_weight(prob, m)
    try:
        yield
    finally:
        prob.prior_weight = saved


def fit_addition(prob: Problem, current: Model, single: Model, eff: Effect) -> Model:
    """``current``'s effects plus ``eff``, jointly refit (forward selection).

    Starts: current itself with ``eff`` at its null (so the result never fits worse than current),
    current's constants, offsets and effect parameters with ``eff``'s from its own fit
    (``single``), and the same with ``single``'s constants.

    The prior's weight is that of current's residual, as :func:`recalibrate` sets it from the
    recalibration's: the kept effects are the best description of the data so far, so what they
    leave is the noise the prior is weighed against. With the recalibration's (inflated by the
    effect it lacks, e.g. a bump stop leaving a third of x2) the prior outweighed what a second
    effect explains (speed-dependent damping needing a tire damping 100x nominal lowered the
    simulation error by 30 % and still lost)."""
    with prior_weighed_by(prob, current):
        return _fit_addition(prob, current, single, eff)


def _fit_addition(prob: Problem, current: Model, single: Model, eff: Effect) -> Model:
    first = prob.first_effect_index
    effects = list(current.effect.effects) if isinstance(current.effect, Combination) else [current.effect]
    parts = current.ctx["parts"] if isinstance(current.effect, Combination) else [current.ctx]
    combo = combined([*effects, eff])
    ctx = {"parts": [*parts, single.ctx]}
    x_cur, x_one = current.x[first:], single.x[first:]
    m = Model(combo.id, combo, np.concatenate([current.x[:first], x_cur, x_one]),
              current.k + len(x_one), ctx)
    los, his = [], []
    for e, c in zip([*effects, eff], ctx["parts"], strict=True):
        lo_e, hi_e = prob.effect_bounds(e, c, prob.fit)
        los.append(lo_e)
        his.append(hi_e)
    clo, chi = prob.constant_bounds()
    lo, hi = np.concatenate([clo, *los]), np.concatenate([chi, *his])
    x_null = np.clip(prob.effect_internal(eff, prob.fit, eff.null(prob.fit)), los[-1], his[-1])
    starts = [np.concatenate([current.x, x_null]), m.x.copy(),
              np.concatenate([single.x[:first], x_cur, x_one])]
    if eff.level_constant is not None:
        thetas = [np.clip(prob.effect_internal(eff, prob.fit, th), los[-1], his[-1])
                  for th in eff.starts(single.ctx, prob.fit)]
        bases = [np.concatenate([current.x, t]) for t in thetas]
        starts.append(level_scan(prob, m, eff.level_constant, bases))
    # The two starts of lowest cost are refined: the null start is among the scored, so the result
    # never fits worse than current.
    scored = sorted(range(len(starts)), key=lambda i: (prob.cost(m, starts[i]), i))
    return _best_of(prob, m, [starts[i] for i in scored[:ADDITION_STARTS]], lo, hi, _max_nfev(combo))


def fit_form(prob: Problem, current: Model, j: int, single: Model, eff: Effect) -> Model | None:
    """``current`` with its ``j``-th effect in another of its forms, ``eff`` (Effect.variants),
    jointly refit; None when ``eff`` does not contain the form it would replace (Effect.from_form).

    Starts: current with the j-th effect's parameters mapped into ``eff``'s form (it fits as current
    does, so the result never fits worse), and with ``eff``'s parameters from its own fit
    (``single``). The prior is weighed as in :func:`fit_addition`."""
    effects = list(current.effect.effects) if isinstance(current.effect, Combination) else [current.effect]
    parts = list(current.ctx["parts"]) if isinstance(current.effect, Combination) else [current.ctx]
    first = prob.first_effect_index
    sizes = [len(e.parameters(prob.fit)) for e in effects]
    edges = np.cumsum([0, *sizes])
    block = current.x[first + edges[j]: first + edges[j + 1]]
    mapped = eff.from_form(effects[j], prob.fit, prob.effect_theta(effects[j], prob.fit, block))
    if mapped is None:
        return None
    effects[j], parts[j] = eff, single.ctx
    combo = combined(effects)
    ctx = {"parts": parts}
    los, his = [], []
    for e, c in zip(effects, parts, strict=True):
        lo_e, hi_e = prob.effect_bounds(e, c, prob.fit)
        los.append(lo_e)
        his.append(hi_e)
    clo, chi = prob.constant_bounds()
    lo, hi = np.concatenate([clo, *los]), np.concatenate([chi, *his])

    def with_block(x_block: np.ndarray) -> np.ndarray:
        x_block = np.clip(x_block, los[j], his[j])
        return np.concatenate([current.x[:first + edges[j]], x_block, current.x[first + edges[j + 1]:]])

    starts = [with_block(prob.effect_internal(eff, prob.fit, mapped)), with_block(single.x[first:])]
    m = Model(combo.id, combo, starts[0], current.k + len(mapped) - sizes[j], ctx)
    with prior_weighed_by(prob, current):
        return _best_of(prob, m, starts, lo, hi, _max_nfev(combo))


def level_scan(prob: Problem, m: Model, constant: str, starts: list[np.ndarray]) -> np.ndarray:
    """The start of lowest cost among ``starts`` with ``constant``'s log factor set, in turn, to
    each of ``LEVEL_SCAN_POINTS`` levels spread evenly over its whole bound (Effect.level_constant)."""
    i = MODEL_PARAMETER_NAMES.index(constant)
    best, best_cost = starts[0], math.inf
    for level in np.linspace(prob.lb[i], prob.ub[i], LEVEL_SCAN_POINTS):
        for x0 in starts:
            x = x0.copy()
            x[i] = level
            c = prob.cost(m, x)
            if c < best_cost:
                best, best_cost = x, c
    return best


def effect_covariance(prob: Problem, m: Model) -> np.ndarray | None:
    """The covariance of the effect's parameters θ of a fitted candidate, in the parameters'
    units (to first order where a parameter is fitted in log space); None without one."""
    if m.cov is None or m.effect is None:
        return None
    ps = m.effect.parameters(prob.fit)
    first = prob.first_effect_index
    theta = prob.effect_theta(m.effect, prob.fit, m.x[first:])
    d = np.array([t if q.log else 1.0 for t, q in zip(theta, ps, strict=True)])
    return m.cov[first:, first:] * np.outer(d, d)


def effect_estimates(prob: Problem, m: Model) -> tuple[np.ndarray, dict[str, float]]:
    """The effect's parameters θ of a fitted candidate and their 1σ, in the parameters' units."""
    ps = m.effect.parameters(prob.fit)
    first = prob.first_effect_index
    theta = prob.effect_theta(m.effect, prob.fit, m.x[first:])
    unc = {}
    for j, q in enumerate(ps):
        s = sd(m, first + j)
        unc[q.name] = theta[j] * s if q.log else s
    return theta, unc
