"""Step 2 of the diagnosis: the fits, by simulation error on the fit data.

* **Recalibration.** The six constants in log space (bounded by ``FACTOR_BOUNDS`` of the nominal
  value) plus one offset per measured output (nuisance, bounded by ±``OFFSET_BOUND`` output standard
  deviations), by ``scipy.optimize.least_squares`` with the outputs scaled by their standard
  deviation. The nominal constants with offsets only are its reference.
* **Candidates.** Every effect fitted jointly with the six constants and the offsets, warm-started
  from the recalibration and the best few points (``GRID_STARTS``) of a small grid of the effect's
  own parameters; the lowest simulation error on the fit data is kept.
* **Uncertainty** of every fitted parameter from the Jacobian, (JᵀJ)⁻¹σ², inflated by N/N_eff for
  the residual's autocorrelation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from tire_start_ros.analysis import stats
from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis.prepare import highest_mode_hz
from tire_start_ros.analysis.effects import Effect, linear_outputs
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES, QuarterCarParams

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
N_CONSTANTS = len(MODEL_PARAMETER_NAMES)
# Joint fits run from this many of the best grid points (local minima, e.g. warm-up scale against
# heat capacity); one for the other effects.
GRID_STARTS = {"tire_warmup": 3, "flat_spot": 2}
# Function evaluations of the joint fit: effects simulated by a per-sample loop get fewer.
MAX_NFEV_JOINT = 80
MAX_NFEV_LOOP = 10
LOOP_EFFECTS = ("tire_liftoff", "damper_friction")
FAILED_RESIDUAL = 1e3  # the residual of a simulation that fails or diverges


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

    def __init__(self, nominal: QuarterCarParams, fit: Dataset, outputs: list[str]):
        self.nominal = nominal
        self.fit = fit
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
        self.y = {o: np.asarray(getattr(fit, o), float) for o in outputs}
        self.scale = {o: float(np.std(self.y[o])) or 1.0 for o in outputs}

    @property
    def n_out(self) -> int:
        return len(self.outputs)

    @property
    def first_effect_index(self) -> int:
        return N_CONSTANTS + self.n_out

    def params(self, x: np.ndarray) -> QuarterCarParams:
        return QuarterCarParams(*(self.ref * np.exp(np.clip(x[:6], self.lb - 1e-9, self.ub + 1e-9))))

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
        """(N, 2) outputs [x1, x2] of model m (at x) simulated over ``data``, offsets added."""
        x = m.x if x is None else x
        p = self.params(x)
        if m.effect is None:
            y = linear_outputs(p, data.dt, data.inputs)
        else:
            theta = self.effect_theta(m.effect, data, x[self.first_effect_index :])
            y = m.effect.simulate(p, data, theta, m.ctx)
        y = np.array(y, float)
        for j, o in enumerate(self.outputs):
            y[:, self.cols[j]] += x[6 + j] * self.scale[o]
        return y

    def residual(self, m: Model, x: np.ndarray) -> np.ndarray:
        try:
            y = self.predict(m, self.fit, x)
        except (ValueError, FloatingPointError, OverflowError, np.linalg.LinAlgError):
            return np.full(len(self.outputs) * self.fit.n, FAILED_RESIDUAL)
        r = np.concatenate(
            [(self.y[o] - y[:, self.cols[j]]) / self.scale[o] for j, o in enumerate(self.outputs)]
        )
        return r if np.all(np.isfinite(r)) else np.full_like(r, FAILED_RESIDUAL)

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
        stats.effective_samples(res.fun[j * prob.fit.n : (j + 1) * prob.fit.n])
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
    """(nominal constants + offsets, recalibrated constants + offsets)."""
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
    return nom_off, solve(prob, recal, np.arange(prob.first_effect_index), lo, hi, 200)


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


def fit_candidate(prob: Problem, eff: Effect, recal: Model) -> Model:
    """The effect fitted jointly with the constants and offsets, from the recalibration."""
    fit_data = prob.fit
    p_rec = prob.params(recal.x)
    ctx = eff.prepare(fit_data, p_rec)
    ps = eff.parameters(fit_data)
    elo, ehi = prob.effect_bounds(eff, ctx, fit_data)
    m = Model(eff.id, eff, np.concatenate([recal.x, np.zeros(len(ps))]), recal.k + len(ps), ctx)
    first = prob.first_effect_index
    # Grid start of the effect's own parameters, constants held at the recalibration; the joint fit
    # then runs from the best few grid points and keeps the lowest simulation error on the fit data.
    scored = []
    for th in eff.starts(ctx, fit_data):
        xe = np.clip(prob.effect_internal(eff, fit_data, th), elo, ehi)
        x = m.x.copy()
        x[first:] = xe
        scored.append((prob.cost(m, x), len(scored), xe))
    scored.sort(key=lambda c: (c[0], c[1]))
    free = np.arange(len(m.x))
    clo, chi = prob.constant_bounds()
    lo, hi = np.concatenate([clo, elo]), np.concatenate([chi, ehi])
    max_nfev = MAX_NFEV_LOOP if eff.id in LOOP_EFFECTS else MAX_NFEV_JOINT
    best, best_cost = None, math.inf
    for _, _, xe in scored[: GRID_STARTS.get(eff.id, 1)]:
        trial = Model(m.name, eff, m.x.copy(), m.k, ctx)
        trial.x[first:] = xe
        trial = solve(prob, trial, free, lo, hi, max_nfev)
        cost = prob.cost(trial)
        if cost < best_cost:
            best, best_cost = trial, cost
        best.fit_seconds = max(best.fit_seconds, trial.fit_seconds) if best is not trial else best.fit_seconds
    return best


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
