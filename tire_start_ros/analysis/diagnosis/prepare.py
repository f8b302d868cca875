"""Step 1 of the diagnosis: the data checked, split into fit and validation parts, and decimated.

Fit and validation data: ``validate`` when given (resampled to the fit data's rate if it differs),
else the last ``HOLDOUT_FRACTION`` of ``fit`` (the model is then simulated over the whole record so
the validation part starts from the right state). Both are decimated to ≥ ``MODE_OVERSAMPLING`` ×
the highest mode frequency of the nominal model and of a first recalibration (inputs
block-averaged, which is the ZOH input of the coarser grid; outputs taken at block starts; at 8 × the
decimation error alone was "significant" on long records). The fit's error is counted on at most
``FIT_MAX_SAMPLES`` decimated samples: on a longer fit part, ``FIT_WINDOWS`` windows spread over it
(its start, middle and end), each simulated alone from rest after a burn-in long enough for the
transient to decay (``burn_in_samples``; the effects' trajectories, such as the tire's temperature,
still come from the whole record). An effect that develops over minutes (a tire warming up) is then
seen over the whole fit part, at the cost of the first window only. The notes say so.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from tire_start_ros.analysis.dataset import MIN_DURATION_S, MIN_SAMPLES, POINT_INPUTS, SIGNALS, Dataset
from tire_start_ros.analysis.diagnosis.start import start_test
from tire_start_ros.analysis.load import SAME_RATE
from tire_start_ros.analysis.stamp_line import SNAP_TOLERANCE
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulator import FIRST_ORDER, MIDPOINT, ZERO_ORDER
from tire_start_ros.model.state_space import state_matrices

FIT_MAX_SAMPLES = 30000
FIT_WINDOWS = 3
BURN_IN_DECAYS = 5.0  # burn-in: this many time constants of the slowest mode (e^-5 < 1 % left)
MODE_OVERSAMPLING = 20.0
HOLDOUT_FRACTION = 0.3
INPUT_NAMES = ("force", "road_height", "actuator_force")
OUTPUT_NAMES = ("x1", "x2")
AT_POINTS = tuple(POINT_INPUTS.values())  # signals of instants, taken like the outputs


class DiagnoseError(ValueError):
    """Data the diagnosis cannot use; the message says what is missing or wrong."""


@dataclass
class Prepared:
    """The data the fit and the choice work on, and what preparing them did."""

    fit: Dataset  # decimated fit part
    record: Dataset  # decimated record the validation part is simulated over (from its start)
    validation_slice: slice  # the validation samples of ``record``
    outputs: list[str]  # the measured outputs compared ("x1", "x2")
    validation: str  # which data the fit % is measured on, for the reader
    notes: list[str] = field(default_factory=list)
    # (simulated from, counted from, to) samples of ``fit``: the windows the fit's error is counted on
    windows: list[tuple[int, int, int]] = field(default_factory=list)
    decimation: int = 1  # q: fit and record are block averages of q samples of the sources
    # the fit data and the validation data (None: a hold-out of the fit data) on the fit data's grid,
    # before decimation: what :func:`with_hold` prepares again
    sources: tuple[Dataset, Dataset | None] | None = None

    @property
    def source_dt(self) -> float:
        """The sample period before decimation: held point samples lag by half of it, whatever q
        (a block's mean is centred half a source sample before the coarser step's centre)."""
        return self.fit.dt / self.decimation

    @property
    def input_dt(self) -> float | None:
        """The inputs' own sample interval where it is not the sources' grid's
        (:attr:`Dataset.input_dt`)."""
        return self.sources[0].input_dt if self.sources is not None else None

    @property
    def hold(self) -> str:
        """How the inputs are taken between their samples (:attr:`Dataset.hold` of the sources:
        decimated, linear inputs are held block means, :func:`decimate`)."""
        return self.sources[0].hold if self.sources is not None else self.fit.hold

    @property
    def validation_part(self) -> Dataset:
        return self.record.slice(self.validation_slice.start, self.validation_slice.stop)

    @property
    def n_validation(self) -> int:
        return self.record.n - self.validation_slice.start


def check(d: Dataset, what: str) -> None:
    """Raise :class:`DiagnoseError` naming what makes ``d`` unusable."""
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
    for name in SIGNALS[1:]:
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


def loader_notes(fit: Dataset, validate: Dataset | None) -> list[str]:
    """What loading did to each data set, prefixed with which one, each note once.

    The one place the loader's notes are labelled: the document and the report show these.
    """
    notes = [f"fit data: {n}" for n in fit.notes]
    if validate is not None:
        notes += [f"validation data: {n}" for n in validate.notes]
    return list(dict.fromkeys(notes))


def _block(a: np.ndarray, q: int, n: int, mean: bool) -> np.ndarray:
    a = np.asarray(a[: n * q], float)
    return a.reshape(n, q).mean(axis=1) if mean else a[::q][:n]


def _linear_block_means(a: np.ndarray, q: int, n: int) -> np.ndarray:
    """The mean over each block of q steps of a signal linear between its samples (the
    trapezoid rule over the block's q + 1 samples; the last block's end sample clipped to the
    record)."""
    a = np.asarray(a, float)
    starts = np.arange(n) * q
    total = 0.5 * (a[starts] + a[np.minimum(starts + q, a.size - 1)])
    for k in range(1, q):
        total = total + a[starts + k]
    return total / q


def _centred_block_means(a: np.ndarray, q: int, n: int) -> np.ndarray:
    """The mean over [t_{qJ} − q·dt/2, t_{qJ} + q·dt/2) of a signal whose every sample holds over
    the half steps either side of it (MIDPOINT): the coarse sample's own cell, so that the coarse
    data are MIDPOINT too. Counted in half steps (2q of them a block), the record's ends held."""
    a = np.asarray(a, float)
    halves = np.repeat(a, 2)  # half step j covers [t_0 + (j − 1)·dt/2, t_0 + j·dt/2): sample j // 2
    lo = 2 * q * np.arange(n) - q + 1
    idx = np.clip(lo[:, None] + np.arange(2 * q)[None, :], 0, halves.size - 1)
    return halves[idx].mean(axis=1)


