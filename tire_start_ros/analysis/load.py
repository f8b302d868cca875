"""Load a bag of measured data into a :class:`~tire_start_ros.analysis.dataset.Dataset`.

Sample times are ``header.stamp`` where the type has one, else the bag's log time (contract §2).
Real stamps are not exact: float-second stamps near the present epoch hold time to ~240 ns, software
stamps jitter, loggers drop and repeat samples, inputs and outputs may come from two clocks. The
grid therefore follows the stamps rather than any one interval:

* **The grid.** For each topic a least-squares line through stamp against sample index
  (stamp ≈ t0 + k·dt; a sample's index is found from the intervals and refined against the line, so a
  dropped sample makes the index jump instead of bending the line). The grid is the line of the
  faster measured output, over the time both outputs cover.
* **Uniform stamps** (99 % of the stamps within :data:`UNIFORM_SCATTER` of a sample of their line,
  outputs and inputs alike: exact integer stamps, float-second stamps, software log times; inputs
  were held from their stamps beyond :data:`SNAP_TOLERANCE` until found from outside that a
  Float64 road height logged 30-400 µs late at 1 kHz came out one sample late half of the time, and
  a clean record was named ``sensor_delay``): the samples are taken as they are, at their grid
  points, with no interpolation (assumption: the sampling is uniform and the stamps carry the
  scatter, as with a hardware-clocked sensor stamped in software). An output sample far off its
  point or behind one already placed (logged late) is dropped and its point interpolated, with a
  note. Stamps further off the line: the outputs are resampled onto the fitted grid (linear
  interpolation) and inputs held from their stamps (zero-order hold), each grid cell fed the held
  input's mean over it.
* **Zero stamps** (``header.stamp`` 0, unstamped): the log time is used, as the live node uses its
  clock for them; noted.
* **Repeated stamps:** the repeat is dropped (the first kept). **Missing samples** (gaps): outputs
  are interpolated across them; inputs placed on the grid are interpolated across gaps of up to
  :data:`SHORT_GAP` samples (the input went on while its messages were lost) and hold the previous
  value across longer ones. The note says how many and where, and warns about the longer ones.
* **Inputs at the grid's rate** with uniform stamps are placed on the output sample nearest to their
  own line: an offset of a fraction of a sample (another clock, or stamped at another point of the
  sample period) is removed and noted. An offset of whole samples is kept: it cannot be told from a
  delay, which is for the analysis to estimate; when an input's samples are the outputs' shifted by a
  constant whole number of samples from first to last, the note says so.
* **Inputs faster than the outputs** (1 kHz under 200 or 300 Hz): the grid is made finer, to one
  that holds the samples of both where the rates' ratio is one of small whole numbers, else to
  about 4 times the inputs' rate (:func:`_input_grid`); the outputs are linear between their
  samples there and :attr:`Dataset.output_every` tells the analysis which samples were measured.
* **Other inputs** (other rates, drifting clocks, scattered stamps): held from their own stamps
  (zero-order hold, contract §1: an input stamped t_n acts on the outputs after t_n), and each grid
  cell [t_k, t_k+1) gets that held input's mean over it, so that every cell carries the impulse that
  acted in it (:func:`_cell_means`; until session 25 the last sample at or before each grid
  instant, which made each change act up to a sample late where the stamps are off the grid). The
  side inputs (ambient, speed), slow by nature, keep the last sample at or before each instant.
* ``measured/x1`` and ``measured/x2`` at different rates or off each other's grid: the slower or
  shifted one is resampled (a cubic spline) onto the grid.
* NaN/Inf samples: dropped; outputs are interpolated across them, inputs hold the previous value.
  More than :data:`MAX_BAD_FRACTION` of a topic's samples bad is refused.

Everything the loader had to do goes into ``Dataset.notes``. Data it cannot use raises
:class:`LoadError` with what is missing or wrong: no measured output, no input at all, too short to
fit (:data:`MIN_SAMPLES`, :data:`MIN_DURATION_S`), an unreadable bag.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from tire_start_ros.analysis.dataset import MIN_DURATION_S, MIN_SAMPLES, Dataset
from tire_start_ros.analysis.stamp_line import SNAP_TOLERANCE, StampLine, fit_line
from tire_start_ros.bags.reader import BagError, BagReader
from tire_start_ros.bags.topics import TOPIC_TYPES

MAX_BAD_FRACTION = 0.05
# Two streams are at the same rate when their fitted intervals agree to this fraction.
SAME_RATE = 1e-3
# Gaps up to this many samples are "a few dropped samples"; longer ones get a warning in the note.
SHORT_GAP = 10
# Scatter about the fitted line below this is integer rounding of an exact rate: not worth a note.
SCATTER_NOTE_NS = 1.0
# Outputs: uniform sampling with scattered stamps (software log times jitter by a tenth of a sample
# and more) while 99 % of the samples lie within this fraction of a sample of their grid point
# (assumption: up to a quarter period the scatter is in the stamps, not in the sampling). A sample
# further off than OFF_GRID, or behind a sample already placed (logged late, reordered), is dropped
# and its grid point interpolated; more than MAX_OFF_GRID_FRACTION of those and the whole topic is
# resampled instead. One threshold on the largest deviation (SNAP_TOLERANCE) made two late messages
# in 6000 or ±10 % log-time jitter interpolate every sample (found from outside: a clean bag was
# then called `unexplained`).
UNIFORM_SCATTER = 0.25
OFF_GRID = 0.3
MAX_OFF_GRID_FRACTION = 0.01

OUTPUTS = ("measured/x1", "measured/x2")
MODEL_INPUTS = ("wheel/force", "road/height", "suspension/actuator_force")
SIDE_INPUTS = ("ambient/temperature", "vehicle/speed")
TPMS = ("measured/tire_temperature", "measured/tire_pressure")
ALL_TOPICS = OUTPUTS + MODEL_INPUTS + SIDE_INPUTS + TPMS


# Inputs faster than the outputs go on a grid r times finer than the outputs' (:func:`_input_grid`),
# r at most MAX_INPUT_RATIO (memory: a 10-minute record at 200 Hz outputs is 12 M samples at r =
# 100), the rates' ratio r/m tried with m up to MAX_REFINE; beyond, they are averaged onto the
# outputs' grid.
MAX_INPUT_RATIO = 100
MAX_REFINE = 10

# A sample stamped less than this fraction of the median interval after the one before is a repeat
# (:func:`_drop_repeats`).
NEAR_REPEAT = 0.5


class LoadError(ValueError):
    """The bag cannot be turned into data the analysis can use; the message says why."""


def _hz(dt: float) -> str:
    return f"{1.0 / dt:.4g} Hz"


def _read(reader: BagReader, names: dict[str, str],
          notes: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Topic key → (sample times ns, values), sorted by time. ``names``: key → the bag's name.
    A header.stamp of 0 is unstamped: the bag layer gives its log time (the node's rule), noted."""
    arrays = reader.read_arrays(names.values())
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for key, name in names.items():
        a = arrays.get(name)
        if a is None:
            continue
        contract = TOPIC_TYPES.get(key)
        if contract is not None and a.type_name != contract:  # replay refuses it; the analysis says so
            notes.append(f"{key}: stored as {a.type_name}, not the contract's {contract}: its value is "
                         "read as the signal")
        if a.unstamped:
            notes.append(f"{key}: {a.unstamped} of {len(a)} messages had header.stamp 0 (unstamped): their "
                         "log time is used, as the node uses its clock for them")
        t, v = a.stamps_ns, a.values
        if len(t) > 1 and np.any(np.diff(t) < 0):
            order = np.argsort(t, kind="stable")
            t, v = t[order], v[order]
        out[key] = (t, v)
    return out


