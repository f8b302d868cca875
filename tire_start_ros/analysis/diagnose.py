"""``diagnose()``: how far the seed's model is from measurements, which effect explains it, the gain.

Method (contract §5; the issue's five steps):

1. **Data.** Fit and validation data: ``validate`` when given, else the last 30 % of ``fit`` (the
   model is then simulated over the whole record so the validation part starts from the right
   state). Both are decimated to ≥ 20 × the highest mode frequency of the nominal model and of a
   first recalibration (inputs block-averaged, which is the ZOH input of the coarser grid; outputs
   taken at block starts; at 8 × the decimation error alone was "significant" on long records),
   and the fit uses at most the first ``FIT_MAX_SAMPLES`` decimated samples. ``notes`` says so.
2. **Baseline.** The nominal constant-coefficient model in pure simulation on the validation data:
   fit %, Ljung–Box whiteness, input–residual cross-correlation with the 99 % bound.
3. **Recalibration.** The six constants in log space (bounded) plus one offset per measured output
   (nuisance), by simulation error (``scipy.optimize.least_squares``, outputs scaled by their
   standard deviation).
4. **Candidates.** Every effect of effects.py, fitted jointly with the six constants and offsets,
   warm-started from the recalibration and the best (tire_warmup: three, flat_spot: two) points of a
   small grid of the effect's own
   parameters (the lowest simulation error on the fit data is kept).
   Uncertainty of every fitted parameter from the Jacobian, (JᵀJ)⁻¹σ², inflated by N/N_eff for the
   residual's autocorrelation.
5. **Choice.** BIC on the *validation* data with effective sample sizes (stats.criterion). An
   effect is named when it beats the recalibrated model by more than ``SIGNIFICANCE`` (Δ < −10,
   "very strong" evidence on Kass & Raftery's scale) *and* lowers the validation residual power by
   ≥ ``MIN_IMPROVEMENT`` (2 %); else ``parameter_mismatch`` when the recalibrated model beats the
   nominal one (with offsets) by as much; else ``none``. Candidates are ranked significant first.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from tire_start_ros.analysis import stats
from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.effects import EFFECTS, Effect, linear_outputs
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES, QuarterCarParams
from tire_start_ros.model.state_space import state_matrices

SIGNIFICANCE = 10.0
# Practical significance as well: the named extension must lower the validation residual power by at
# least this fraction (with long records the criterion alone resolves tiny formulation errors, e.g.
# of decimation, that are not worth naming).
MIN_IMPROVEMENT = 0.02
FIT_MAX_SAMPLES = 30000
MIN_SAMPLES = 200
MIN_DURATION_S = 2.0
MODE_OVERSAMPLING = 20.0
HOLDOUT_FRACTION = 0.3
MAX_LAG = 40
# log bounds of the recalibration: (lower factor, upper factor) of the nominal value
FACTOR_BOUNDS = {
    "wheel_mass": (0.1, 10.0),
    "body_mass": (0.1, 10.0),
    "tire_stiffness": (0.05, 20.0),
    "suspension_stiffness": (0.05, 20.0),
    "tire_damping": (0.01, 100.0),
    "suspension_damping": (0.01, 100.0),
}
INPUT_NAMES = ("force", "road_height", "actuator_force")


class DiagnoseError(ValueError):
    """Data the diagnosis cannot use; the message says what is missing or wrong."""


@dataclass
class Diagnosis:
    baseline: dict
    recalibrated: dict
    cause: str
    detail: dict
    candidates: list[dict]
    extended: dict
    validation: str
    predictions: dict[str, np.ndarray]
    residual_analysis: dict
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return _json_safe(
            {
                "baseline": self.baseline,
                "cause": self.cause,
                "detail": self.detail,
                "candidates": self.candidates,
                "extended": self.extended,
                "validation": self.validation,
                "recalibrated": self.recalibrated,
                "notes": self.notes,
            }
        )


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    return x


@contextlib.contextmanager
def single_thread_blas():
    """OpenBLAS on one thread while diagnosing, restored afterwards.

    The model's matrices are 4x4 to 7x7: BLAS worker threads only add overhead (2-3x slower here),
    as tire_start_ros.cli.main says. Best effort through ctypes on the OpenBLAS builds bundled with
    numpy and scipy; a no-op where they are not found.
    """
    restore = []
    for mod in (np, importlib.import_module("scipy")):
        libdir = Path(mod.__file__).resolve().parent.parent / f"{mod.__name__}.libs"
        for lib in sorted(libdir.glob("*openblas*.so*")) if libdir.is_dir() else []:
            try:
                handle = ctypes.CDLL(str(lib))
            except OSError:
                continue
            for stem in (
                "scipy_openblas_{}_num_threads64_",
                "scipy_openblas_{}_num_threads",
                "openblas_{}_num_threads",
            ):
                getter = getattr(handle, stem.format("get"), None)
                setter = getattr(handle, stem.format("set"), None)
                if getter is not None and setter is not None:
                    n = int(getter())
                    setter(1)
                    restore.append((setter, n))
                    break
    try:
        yield
    finally:
        for setter, n in restore:
            setter(n)


# --- data preparation ------------------------------------------------------------------------


def _check(d: Dataset, what: str) -> None:
    if d.x1 is None and d.x2 is None:
        raise DiagnoseError(f"{what}: no measured/x1 or measured/x2: nothing to compare the model with")
    if d.n < MIN_SAMPLES or (d.n > 1 and d.t[-1] - d.t[0] < MIN_DURATION_S):
        dur = float(d.t[-1] - d.t[0]) if d.n > 1 else 0.0
        raise DiagnoseError(
            f"{what}: too short to fit: {d.n} samples over {dur:.2f} s "
            f"(need at least {MIN_SAMPLES} samples and {MIN_DURATION_S:g} s)"
        )
    dt = np.diff(d.t)
    if not np.all(dt > 0) or np.max(np.abs(dt - dt.mean())) > 1e-6 * max(dt.mean(), 1e-12) + 1e-9:
        raise DiagnoseError(f"{what}: the time grid is not uniform (resample when loading)")
    for name in (
        "force",
        "road_height",
        "actuator_force",
        "x1",
        "x2",
        "ambient_c",
        "speed",
        "tire_temperature_c",
        "tire_pressure_pa",
    ):
        a = getattr(d, name)
        if a is not None:
            if len(a) != d.n:
                raise DiagnoseError(f"{what}: {name} has {len(a)} samples, the time grid {d.n}")
            bad = int(np.count_nonzero(~np.isfinite(a)))
            if bad:
                raise DiagnoseError(f"{what}: {name} has {bad} NaN/Inf samples")
    if not any(np.any(getattr(d, n) != 0.0) for n in INPUT_NAMES):
        raise DiagnoseError(
            f"{what}: no input: wheel/force, road/height and suspension/actuator_force are "
            "all absent or zero, so the model has nothing to respond to"
        )


def _block(a: np.ndarray | None, q: int, n: int, mean: bool) -> np.ndarray | None:
    if a is None:
        return None
    a = np.asarray(a[: n * q], float)
    return a.reshape(n, q).mean(axis=1) if mean else a[::q][:n]


def decimate(d: Dataset, q: int) -> Dataset:
    """Every q-th output sample; inputs (and slow signals) averaged over each block of q."""
    if q <= 1:
        return d
    n = d.n // q
    return Dataset(
        d.t[: n * q : q],
        _block(d.force, q, n, True),
        _block(d.road_height, q, n, True),
        _block(d.actuator_force, q, n, True),
        _block(d.x1, q, n, False),
        _block(d.x2, q, n, False),
        _block(d.ambient_c, q, n, True),
        _block(d.speed, q, n, True),
        _block(d.tire_temperature_c, q, n, True),
        _block(d.tire_pressure_pa, q, n, True),
        d.source,
        list(d.notes),
    )


def resample(d: Dataset, dt: float) -> Dataset:
    """The data on a uniform grid of step dt: inputs held (ZOH), outputs linearly interpolated."""
    t = np.arange(d.t[0], d.t[-1] + 1e-12, dt)
    idx = np.clip(np.searchsorted(d.t, t, side="right") - 1, 0, d.n - 1)

    def hold(a):
        return None if a is None else np.asarray(a)[idx]

    def interp(a):
        return None if a is None else np.interp(t, d.t, a)

    return Dataset(
        t,
        hold(d.force),
        hold(d.road_height),
        hold(d.actuator_force),
        interp(d.x1),
        interp(d.x2),
        hold(d.ambient_c),
        hold(d.speed),
        hold(d.tire_temperature_c),
        hold(d.tire_pressure_pa),
        d.source,
        list(d.notes),
    )


def highest_mode_hz(p: QuarterCarParams) -> float:
    A, _, _ = state_matrices(p)
    return float(np.max(np.abs(np.linalg.eigvals(A)))) / (2.0 * math.pi)


def _concat(a: Dataset, b: Dataset) -> Dataset:
    def cat(x, y):
        return None if x is None or y is None else np.concatenate([x, y])

    return Dataset(
        np.concatenate([a.t, b.t]),
        cat(a.force, b.force),
        cat(a.road_height, b.road_height),
        cat(a.actuator_force, b.actuator_force),
        cat(a.x1, b.x1),
        cat(a.x2, b.x2),
        cat(a.ambient_c, b.ambient_c),
        cat(a.speed, b.speed),
        cat(a.tire_temperature_c, b.tire_temperature_c),
        cat(a.tire_pressure_pa, b.tire_pressure_pa),
        a.source,
        list(a.notes),
    )


# --- models ------------------------------------------------------------------------------------


@dataclass
class _Model:
    name: str
    effect: Effect | None
    x: np.ndarray  # [log factors (6), offsets (n_out), effect internal params]
    k: int  # number of fitted parameters
    ctx: dict = field(default_factory=dict)
    cov: np.ndarray | None = None
    fit_seconds: float = 0.0


class _Problem:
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

    def predict(self, m: _Model, data: Dataset, x: np.ndarray | None = None) -> np.ndarray:
        x = m.x if x is None else x
        p = self.params(x)
        no = len(self.outputs)
        if m.effect is None:
            y = linear_outputs(p, data.dt, data.inputs)
        else:
            y = m.effect.simulate(p, data, self.effect_theta(m.effect, data, x[6 + no :]), m.ctx)
        y = np.array(y, float)
        for j, o in enumerate(self.outputs):
            y[:, self.cols[j]] += x[6 + j] * self.scale[o]
        return y

    def residual(self, m: _Model, x: np.ndarray) -> np.ndarray:
        try:
            y = self.predict(m, self.fit, x)
        except (ValueError, FloatingPointError, OverflowError, np.linalg.LinAlgError):
            return np.full(len(self.outputs) * self.fit.n, 1e3)
        r = np.concatenate(
            [(self.y[o] - y[:, self.cols[j]]) / self.scale[o] for j, o in enumerate(self.outputs)]
        )
        return r if np.all(np.isfinite(r)) else np.full_like(r, 1e3)


def _solve(
    prob: _Problem, m: _Model, free: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_nfev: int
) -> _Model:
    """least_squares over the entries ``free`` of m.x (the others held)."""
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
    full = np.full((len(x_all), len(x_all)), np.nan)
    full[np.ix_(free, free)] = cov
    m.cov = full
    return m


# --- the diagnosis -----------------------------------------------------------------------------


def diagnose(
    fit: Dataset,
    params: QuarterCarParams,
    validate: Dataset | None = None,
    progress: Callable[[str, float], None] | None = None,
) -> Diagnosis:
    """Baseline, recalibration, candidate effects, choice and gain (module docstring)."""
    with single_thread_blas():
        return _diagnose(fit, params, validate, progress)


def _diagnose(
    fit: Dataset,
    params: QuarterCarParams,
    validate: Dataset | None,
    progress: Callable[[str, float], None] | None,
) -> Diagnosis:
    def report(stage: str, frac: float) -> None:
        if progress is not None:
            progress(stage, float(min(max(frac, 0.0), 1.0)))

    report("checking data", 0.0)
    _check(fit, "fit data")
    notes: list[str] = [f"fit data: {n}" for n in fit.notes]
    if validate is not None:
        _check(validate, "validation data")
        notes += [f"validation data: {n}" for n in validate.notes]
        outputs = [
            o for o in ("x1", "x2") if getattr(fit, o) is not None and getattr(validate, o) is not None
        ]
        if not outputs:
            raise DiagnoseError("the fit and validation data have no measured output in common")
        if abs(validate.dt - fit.dt) > 1e-6 * fit.dt:
            notes.append(
                f"validation data resampled from {1 / validate.dt:.6g} Hz to the fit data's "
                f"{1 / fit.dt:.6g} Hz (inputs held, outputs interpolated)"
            )
            validate = resample(validate, fit.dt)
    else:
        outputs = [o for o in ("x1", "x2") if getattr(fit, o) is not None]
    for o in ("x1", "x2"):
        if o not in outputs:
            notes.append(f"{o} not measured (or not in both data sets): not compared")

    # Decimation and windows: >= MODE_OVERSAMPLING x the highest mode of the nominal model, and of a
    # quick recalibration at that rate (a nominal model far off may have its modes much lower).
    fs = 1.0 / fit.dt
    f_mode = highest_mode_hz(params)
    q = max(1, int(math.floor(fs / (MODE_OVERSAMPLING * f_mode))))
    if q > 1:
        first = decimate(fit, q)
        first = first.slice(0, min(first.n, FIT_MAX_SAMPLES, int(0.7 * first.n)))
        if first.n >= MIN_SAMPLES:
            prob0 = _Problem(params, first, outputs)
            m0 = _Model("quick", None, np.zeros(6 + len(outputs)), 6 + len(outputs))
            lo0 = np.concatenate([prob0.lb, np.full(len(outputs), -5.0)])
            hi0 = np.concatenate([prob0.ub, np.full(len(outputs), 5.0)])
            m0 = _solve(prob0, m0, np.arange(6 + len(outputs)), lo0, hi0, 60)
            f_rec = highest_mode_hz(prob0.params(m0.x))
            if f_rec > f_mode:
                f_mode = f_rec
                q = max(1, int(math.floor(fs / (MODE_OVERSAMPLING * f_mode))))
    if q > 1:
        notes.append(
            f"decimated by {q}: {fs:.6g} Hz -> {fs / q:.6g} Hz (>= {MODE_OVERSAMPLING:g} x the "
            f"highest mode, {f_mode:.1f} Hz, of the nominal or a first recalibrated model); inputs averaged "
            "over each block, outputs taken at block starts"
        )
    if validate is None:
        whole = decimate(fit, q)
        n_split = int(round((1.0 - HOLDOUT_FRACTION) * whole.n))
        val_record = whole
        val_slice = slice(n_split, whole.n)
        fit_data = whole.slice(0, n_split)
        validation = (
            f"last {HOLDOUT_FRACTION:.0%} of the fit data (t >= {whole.t[n_split] - whole.t[0]:.1f} s "
            "from its start), not used for fitting; simulated from the start of the record"
        )
    else:
        fit_data = decimate(fit, q)
        val_record = decimate(validate, q)
        val_slice = slice(0, val_record.n)
        validation = f"validation data ({validate.source or 'second data set'}), not used for fitting"
    if fit_data.n > FIT_MAX_SAMPLES:
        notes.append(
            f"fit on the first {FIT_MAX_SAMPLES} of {fit_data.n} samples "
            f"({FIT_MAX_SAMPLES * fit_data.dt:.0f} s) to bound the fitting time"
        )
        fit_data = fit_data.slice(0, FIT_MAX_SAMPLES)
    if fit_data.n < MIN_SAMPLES or val_record.n - val_slice.start < MIN_SAMPLES // 2:
        raise DiagnoseError(
            f"too short to fit and validate: {fit_data.n} fit and "
            f"{val_record.n - val_slice.start} validation samples after decimation"
        )

    prob = _Problem(params, fit_data, outputs)
    no = len(outputs)
    cols = prob.cols
    y_val = {o: np.asarray(getattr(val_record, o), float)[val_slice] for o in outputs}

    def validate_model(m: _Model) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        y = prob.predict(m, val_record)[val_slice]
        return y, {o: y_val[o] - y[:, cols[j]] for j, o in enumerate(outputs)}

    def power(e: dict[str, np.ndarray]) -> float:
        return float(np.mean([np.mean(e[o] ** 2) / (np.var(y_val[o]) or 1.0) for o in outputs]))

    def fitp(y: np.ndarray) -> dict[str, float]:
        return {o: stats.fit_percent(y_val[o], y[:, cols[j]]) for j, o in enumerate(outputs)}

    # 1. Baseline: nominal, no offsets.
    report("baseline", 0.05)
    nominal = _Model("nominal", None, np.zeros(6 + no), 0)
    y_nom, e_nom = validate_model(nominal)
    n_val = len(next(iter(y_val.values())))
    bound = stats.correlation_bound(n_val)
    val_inputs = {
        nm: getattr(val_record, nm)[val_slice] for nm in INPUT_NAMES if np.any(getattr(val_record, nm) != 0.0)
    }
    maxlag = int(min(MAX_LAG, n_val // 4))
    baseline = {
        "fit_percent": fitp(y_nom),
        "whiteness_p": {o: stats.ljung_box(e_nom[o], 20)[1] for o in outputs},
        "ljung_box_q": {o: stats.ljung_box(e_nom[o], 20)[0] for o in outputs},
        "cross_correlation_max": {
            o: {
                nm: float(np.max(np.abs(stats.ccf(u, e_nom[o], maxlag)[maxlag:])))
                for nm, u in val_inputs.items()
            }
            for o in outputs
        },
        "cross_correlation_bound": bound,
    }
    residual_analysis = {
        "lags": np.arange(0, maxlag + 1),
        "ccf_lags": np.arange(-maxlag, maxlag + 1),
        "acf": {o: stats.acf(e_nom[o], maxlag) for o in outputs},
        "ccf": {o: {nm: stats.ccf(u, e_nom[o], maxlag) for nm, u in val_inputs.items()} for o in outputs},
        "bound": bound,
    }

    # 2. Recalibration (and nominal + offsets as its reference).
    report("recalibrating the six constants", 0.1)
    offs = np.arange(6, 6 + no)
    nom_off = _solve(
        prob,
        _Model("nominal+offsets", None, np.zeros(6 + no), no),
        offs,
        np.full(no, -5.0),
        np.full(no, 5.0),
        50,
    )
    recal = _Model("recalibrated", None, nom_off.x.copy(), 6 + no)
    free = np.arange(6 + no)
    lo = np.concatenate([prob.lb, np.full(no, -5.0)])
    hi = np.concatenate([prob.ub, np.full(no, 5.0)])
    recal = _solve(prob, recal, free, lo, hi, 200)
    y_rec, e_rec = validate_model(recal)
    _, e_noff = validate_model(nom_off)
    n_eff = {o: stats.effective_samples(e_rec[o]) for o in outputs}
    crit_rec = stats.criterion(e_rec, recal.k, n_eff)
    crit_noff = stats.criterion(e_noff, nom_off.k, n_eff)
    p_rec = prob.params(recal.x)
    moved = {}
    for i, name in enumerate(MODEL_PARAMETER_NAMES):
        sd = (
            float(np.sqrt(recal.cov[i, i]))
            if recal.cov is not None and np.isfinite(recal.cov[i, i])
            else float("nan")
        )
        nv, fv = getattr(params, name), getattr(p_rec, name)
        moved[name] = {
            "nominal": nv,
            "fitted": fv,
            "change_percent": 100.0 * (fv / nv - 1.0) if nv else None,
            "uncertainty_percent": 100.0 * sd,
            "z": recal.x[i] / sd if sd and sd > 0 else float("nan"),
        }
    at_bound = [
        n
        for i, n in enumerate(MODEL_PARAMETER_NAMES)
        if min(recal.x[i] - prob.lb[i], prob.ub[i] - recal.x[i]) < 1e-3
    ]
    if at_bound:
        notes.append(
            "recalibration: "
            + ", ".join(at_bound)
            + " at the bound of its range (factor "
            + ", ".join(f"{FACTOR_BOUNDS[n][0]:g}..{FACTOR_BOUNDS[n][1]:g}" for n in at_bound)
            + " of nominal): the data do not pin it down (e.g. a common scale of masses, springs and "
            "dampers is only fixed by a force input), or the nominal value is far off"
        )
    recalibrated = {
        "params": p_rec.as_dict(),
        "fit_percent": fitp(y_rec),
        "moved": moved,
        "offsets": {o: float(recal.x[6 + j] * prob.scale[o]) for j, o in enumerate(outputs)},
        "criterion": crit_rec,
        "delta_criterion_vs_nominal": crit_rec - crit_noff,
        "residual_power_ratio_vs_nominal": power(e_rec) / max(power(e_noff), 1e-300),
    }

    # 3. Candidates.
    candidates: list[dict] = []
    models: dict[str, tuple[_Model, np.ndarray]] = {}
    usable = []
    for eff in EFFECTS:
        why = eff.unavailable(fit_data) or eff.unavailable(val_record)
        if why:
            notes.append(why)
        else:
            usable.append(eff)
    for k, eff in enumerate(usable):
        report(f"fitting {eff.id}", 0.15 + 0.8 * k / max(len(usable), 1))
        try:
            m, y_c, e_c = _fit_candidate(prob, eff, recal, fit_data, validate_model)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            notes.append(f"{eff.id} skipped: {exc}")
            continue
        models[eff.id] = (m, y_c)
        crit = stats.criterion(e_c, m.k, n_eff)
        ps = eff.parameters(fit_data)
        xe = m.x[6 + no :]
        theta = prob.effect_theta(eff, fit_data, xe)
        unc = {}
        for j, qq in enumerate(ps):
            var = m.cov[6 + no + j, 6 + no + j] if m.cov is not None else float("nan")
            sd = math.sqrt(var) if np.isfinite(var) and var >= 0 else float("nan")
            unc[qq.name] = theta[j] * sd if qq.log else sd
        resid = np.full((n_val, 2), np.nan)
        for j, o in enumerate(outputs):
            resid[:, cols[j]] = e_c[o]
        val_part = val_record.slice(val_slice.start, val_slice.stop)
        try:
            sig = eff.record_signature(val_record, prob.params(m.x), theta, fit_data) or eff.signature(
                val_part, resid, y_c, prob.params(m.x), theta)
        except (ValueError, IndexError, FloatingPointError) as exc:
            sig = {
                "title": eff.id,
                "xlabel": "",
                "ylabel": "",
                "x": [],
                "y": [],
                "note": f"no signature: {exc}",
            }
        candidates.append(
            {
                "effect": eff.id,
                "summary": eff.summary,
                "params": {qq.name: float(v) for qq, v in zip(ps, theta, strict=True)},
                "units": {qq.name: qq.unit for qq in ps},
                "uncertainty": unc,
                "constants": prob.params(m.x).as_dict(),
                "criterion": crit,
                "delta_criterion": crit - crit_rec,
                "residual_power_ratio": power(e_c) / max(power(e_rec), 1e-300),
                "fit_percent": fitp(y_c),
                "fit_seconds": m.fit_seconds,
                "signature": sig,
            }
        )
    # 4. Choice: significant candidates first (by criterion), then the rest.
    report("choosing", 0.97)

    def significant(delta: float, ratio: float) -> bool:
        return delta < -SIGNIFICANCE and ratio <= 1.0 - MIN_IMPROVEMENT

    for c in candidates:
        c["significant"] = significant(c["delta_criterion"], c["residual_power_ratio"])
    candidates.sort(key=lambda c: (not c["significant"], c["delta_criterion"]))
    ok = [c for c in candidates if c["significant"]]
    best = ok[0] if ok else (candidates[0] if candidates else None)
    if ok:
        cause = best["effect"]
        detail = {
            "effect": cause,
            "summary": best["summary"],
            "params": best["params"],
            "uncertainty": best["uncertainty"],
            "units": best["units"],
            "delta_criterion": best["delta_criterion"],
            "runner_up": candidates[1]["effect"] if len(candidates) > 1 else None,
            "runner_up_delta_criterion": candidates[1]["delta_criterion"] if len(candidates) > 1 else None,
        }
        y_ext = models[cause][1]
    else:
        y_ext = y_rec
        sig_moved = sorted(
            (
                n
                for n, v in moved.items()
                if np.isfinite(v["z"]) and abs(v["z"]) > 3.0 and abs(v["change_percent"] or 0) > 2.0
            ),
            key=lambda n: -abs(moved[n]["z"]),
        )
        if significant(
            recalibrated["delta_criterion_vs_nominal"], recalibrated["residual_power_ratio_vs_nominal"]
        ):
            cause = "parameter_mismatch"
            detail = {
                "parameters": sig_moved,
                "moved": {n: moved[n] for n in sig_moved},
                "delta_criterion": recalibrated["delta_criterion_vs_nominal"],
                "best_effect": best["effect"] if best else None,
                "best_effect_delta_criterion": best["delta_criterion"] if best else None,
            }
        else:
            cause = "none"
            detail = {
                "reason": "neither a recalibration nor any effect beats the nominal model significantly "
                f"(threshold: criterion lower by {SIGNIFICANCE:g}, residual power by {MIN_IMPROVEMENT:.0%})",
                "delta_criterion_recalibration": recalibrated["delta_criterion_vs_nominal"],
                "best_effect": best["effect"] if best else None,
                "best_effect_delta_criterion": best["delta_criterion"] if best else None,
            }
    extended = {"effect": cause, "fit_percent": fitp(y_ext)}
    e_ext = {o: y_val[o] - y_ext[:, cols[j]] for j, o in enumerate(outputs)}
    residual_analysis["acf_extended"] = {o: stats.acf(e_ext[o], maxlag) for o in outputs}
    extended["whiteness_p"] = {o: stats.ljung_box(e_ext[o], 20)[1] for o in outputs}

    t_val = val_record.t[val_slice]
    nan = np.full(n_val, np.nan)
    predictions: dict[str, np.ndarray] = {"t": t_val}
    for o, c in (("x1", 0), ("x2", 1)):
        present = o in outputs
        predictions[f"{o}_measured"] = y_val[o] if present else nan.copy()
        predictions[f"{o}_baseline"] = y_nom[:, c] if present else nan.copy()
        predictions[f"{o}_extended"] = y_ext[:, c] if present else nan.copy()
    notes.append(
        f"significance: also >= {MIN_IMPROVEMENT:.0%} less validation residual power; "
        f"criterion: BIC on the validation data with effective sample sizes "
        f"{ {o: round(v) for o, v in n_eff.items()} } of {n_val}; an effect must lower it by "
        f"more than {SIGNIFICANCE:g} against the recalibrated model"
    )
    report("done", 1.0)
    return Diagnosis(
        baseline,
        recalibrated,
        cause,
        detail,
        candidates,
        extended,
        validation,
        predictions,
        residual_analysis,
        notes,
    )


def _fit_candidate(
    prob: _Problem, eff: Effect, recal: _Model, fit_data: Dataset, validate_model: Callable
) -> tuple[_Model, np.ndarray, dict]:
    no = len(prob.outputs)
    p_rec = prob.params(recal.x)
    ctx = eff.prepare(fit_data, p_rec)
    ps = eff.parameters(fit_data)
    elo, ehi = prob.effect_bounds(eff, ctx, fit_data)
    m = _Model(eff.id, eff, np.concatenate([recal.x, np.zeros(len(ps))]), recal.k + len(ps), ctx)
    # Grid start of the effect's own parameters, constants held at the recalibration; the joint fit
    # then runs from the best few grid points (local minima, e.g. warm-up scale against heat capacity)
    # and keeps the lowest simulation error on the fit data.
    scored = []
    for th in eff.starts(ctx, fit_data):
        xe = np.clip(prob.effect_internal(eff, fit_data, th), elo, ehi)
        x = m.x.copy()
        x[6 + no :] = xe
        scored.append((float(np.sum(prob.residual(m, x) ** 2)), len(scored), xe))
    scored.sort(key=lambda c: (c[0], c[1]))
    loop = eff.id in ("tire_liftoff", "damper_friction")
    free = np.arange(len(m.x))
    lo = np.concatenate([prob.lb, np.full(no, -5.0), elo])
    hi = np.concatenate([prob.ub, np.full(no, 5.0), ehi])
    best, best_cost = None, math.inf
    for _, _, xe in scored[: {"tire_warmup": 3, "flat_spot": 2}.get(eff.id, 1)]:
        trial = _Model(m.name, eff, m.x.copy(), m.k, ctx)
        trial.x[6 + no :] = xe
        trial = _solve(prob, trial, free, lo, hi, 10 if loop else 80)
        cost = float(np.sum(prob.residual(trial, trial.x) ** 2))
        if cost < best_cost:
            best, best_cost = trial, cost
        best.fit_seconds = max(best.fit_seconds, trial.fit_seconds) if best is not trial else best.fit_seconds
    m = best
    y, e = validate_model(m)
    return m, y, e