def decimate(d: Dataset, q: int) -> Dataset:
    """Every q-th output sample; inputs (and slow signals) replaced by their mean over each block
    of q, held over the coarser step: the block's exact mean under the data's hold.

    Inputs linear between samples (FIRST_ORDER) are averaged as linear (trapezoid) and then held
    (the coarse Dataset is ZERO_ORDER; :attr:`Prepared.hold` keeps the sources' hold). Measured
    on clean lsim data at 2 kHz with rough road inputs, decimated by 2: x1 fit 98.99 % against
    99.00 % undecimated; the coarse samples themselves linear between, as before, lost the
    samples between them (98.55 %, no better than a held mean) and made the data look held
    (recalibrations ~3800 apart) and the recalibration `parameter_mismatch`."""
    if q <= 1:
        return d
    every = d.output_every
    if q % every and every % q:
        raise ValueError(f"decimation by {q} would take outputs between their samples (every "
                         f"{every}th measured)")
    n = d.n // q

    def coarse(name: str, a: np.ndarray) -> np.ndarray:
        if name in OUTPUT_NAMES or name in AT_POINTS:
            return _block(a, q, n, mean=False)
        if d.hold == FIRST_ORDER and name in INPUT_NAMES:
            return _linear_block_means(a, q, n)
        if d.hold == MIDPOINT and name in INPUT_NAMES:
            return _centred_block_means(a, q, n)
        return _block(a, q, n, mean=True)

    blocks = {name: None if (a := getattr(d, name)) is None else coarse(name, a) for name in SIGNALS[1:]}
    coarse_hold = MIDPOINT if d.hold == MIDPOINT else ZERO_ORDER  # linear block means are held
    return replace(d.with_signals(t=d.t[: n * q : q], **blocks), hold=coarse_hold,
                   output_every=max(every // q, 1))


# Validation data whose rate agrees with the fit data's to the loader's SAME_RATE (0.1 %) is taken
# sample by sample on the fit data's grid (a 38 Hz mode then off by at most 0.04 Hz): stamp-line
# rates of two bags of one logger differ by ppm, and resampling them held every input one sample
# late from the first instant the grids slipped (found from outside: a clean validation bag at
# 200.0004 Hz gave x1 fit 39 % and `unexplained`). Resampling holds an input from a grid instant
# within the loader's SNAP_TOLERANCE of its stamp, as the loader does.


def resample(d: Dataset, dt: float) -> Dataset:
    """The data on a uniform grid of step dt: inputs held (ZOH), outputs linearly interpolated."""
    t = np.arange(d.t[0], d.t[-1] + 1e-12, dt)
    idx = np.clip(np.searchsorted(d.t, t + SNAP_TOLERANCE * d.dt, side="right") - 1, 0, d.n - 1)
    arrays = {
        name: None if (a := getattr(d, name)) is None
        else np.interp(t, d.t, a) if name in OUTPUT_NAMES or name in AT_POINTS else np.asarray(a)[idx]
        for name in SIGNALS[1:]
    }
    every = d.output_every * d.dt / dt  # measured outputs still on the new grid: still compared there only
    return replace(d.with_signals(t=t, **arrays),
                   output_every=int(round(every)) if abs(every - round(every)) < 1e-6 and every >= 1 else 1)


def highest_mode_hz(p: QuarterCarParams) -> float:
    A, _, _ = state_matrices(p)
    return float(np.max(np.abs(np.linalg.eigvals(A)))) / (2.0 * math.pi)


def decimation_factor(fs: float, f_mode: float, every: int = 1) -> int:
    """The largest q keeping ≥ MODE_OVERSAMPLING samples per period of the mode f_mode, a multiple
    of ``every`` (outputs measured at every such sample only: :attr:`Dataset.output_every`) or, below
    it, a divisor of it: the model is simulated at that rate and compared at the measured samples
    (outputs at 200 Hz under 1 kHz inputs of a 39 Hz wheel mode: simulated at 1 kHz)."""
    q = max(1, int(math.floor(fs / (MODE_OVERSAMPLING * f_mode))))
    if q >= every:
        return every * (q // every)
    return max(d for d in range(1, q + 1) if every % d == 0)


def measured_outputs(fit: Dataset, validate: Dataset | None) -> list[str]:
    """The outputs measured in the fit data (and in the validation data, when given)."""
    both = (fit,) if validate is None else (fit, validate)
    return [o for o in OUTPUT_NAMES if all(getattr(d, o) is not None for d in both)]


def prepare(
    fit: Dataset,
    params: QuarterCarParams,
    validate: Dataset | None,
    recalibrated_mode_hz: Callable[[Dataset, list[str]], float],
) -> Prepared:
    """Check, split and decimate (module docstring). ``recalibrated_mode_hz(data, outputs)`` is the
    highest mode of a quick recalibration on ``data`` (the fit step provides it)."""
    check(fit, "fit data")
    notes = loader_notes(fit, validate)
    if validate is not None:
        check(validate, "validation data")
        outputs = measured_outputs(fit, validate)
        if not outputs:
            raise DiagnoseError("the fit and validation data have no measured output in common")
        if abs(validate.dt - fit.dt) <= SAME_RATE * fit.dt and validate.dt != fit.dt:
            notes.append(
                f"validation data at {1 / validate.dt:.6g} Hz taken sample by sample at the fit data's "
                f"{1 / fit.dt:.6g} Hz ({1e6 * (validate.dt / fit.dt - 1):+.1f} ppm: one rate, two estimates)"
            )
            validate = validate.with_signals(t=validate.t[0] + fit.dt * np.arange(validate.n))
        elif abs(validate.dt - fit.dt) > SAME_RATE * fit.dt:
            notes.append(
                f"validation data resampled from {1 / validate.dt:.6g} Hz to the fit data's "
                f"{1 / fit.dt:.6g} Hz (inputs held, outputs interpolated)"
            )
            validate = resample(validate, fit.dt)
    else:
        outputs = measured_outputs(fit, None)
    for o in OUTPUT_NAMES:
        if o not in outputs:
            notes.append(f"{o} not measured (or not in both data sets): not compared")

    # Decimation: >= MODE_OVERSAMPLING x the highest mode of the nominal model, and of a quick
    # recalibration at that rate (a nominal model far off may have its modes much lower).
    fs = 1.0 / fit.dt
    f_mode = highest_mode_hz(params)
    if fs < 2.0 * f_mode:  # below Nyquist of the model's fastest mode (found from outside: ms read as s)
        notes.insert(0, f"sampled at {fs:.3g} Hz, below twice the highest mode of the given constants "
                        f"({f_mode:.1f} Hz): the data cannot show that mode, so this diagnosis says little "
                        "about the car; if the rate is not the logger's, check the time column's unit "
                        "(milliseconds read as seconds are a rate 1000 times too low)")
    every = math.lcm(fit.output_every, validate.output_every if validate is not None else 1)
    q = decimation_factor(fs, f_mode, every)
    if q > 1:
        first = decimate(fit, q)
        first = first.slice(0, min(first.n, FIT_MAX_SAMPLES, int(0.7 * first.n)))
        if first.n >= MIN_SAMPLES:
            f_rec = recalibrated_mode_hz(first, outputs)
            if f_rec > f_mode:
                f_mode = f_rec
                q = decimation_factor(fs, f_mode, every)
    if q > 1:
        notes.append(
            f"decimated by {q}: {fs:.6g} Hz -> {fs / q:.6g} Hz (>= {MODE_OVERSAMPLING:g} x the "
            f"highest mode, {f_mode:.1f} Hz, of the nominal or a first recalibrated model); inputs averaged "
            "over each block, outputs taken at block starts"
        )
    return _split(fit, validate, q, params, outputs, notes)


def with_hold(prep: Prepared, params: QuarterCarParams, hold: str) -> Prepared:
    """``prep`` again with another :attr:`Dataset.hold` of the inputs (FIRST_ORDER: linear
    between their samples; MIDPOINT: held over the half steps around each): the same decimation,
    split and windows."""
    assert prep.sources is not None, "a Prepared made by prepare()"
    fit, validate = prep.sources
    again = (_with_hold(d, hold) if d is not None else None for d in (fit, validate))
    alt = _split(*again, prep.decimation, params, prep.outputs, list(prep.notes))
    alt.notes = list(dict.fromkeys(alt.notes))  # the windows' note once
    return alt


def _with_hold(d: Dataset, hold: str) -> Dataset:
    """``d`` under ``hold``; under a point-sample hold, an input the loader held onto the grid from
    other instants is its value at the grid instants instead (:attr:`Dataset.force_at_points`).
    Found from outside: inputs sampled at points at 1 kHz under outputs at 200 Hz, held from their
    stamps, lagged half their own sample, and clean records were named a sensor delay of -0.5 ms."""
    if hold == ZERO_ORDER:
        return replace(d, hold=hold)
    points = {name: getattr(d, at) for name, at in POINT_INPUTS.items() if getattr(d, at) is not None}
    return replace(d.with_signals(**points), hold=hold)


def _split(fit: Dataset, validate: Dataset | None, q: int, params: QuarterCarParams, outputs: list[str],
           notes: list[str]) -> Prepared:
    """Decimate by q, split into the fit and validation parts, and choose the fit windows."""
    if validate is None:
        whole = decimate(fit, q)
        n_split = int(round((1.0 - HOLDOUT_FRACTION) * whole.n))
        record, val_slice, fit_data = whole, slice(n_split, whole.n), whole.slice(0, n_split)
        validation = (
            f"last {HOLDOUT_FRACTION:.0%} of the fit data (t >= {whole.t[n_split] - whole.t[0]:.1f} s "
            "from its start), not used for fitting; simulated from the start of the record"
        )
    else:
        fit_data = decimate(fit, q)
        record = decimate(validate, q)
        val_slice = slice(0, record.n)
        validation = f"validation data ({validate.source or 'second data set'}), not used for fitting"
    burn_in = burn_in_samples(params, fit_data.dt)
    first = start_test(fit_data, params, outputs, burn_in)
    moving = first is not None and not first.at_rest
    if moving:
        notes.append(first.note("fit data", fit_data.dt))
    if validate is not None:
        second = start_test(record, params, outputs, burn_in)
        if second is not None and not second.at_rest:
            val_slice = slice(burn_in, record.n)
            notes.append(second.note("validation data", record.dt))
    windows = fit_windows(fit_data.n, burn_in, moving)
    if len(windows) > 1:
        w = windows[0][2] - windows[0][1]
        notes.append(
            f"fit error counted on {len(windows)} windows of {w} samples ({w * fit_data.dt:.0f} s) at the "
            f"start, middle and end of the {fit_data.n} fit samples ({fit_data.n * fit_data.dt:.0f} s), to "
            f"bound the fitting time; each simulated from rest after a burn-in of "
            f"{(windows[1][1] - windows[1][0]) * fit_data.dt:.1f} s"
        )
    if fit_data.n < MIN_SAMPLES or record.n - val_slice.start < MIN_SAMPLES // 2:
        raise DiagnoseError(
            f"too short to fit and validate: {fit_data.n} fit and "
            f"{record.n - val_slice.start} validation samples after decimation"
        )
    return Prepared(fit_data, record, val_slice, outputs, validation, notes, windows, q, (fit, validate))


def burn_in_samples(p: QuarterCarParams, dt: float) -> int:
    """BURN_IN_DECAYS time constants of the slowest mode of ``p`` (1 to 20 s), in samples."""
    A, _, _ = state_matrices(p)
    sigma = float(np.min(-np.linalg.eigvals(A).real))
    seconds = min(max(BURN_IN_DECAYS / sigma if sigma > 0 else 20.0, 1.0), 20.0)
    return int(math.ceil(seconds / dt))


def fit_windows(n: int, burn_in: int, skip_start: bool = False) -> list[tuple[int, int, int]]:
    """(simulated from, counted from, to) of the fit windows of an n-sample fit part; with
    ``skip_start`` (a record not at rest at its start, :mod:`.start`) the first burn-in is not
    counted."""
    first = burn_in if skip_start else 0
    if n - first <= FIT_MAX_SAMPLES:
        return [(0, first, n)]
    w = FIT_MAX_SAMPLES // FIT_WINDOWS
    starts = [first + round(k * (n - first - w) / (FIT_WINDOWS - 1)) for k in range(FIT_WINDOWS)]
    return [(max(a - burn_in, 0), a, a + w) for a in starts]