def _drop_bad(key: str, t: np.ndarray, v: np.ndarray, how: str,
              notes: list[str]) -> tuple[np.ndarray, np.ndarray]:
    bad = ~np.isfinite(v)
    nbad = int(bad.sum())
    if not nbad:
        return t, v
    frac = nbad / len(v)
    if frac > MAX_BAD_FRACTION:
        raise LoadError(f"{key}: {nbad} of {len(v)} samples ({100 * frac:.1f} %) are NaN or Inf, more than "
                        f"the {100 * MAX_BAD_FRACTION:.0f} % that can be bridged; clean the data first")
    if nbad == len(v):
        raise LoadError(f"{key}: every sample is NaN or Inf")
    notes.append(f"{key}: {nbad} of {len(v)} samples ({100 * frac:.2f} %) were NaN/Inf; dropped, {how}")
    return t[~bad], v[~bad]


def _median_dt_ns(t: np.ndarray) -> float:
    d = np.diff(t)
    d = d[d > 0]
    return float(np.median(d)) if len(d) else 0.0


def _drop_repeats(key: str, t: np.ndarray, v: np.ndarray, notes: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Samples whose stamp repeats the one before, or that repeat its value less than
    ``NEAR_REPEAT`` of the median interval after it: the later dropped, the first kept (t sorted).

    The second rule because a message logged twice with another log time (found from outside: one
    x1 message of 8000 written again 0.3 ms later, at 200 Hz) is otherwise one sample too many: every
    later stamp's index is off by one, the stream's grid line tilts (+160 ppm) and the whole record
    is resampled (a clean record was named ``unexplained``). Less than half an interval is where the
    grid's indexing (stamp_line.fit_line) would give both the same index. The value must repeat
    too: two different samples that close are a late sample beside its neighbour, which the grid
    sorts out (it drops the one off its grid point)."""
    d = np.diff(t)
    exact = np.concatenate([[False], d <= 0])
    close = (d > 0) & (d < NEAR_REPEAT * _median_dt_ns(t)) & (v[1:] == v[:-1])
    near = np.concatenate([[False], close])
    if exact.any():
        notes.append(f"{key}: {int(exact.sum())} repeated stamp(s) (a sample logged twice, or a stuck "
                     "clock); each repeat dropped, the first sample of the stamp kept")
    if near.any():
        first = float(t[np.flatnonzero(near)[0]] - t[0]) * 1e-9
        notes.append(f"{key}: {int(near.sum())} sample(s) stamped less than {NEAR_REPEAT:g} of an "
                     f"interval after the one before with its value (first at {first:.3f} s; a message "
                     "logged twice with another time): each dropped, the earlier kept")
    keep = ~(exact | near)
    return t[keep], v[keep]


def _resample(p: np.ndarray, v: np.ndarray, j: np.ndarray, cubic: bool) -> np.ndarray:
    """An output's samples at positions ``p`` (in grid samples, increasing) at the grid points ``j``:
    with ``cubic`` (a stream uniform on its own line) a cubic spline through them (not-a-knot),
    linear outside their span; else linear (stamps scattered beyond a tenth of a sample carry
    the timing error, which a spline's overshoot amplifies: 5.7 against 5 µm on a 100 µm sine).

    Why not linear: an output logged at a lower rate than the other is resampled between its
    samples, and linear interpolation there cuts the peaks of what moves fast against that rate
    (by (ω·h)²/8: 11 % of a 15 Hz wheel hop in a body sensor at 100 Hz), an error that follows the
    inputs and looked like structure (found from outside: a perfect-model record with x2 at half
    x1's rate was named ``unexplained``, its tire damping 22 × nominal). A cubic's error is
    (ω·h)⁴/384, 0.2 % there."""
    if not cubic or len(p) < 4:
        return np.interp(j, p, v)
    out = CubicSpline(p, v, extrapolate=False)(j)
    outside = ~np.isfinite(out)
    if outside.any():
        out[outside] = np.interp(j[outside], p, v)
    return out


def _zoh(p_in: np.ndarray, v_in: np.ndarray, grid: np.ndarray, before: float | None) -> np.ndarray:
    """The last input sample at or before each grid point; ``before`` (or the first) earlier."""
    idx = np.searchsorted(p_in, grid, side="right") - 1
    out = v_in[np.clip(idx, 0, None)].astype(float)
    if before is not None:
        out[idx < 0] = before
    return out


def _cell_means(p_in: np.ndarray, v_in: np.ndarray, j: np.ndarray, before: float | None) -> np.ndarray:
    """The mean over each grid cell [j, j + 1) of the input held from its own stamps ``p_in`` (in
    grid samples, increasing): what the model, holding each grid value over its cell, must be fed
    for the input's impulse in every cell to be the one that acted (contract §1: a sample holds
    until the next). ``before`` (or the first value) before the first stamp.

    Why not the last sample at or before each grid point: where the stamps are off the grid (a
    free-running logger's period jitters, so its stamps wander off any line), each change of the
    input then acts up to a whole sample late, at random; found from outside: a record of an exact
    zero-order-hold simulation at stamps 2 ms ± 0.3 ms apart fitted the true constants at 89.5 %
    and was called ``unexplained`` (99.0 % with the stamps on a grid)."""
    p = np.asarray(p_in, float)
    v = np.asarray(v_in, float)
    first = float(v[0]) if before is None else float(before)
    # the running integral of the held input at each stamp, from the first cell edge on
    x0 = min(float(j[0]), float(p[0]))
    widths = np.diff(np.concatenate([p, [max(float(j[-1]) + 1.0, float(p[-1]))]]))
    at_stamp = np.concatenate([[0.0], np.cumsum(v * widths)])[:-1] + first * (p[0] - x0)

    def integral(x: np.ndarray) -> np.ndarray:
        i = np.searchsorted(p, x, side="right") - 1
        inside = i >= 0
        out = first * (x - x0)
        k = i[inside]
        out[inside] = at_stamp[k] + v[k] * (x[inside] - p[k])
        return out

    edges = np.concatenate([j, [float(j[-1]) + 1.0]])
    return np.diff(integral(edges))


def _gap_note(key: str, line: StampLine, g0: float, dt_s: float, how: str, made_up: str) -> str | None:
    gaps = line.gaps()
    if not gaps:
        return None
    missing = sum(m for _, m in gaps)
    where = ", ".join(f"{m} at {(t - g0) * 1e-9:.3f} s" for t, m in gaps[:5])
    where += ", ..." if len(gaps) > 5 else ""
    note = f"{key}: {missing} missing sample(s) in {len(gaps)} gap(s) ({where} from the start): {how}"
    longest = max(m for _, m in gaps)
    if longest > SHORT_GAP:
        note += (f"; the longest, {longest} samples ({longest * dt_s:.3g} s), is more than a few: the "
                 f"model is {made_up} made-up data there (cut the record at the gap if it matters)")
    return note


def _span_ms(ns: float) -> str:
    return f"{ns * 1e-6:.3g} ms" if abs(ns) >= 1e5 else f"{ns * 1e-3:.3g} µs"


def _scatter_note(key: str, line: StampLine, b: float) -> str:
    return (f"{key}: stamps scatter by up to {_span_ms(line.scatter)} ({100 * line.scatter / b:.2g} % of a "
            f"sample) about a uniform {_hz(line.step * 1e-9)} grid (least squares through stamp against "
            "sample index; e.g. float-second or software stamps): the samples kept as they are, on that grid")


def _grid_points(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(grid index of each sample, which samples keep theirs, the 99th percentile of the kept
    samples' distance to it) for positions ``p`` in samples of the grid, in arrival order."""
    r = np.rint(p)
    dev = np.abs(p - r)
    keep = dev <= OFF_GRID
    if len(r) > 1:  # on or behind a grid point already taken: a late (reordered) message
        placed = np.maximum.accumulate(np.where(keep, r, -np.inf))
        keep[1:] &= r[1:] > placed[:-1]
    q99 = float(np.quantile(dev[keep], 0.99)) if keep.any() else math.inf
    return r, keep, q99


def _uniform(p: np.ndarray) -> bool:
    _, keep, q99 = _grid_points(p)
    return q99 <= UNIFORM_SCATTER and 1.0 - float(np.mean(keep)) <= MAX_OFF_GRID_FRACTION


def _output_notes(outputs: list[str], ref: str, lines: dict, full: dict, pos: dict, on_grid: dict,
                  same_rate: dict, b: float, span: tuple[int, int]) -> list[str]:
    """What was done to the outputs to put them on the grid of ``ref``."""
    notes: list[str] = []
    line = lines[ref]
    twins = [k for k in outputs if k != ref and np.array_equal(full[k], full[ref])]
    alike = f" (and {', '.join(twins)}, on the same stamps)" if twins else ""
    if not on_grid[ref]:
        notes.append(f"{ref}{alike}: stamps not uniform (up to {line.scatter / b:.2g} of a sample, "
                     f"{_span_ms(line.scatter)}, off the least-squares line through stamp against sample "
                     f"index); resampled (linear interpolation) onto that line's uniform {_hz(b * 1e-9)} "
                     f"grid (the median interval was {_median_dt_ns(full[ref]) * 1e-6:.6g} ms)")
    elif line.scatter > SCATTER_NOTE_NS:
        notes.append(_scatter_note(f"{ref}{alike}", line, b))
    for k in outputs:
        if k == ref or k in twins:
            continue
        how = "cubic spline" if lines[k].uniform else "linear interpolation"
        if not same_rate[k]:
            x1, x2 = (lines[o].step * 1e-9 for o in OUTPUTS)
            notes.append(f"measured/x1 at {_hz(x1)} and measured/x2 at {_hz(x2)}: {k} resampled "
                         f"({how}) onto the faster one's uniform {_hz(b * 1e-9)} grid over the time "
                         "both cover")
        elif not on_grid[k]:
            dev = pos[k] - np.rint(pos[k])
            notes.append(f"{k}: stamps off {ref}'s grid (by {float(np.median(dev)):+.2f} of a sample "
                         f"typically, up to {float(np.max(np.abs(dev))):.2f}): resampled "
                         f"({how}) onto it")
        elif lines[k].scatter > SCATTER_NOTE_NS:
            notes.append(_scatter_note(k, lines[k], b))
    j0, j1 = span
    if len(outputs) == 2 and (abs(pos[OUTPUTS[0]][0] - pos[OUTPUTS[1]][0]) > SNAP_TOLERANCE
                              or abs(pos[OUTPUTS[0]][-1] - pos[OUTPUTS[1]][-1]) > SNAP_TOLERANCE):
        first, last = (float(pos[OUTPUTS[1]][i] - pos[OUTPUTS[0]][i]) for i in (0, -1))
        notes.append(f"measured/x1 and measured/x2 do not start and end together (x2's first stamp "
                     f"{first:+.2f} and its last {last:+.2f} samples from x1's; a jitter of the log times "
                     f"does this too): the grid spans the {j1 - j0 + 1} samples both cover")
    return notes


def _input_positions(key: str, t: np.ndarray, line: StampLine | None, a: float, b: float, n: int,
                     ref_line: StampLine, notes: list[str]) -> tuple[np.ndarray, int | None]:
    """Where an input's samples (stamps ``t``, ns) sit on the grid origin a, step b, in samples, and
    the whole samples it was shifted by (None: not placed on the grid, its stamps as they are).

    At the grid's rate with stamps as uniform as the outputs must be (:func:`_uniform`): on the grid
    point nearest to its own line (a sub-sample offset removed, whole samples kept). Otherwise: its
    stamps as they are.
    """
    p = (t - a) / b
    if line is None or abs(line.step / b - 1.0) > SAME_RATE:
        return p, None
    slip = abs(line.step - b) * max(int(line.index[-1]), n) / b
    if slip > SNAP_TOLERANCE:
        notes.append(f"{key}: at {_hz(line.step * 1e-9)} against the measurements' {_hz(b * 1e-9)} "
                     f"({(line.step / b - 1.0) * 1e6:+.0f} ppm: two clocks?); its samples slip by {slip:.2g} "
                     "against the grid over the record; held from its stamps (zero-order hold), averaged "
                     "over each grid cell")
        return p, None
    if not _uniform((t - line.origin) / line.step):
        notes.append(f"{key}: stamps scattered by up to {line.scatter / line.step:.2g} of a sample about a "
                     "uniform grid; held from its stamps (zero-order hold), averaged over each grid cell")
        return p, None
    if not line.uniform:  # as uniform as the outputs are asked to be: the scatter is in the stamps
        notes.append(_scatter_note(key, line, b))
    mid = line.index[-1] / 2.0
    offset = (line.origin + line.step * mid - a) / b - mid  # where its index 0 lands on the grid
    shift = int(np.rint(offset))
    frac = offset - shift
    if abs(frac) > SNAP_TOLERANCE:
        notes.append(f"{key}: stamped {frac:+.2f} of a sample ({_span_ms(frac * b)}) off the measurements' "
                     "grid at the same rate (another clock, or stamped at another point of the sample "
                     "period): each sample placed on the nearest measurement instant")
    if shift and int(line.index[-1]) == int(ref_line.index[-1]):
        notes.append(f"{key}: its samples are the measurements' shifted by {shift:+d} sample(s) "
                     f"({shift * b * 1e-6:+.4g} ms) from first to last: a clock offset or a delay, which the "
                     "stamps cannot tell apart; left as stamped (estimating a delay is the analysis's job)")
    return np.rint((t - line.origin) / line.step) + shift, shift


def _bridge_short_gaps(held: np.ndarray, line: StampLine, shift: int, p: np.ndarray, v: np.ndarray,
                       j0: int) -> np.ndarray:
    """Grid points inside a gap of at most SHORT_GAP missing samples: linear interpolation of the
    samples either side (the input went on while its messages were lost; holding the last value
    instead cost 0.4 point of x1 fit for three lost samples in the test record)."""
    interp = np.interp(np.arange(j0, j0 + len(held), dtype=float), p, v)
    d = np.diff(line.index)
    for i in np.flatnonzero((d > 1) & (d - 1 <= SHORT_GAP)):
        lo = max(int(line.index[i]) + shift + 1 - j0, 0)
        hi = min(int(line.index[i + 1]) + shift - j0, len(held))
        if hi > lo:
            held[lo:hi] = interp[lo:hi]
    return held


def _input_grid(steps: list[float], b: float) -> tuple[int, int]:
    """(r, m) when the fastest model input is logged at r/m (whole numbers, m up to
    :data:`MAX_REFINE`, 2 <= r <= :data:`MAX_INPUT_RATIO`) times the outputs' rate (1 kHz under 200 Hz:
    (5, 1); under 300 Hz: (10, 3)): the data then go on a grid r times finer than the outputs',
    which holds every input sample (every m-th of it) and every output sample (every r-th); (r, 0)
    for a faster rate at no such ratio (a grid about 4 times the inputs' rate); else (1, 1).

    Why: the analysis then takes the inputs between their samples as it chooses (held, or linear,
    from their values at the finer instants) and averages them over what it simulates as it
    decimates fast data (prepare.decimate). Held from their stamps onto the outputs' grid, the
    linear hold had only their values at the output instants and lost the samples between. Found
    from outside: clean 1 kHz inputs under 200 Hz outputs were named ``parameter_mismatch`` (wheel
    mass +7 %; in this project's own such record tire damping 61 x nominal), under 300 Hz outputs
    wheel mass +2.2 % and under 400 Hz ``unexplained``. ``steps``: the model inputs' intervals, ``b``
    the outputs' (ns)."""
    if not steps:
        return 1, 1
    ratio = b / min(steps)  # the fastest input's; slower ones are held from their stamps onto the grid
    if ratio < 1.0 + SAME_RATE:
        return 1, 1
    for m in range(1, MAX_REFINE + 1):
        r = int(round(ratio * m))
        if abs(ratio * m - r) <= SAME_RATE * r:
            return (r, m) if 2 <= r <= MAX_INPUT_RATIO else (1, 1)
    # No such ratio (392 Hz outputs under 1 kHz inputs): a grid some 4 times finer than the inputs;
    # the held inputs' means over its cells and their values at its instants then err by at most
    # the eighth of an input sample by which a cell holding a stamp mixes two samples.
    r = 4 * math.ceil(ratio)
    return (r, 0) if r <= MAX_INPUT_RATIO else (1, 1)


def _ordinal(k: int) -> str:
    return f"{k}{'th' if 10 <= k % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(k % 10, 'th')}"


def load_bag(path: str | os.PathLike[str], namespace: str | None = None) -> Dataset:
    """The measured data of a bag on one uniform grid (see the module docstring)."""
    path = Path(path)
    try:
        reader = BagReader(path)
    except BagError as exc:
        raise LoadError(f"cannot read the bag: {exc}") from None
    names = {k: n for k in ALL_TOPICS if (n := reader.resolve(k, namespace)) is not None}
    available = ", ".join(sorted(reader.topics())) or "no topics at all"
    where = f" under namespace {namespace!r}" if namespace else ""
    stamp_notes: list[str] = []
    try:
        series = _read(reader, names, stamp_notes)
    except BagError as exc:
        raise LoadError(f"cannot read the bag: {exc}") from None
    notes: list[str] = [f"{path.name}: {w}" for w in reader.warnings]  # after reading: skipped chunks too
    notes += stamp_notes

    # A topic can be missing because the file was cut before it (the reader's warnings say so).
    why = "".join(f"; {w}" for w in reader.warnings if "truncated" in w or "corrupt" in w)
    outputs = [k for k in OUTPUTS if k in series]
    if not outputs:
        spaces = sorted({t.strip("/")[: -len(k) - 1] for t in reader.topics() for k in OUTPUTS
                         if t.strip("/").endswith("/" + k)} - {(namespace or "").strip("/")})
        hint = (f"; measured topics are under {', '.join('/' + n for n in spaces)}: give --namespace "
                f"{'/' + spaces[0]}" if spaces else "")  # found from outside: a whole car's bag
        raise LoadError(f"{path}: no measured/x1 or measured/x2 topic{where}: nothing to compare the model "
                        f"with (the bag has {available}{why}){hint}")
    inputs = [k for k in MODEL_INPUTS if k in series]
    if not inputs:
        raise LoadError(f"{path}: no input topic{where} (wheel/force, road/height or suspension/"
                        f"actuator_force): nothing drives the model (the bag has {available}{why})")

    raw_count = {k: len(series[k][0]) for k in series}
    for k in list(series):
        series[k] = _drop_repeats(k, *series[k], notes)
    origin_ns = int(min(series[k][0][0] for k in outputs))
    # Lines through every stamp (NaN samples included: their time is real), then the bad values out.
    full = {k: (t - origin_ns).astype(float) for k, (t, _) in series.items()}
    lines = {k: fit_line(t) for k, t in full.items()}
    for k in list(series):
        t, v = series[k]
        how = "interpolated across" if k in OUTPUTS or k in TPMS else "the previous value held"
        t, v = _drop_bad(k, t, v, how, notes)
        series[k] = ((t - origin_ns).astype(float), v)

    # -- the grid: the faster output's line ---------------------------------------------------------
    for k in outputs:
        if lines[k] is None:
            raise LoadError(f"{path}: {k} has {raw_count[k]} sample(s) at one instant: too short to fit "
                            f"(need at least {MIN_SAMPLES} samples over {MIN_DURATION_S:g} s)")
    fastest = min(lines[k].step for k in outputs)
    ref = next(k for k in outputs if lines[k].step <= fastest * (1.0 + SAME_RATE))
    a, b = lines[ref].origin, lines[ref].step
    pos = {k: (full[k] - a) / b for k in outputs}  # every stamp, in samples of the grid
    same_rate = {k: abs(lines[k].step / b - 1.0) <= SAME_RATE for k in outputs}
    on_grid = {k: bool(same_rate[k] and _uniform(pos[k])) for k in outputs}
    j0 = max(math.ceil(pos[k][0] - SNAP_TOLERANCE) for k in outputs)
    j1 = min(math.floor(pos[k][-1] + SNAP_TOLERANCE) for k in outputs)
    n = j1 - j0 + 1 if j1 >= j0 else 0
    dt_s = b * 1e-9
    duration = (n - 1) * dt_s if n > 0 else 0.0
    if n < MIN_SAMPLES or duration < MIN_DURATION_S:
        raise LoadError(f"{path}: too short to fit: {max(n, 0)} samples over {max(duration, 0.0):.3g} s of "
                        f"measured data (need at least {MIN_SAMPLES} samples and {MIN_DURATION_S:g} s)")
    j = np.arange(j0, j0 + n, dtype=float)
    g0 = a + b * j0  # ns from the origin, the first grid instant
    t_rel = np.arange(n) * dt_s

    # -- outputs ---------------------------------------------------------------------------------
    values: dict[str, np.ndarray | None] = dict.fromkeys(OUTPUTS)
    for k in outputs:
        t, v = series[k]
        p = (t - a) / b
        if on_grid[k]:  # the samples as they are at their grid points; gaps interpolated
            r, keep, _ = _grid_points(p)
            if not keep.all():
                notes.append(f"{k}: {int(np.sum(~keep))} of {len(keep)} samples logged more than "
                             f"{OFF_GRID:g} of a sample off their grid point or behind a later one (late, "
                             "reordered): dropped, their grid points interpolated from the neighbours")
            idx, v = r[keep].astype(np.int64), v[keep]
            out = np.interp(j, idx.astype(float), v)
            inside = (idx >= j0) & (idx < j0 + n)
            out[idx[inside] - j0] = v[inside]
        else:
            out = _resample(p, v, j, cubic=lines[k].uniform)
        values[k] = out
    notes += _output_notes(outputs, ref, lines, full, pos, on_grid, same_rate, b, (j0, j1))
    for k in outputs:
        if same_rate[k]:
            note = _gap_note(k, lines[k], g0, dt_s, "outputs resampled (linear interpolation) across them",
                             "compared with")
            if note:
                notes.append(note)

    # -- inputs faster than the outputs: a finer grid that holds the samples of both --------------
    steps = [lines[k].step for k in inputs if lines[k] is not None]
    r, m_in = _input_grid(steps, b)
    if r > 1:
        in_dt = min(steps) * 1e-9  # the fastest input's interval
        shared = max(steps) <= (1.0 + SAME_RATE) * min(steps)
        on = ("kept on the inputs' grid" if m_in == 1 else
              f"on a {_hz(dt_s / r)} grid that holds every input sample (every {_ordinal(m_in)} sample; "
              "between them held or linear, as the diagnosis chooses)" if m_in else
              f"on a {_hz(dt_s / r)} grid, about 4 times the inputs' rate (no ratio of small whole numbers "
              "to the outputs'), the inputs held or linear between their samples as the diagnosis "
              "chooses")
        notes.append(f"outputs at {_hz(dt_s)}, inputs at {_hz(in_dt)}{'' if shared else ' (the fastest)'}: "
                     f"the data {on}, the outputs "
                     f"linear between their own samples there and compared only at those (every "
                     f"{_ordinal(r)} sample)")
        fine = np.arange((n - 1) * r + 1, dtype=float) / r
        values = {k: None if v is None else np.interp(fine, np.arange(n, dtype=float), v)
                  for k, v in values.items()}
        b, dt_s = b / r, dt_s / r
        n = (n - 1) * r + 1
        j = np.arange(j0 * r, j0 * r + n, dtype=float)
        t_rel = np.arange(n) * dt_s

    # -- inputs, held onto the grid --------------------------------------------------------------
    held: dict[str, np.ndarray | None] = {}
    at_points: dict[str, np.ndarray] = {}  # inputs held from their own stamps: values at the grid instants
    faster: list[float] = []  # the sample intervals (s) of those logged faster than the grid
    for k in MODEL_INPUTS + SIDE_INPUTS:
        if k not in series:
            held[k] = None
            continue
        t, v = series[k]
        line = lines[k]
        side = k in SIDE_INPUTS  # slow signals: the first value also before it arrived
        p, shift = _input_positions(k, t, line, a, b, n, lines[ref], notes)
        if shift is None and not side:  # stamps as they are: the held input's mean over each cell
            held[k] = _cell_means(p, v, j, 0.0)
            at_points[k] = np.interp(j, p, v, left=0.0)
            if line is not None and line.step < (1.0 - SAME_RATE) * b:
                faster.append(line.step * 1e-9)
        else:
            held[k] = _zoh(p, v, j + SNAP_TOLERANCE, None if side else 0.0)
        step_in = line.step / b if line is not None else 1.0  # its interval, in samples of the grid
        if shift is not None:
            held[k] = _bridge_short_gaps(held[k], line, shift, p, v, j0)
            how = (f"interpolated (linear) across gaps of up to {SHORT_GAP} samples, the previous value held "
                   "across longer ones")
        else:
            how = "the previous value held across them"
        if line is not None and abs(step_in - 1.0) <= SAME_RATE:
            note = _gap_note(k, line, g0, dt_s, how, "driven by")
            if note:
                notes.append(note)
        late = int(np.sum(j + SNAP_TOLERANCE < p[0]))
        if late and not side:
            notes.append(f"{k}: starts {late * dt_s:.3g} s after the measurements; 0 held before its "
                         "first sample")
        elif late:
            notes.append(f"{k}: starts {late * dt_s:.3g} s after the measurements; its first value held "
                         "before it")
        early = int(np.sum(j > p[-1] + max(step_in, 1.0)))
        if early:
            notes.append(f"{k}: ends {early * dt_s:.3g} s before the measurements; its last value held "
                         "after it")
        if r > 1 and k in MODEL_INPUTS:
            if line is not None and not shared and line.step > (1.0 + SAME_RATE) * in_dt * 1e9:
                notes.append(f"{k} at {_hz(line.step * 1e-9)}, slower than the fastest input: held from its "
                             f"stamps onto the {_hz(dt_s)} grid, or linear between its samples, as the "
                             "diagnosis chooses")
        elif line is not None and abs(line.step - b) > 0.01 * b:
            notes.append(f"{k} at {_hz(line.step * 1e-9)}, held per sample (zero-order hold) onto the "
                         f"{_hz(dt_s)} grid of the measurements")
    for k in TPMS:
        if k in series:
            t, v = series[k]
            held[k] = np.interp(j, (t - a) / b, v)
        else:
            held[k] = None
    missing = [k for k in MODEL_INPUTS if k not in series]
    if missing:
        notes.append(f"absent inputs taken as zero: {', '.join(missing)}")

    z = np.zeros(n)
    start_iso = np.datetime64(origin_ns + int(round(g0)), "ns").astype("datetime64[ms]")
    notes.insert(0, f"{path.name}: {n} samples at {_hz(dt_s)} ({duration:.1f} s) from {start_iso} UTC; "
                    f"outputs {', '.join(outputs)}; inputs {', '.join(inputs)}")
    input_dt = float(np.median(faster)) if faster and max(faster) <= 1.01 * min(faster) else None
    if r > 1 and m_in != 1 and shared:  # the inputs at another interval than the finer grid's: theirs
        input_dt = in_dt
    return Dataset(
        t=t_rel,
        force=held["wheel/force"] if held["wheel/force"] is not None else z.copy(),
        road_height=held["road/height"] if held["road/height"] is not None else z.copy(),
        actuator_force=held["suspension/actuator_force"] if held["suspension/actuator_force"] is not None
        else z.copy(),
        x1=values["measured/x1"], x2=values["measured/x2"],
        ambient_c=held["ambient/temperature"], speed=held["vehicle/speed"],
        tire_temperature_c=held["measured/tire_temperature"], tire_pressure_pa=held["measured/tire_pressure"],
        source=str(path), notes=notes,
        force_at_points=at_points.get("wheel/force"), road_height_at_points=at_points.get("road/height"),
        actuator_force_at_points=at_points.get("suspension/actuator_force"), input_dt=input_dt,
        output_every=r,
    )


__all__ = ["LoadError", "load_bag"]
