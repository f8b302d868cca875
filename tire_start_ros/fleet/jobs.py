"""What a worker does for one bag: diagnose it, or replay it and compare with what it recorded.

Each job runs in a Dask worker process and returns a plain dict (JSON types only), so nothing but
numbers and text crosses the network and only the client writes the store. The work is the same
functions ``tire-start diagnose`` and ``tire-start replay`` call (``analysis.load.load_bag``,
``analysis.diagnosis.diagnose`` with the parameter file's warm-up settings and soak,
``Diagnosis.to_json(label=labelled_signature)``; ``runtime.replay.replay``), so a fleet row is what
the single-bag command prints for that bag.

Bad input (an unreadable, empty or corrupt bag, no measured topic, too short, no recorded output to
compare) is returned as ``{"status": "error", "reason": ..., "error": ...}`` and tried once: it
would fail the same way again. Anything else (a bug, memory) raises, so Dask retries the bag once
(``retries=1``) and the client records the second failure.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from tire_start_ros.bags.mcap_file import BagError
from tire_start_ros.bags.reader import BagReader
from tire_start_ros.bags.topics import DIAGNOSTICS, JOINT_STATE, OUTPUT_TOPICS
from tire_start_ros.fleet.discover import corners, topic_namespace, vehicle_of

# The default --against of fleet replay: the suspension outputs (one value each) the bag holds.
SUSPENSION_OUTPUTS = ("suspension/x1", "suspension/x2", "suspension/tire_wrench", "suspension/strut_wrench")
COMPARABLE_OUTPUTS = tuple(t for t, ty in OUTPUT_TOPICS.items() if ty not in (DIAGNOSTICS, JOINT_STATE))


# The topics that make a corner (a namespace of its own in a whole car's bag), per job.
CORNER_TOPICS = {"diagnose": ("measured/x1", "measured/x2"), "replay": SUSPENSION_OUTPUTS}


def bag_corners(path: Path, job: str) -> list[str]:
    """The corners of the bag for ``job`` (:func:`discover.corners`; [] when it has none)."""
    return corners(BagReader(path).topics(), CORNER_TOPICS[job])


def _bag_info(path: Path, corner: str | None = None) -> tuple[BagReader, dict[str, Any]]:
    """The reader, and the ``bags`` row's facts: namespace, vehicle, start time, duration.
    ``corner``: the namespace to take ("" the root); None: the one the topics are under."""
    reader = BagReader(path)
    namespace = topic_namespace(reader.topics()) if corner is None else (corner or None)
    start = duration = None
    meta = reader.metadata
    # metadata.yaml counts only where the file agrees with it and is whole (found from outside: a
    # cut file beside its original metadata.yaml was stored as 20 s long, 12 s of it diagnosed)
    agrees = not reader.recovered and not any("disagrees" in w for w in reader.warnings)
    if meta is not None and agrees:
        try:
            start = int(meta["starting_time"]["nanoseconds_since_epoch"]) * 1e-9
            duration = int(meta["duration"]["nanoseconds"]) * 1e-9
        except (KeyError, TypeError, ValueError):
            start = duration = None
    if start is None and path.is_file() and not reader.recovered:
        start, duration = _mcap_span(path)
    if start is None:  # a truncated file (no summary): from the messages it still holds
        span = reader.time_range_ns()
        if span is not None:
            start, duration = span[0] * 1e-9, (span[1] - span[0]) * 1e-9
    return reader, {"namespace": namespace, "vehicle": vehicle_of(meta, namespace),
                    "start_time": start, "duration_s": duration}


def _mcap_span(path: Path) -> tuple[float | None, float | None]:
    """(first log time s, duration s) from a bare .mcap file's statistics, None when it has none."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            stats = make_reader(fh).get_summary().statistics
        if stats is None or not stats.message_count:
            return None, None
        return stats.message_start_time * 1e-9, (stats.message_end_time - stats.message_start_time) * 1e-9
    except Exception:  # noqa: BLE001 - a damaged file: the span is unknown, the job reports the damage
        return None, None


def classify(message: str) -> str:
    """A short reason for the ``errors`` table, so a summary can count failures by kind."""
    m = message.lower()
    for needle, reason in (
        ("empty file", "empty bag"),
        ("no such bag", "missing bag"),
        ("not a bag", "not a bag"),
        ("(truncated or unfinished)", "truncated bag"),  # before "no ... topic": the cut is the why
        ("a truncated mcap file", "truncated bag"),  # cut inside its header
        ("no measured/x1 or measured/x2", "no measured topic"),
        ("no input topic", "no input topic"),
        ("no wheel/force", "no input topic"),
        ("too short", "too short"),
        ("nan or inf", "bad samples"),
        ("no recorded output", "no recorded outputs"),
        ("cannot decode", "corrupt bag"),
        ("not an mcap", "corrupt bag"),
        ("cannot read", "unreadable bag"),
    ):
        if needle in m:
            return reason
    return "bad input"


def _error(info: dict[str, Any], message: str, t0: float) -> dict[str, Any]:
    return {"status": "error", "bag": info, "reason": classify(message), "error": message,
            "seconds": time.perf_counter() - t0}


def _mean_tire_temperature(data: Any) -> float | None:
    """Mean measured tire temperature (TPMS), else the warm-up model's over the record (needs
    ambient and speed), else None. °C."""
    if data.tire_temperature_c is not None:
        v = np.asarray(data.tire_temperature_c, float)
    else:
        if data.ambient_c is None or data.speed is None:
            return None
        from tire_start_ros.analysis.effects import warmup_trajectory

        try:
            v = np.asarray(warmup_trajectory(data)["temperature"], float)
        except (ValueError, KeyError, FloatingPointError):
            return None
    v = v[np.isfinite(v)]
    return float(np.mean(v)) if v.size else None


def diagnose_bag(path: str, params_values: dict[str, Any], params_name: str,
                 corner: str | None = None) -> dict[str, Any]:
    """``tire-start diagnose PATH --params P --json`` for one bag, as a dict (``document`` is that
    command's JSON), with the facts of the bag; validation on the last 30 % of the same bag.
    ``corner``: the namespace of one corner of a whole car's bag ("" the root; None: found)."""
    from tire_start_ros.analysis.diagnosis import DiagnoseError, diagnose
    from tire_start_ros.analysis.load import LoadError, load_bag
    from tire_start_ros.analysis.report.plots import labelled_signature
    from tire_start_ros.config.settings import settings_from_values

    t0 = time.perf_counter()
    bag = Path(path)
    info: dict[str, Any] = {"namespace": None, "vehicle": None, "start_time": None, "duration_s": None}
    try:
        _, info = _bag_info(bag, corner)
    except (BagError, OSError) as exc:
        return _error(info, f"cannot read the bag: {exc}", t0)
    settings = settings_from_values(params_values)
    try:
        data = load_bag(bag, namespace=info["namespace"])
    except (LoadError, BagError) as exc:
        return _error(info, str(exc), t0)
    t_load = time.perf_counter() - t0
    try:
        diagnosis = diagnose(data, settings.params, warmup=settings.warmup,
                             soak_hours=settings.realtime.soak_hours)
    except DiagnoseError as exc:
        return _error(info, str(exc), t0)
    t_fit = time.perf_counter() - t0 - t_load
    doc = diagnosis.to_json(label=labelled_signature)
    doc["data"] = {"fit": str(bag), "validate": None, "params": params_name,
                   "load_s": round(t_load, 3), "diagnose_s": round(t_fit, 3)}
    return {"status": "ok", "bag": info, "document": doc,
            "tire_temperature_c": _mean_tire_temperature(data), "seconds": time.perf_counter() - t0}


def compare_samples(rec_t: np.ndarray, rec_v: np.ndarray, rep_t: np.ndarray,
                    rep_v: np.ndarray) -> dict[str, Any]:
    """One recorded topic against the replay, sample by sample.

    Samples are paired by stamp (header.stamp, else log time; a replay writes log time = stamp, as
    the node stamps its outputs); when no stamp matches but the counts agree (a live recording of
    an unstamped topic, logged at receive time) they are paired in order. ``unmatched``: recorded
    samples with no replayed partner. NaN against NaN is equal, NaN against a number is infinite.
    """
    _, i_rec, i_rep = np.intersect1d(rec_t, rep_t, assume_unique=False, return_indices=True)
    paired = "stamp"
    if i_rec.size == 0 and rec_t.size == rep_t.size:
        i_rec = i_rep = np.arange(rec_t.size)
        paired = "order"
    a, b = rec_v[i_rec], rep_v[i_rep]
    diff = np.abs(a - b)
    both_nan = np.isnan(a) & np.isnan(b)
    diff = np.where(both_nan, 0.0, np.where(np.isnan(diff), np.inf, diff))
    n = int(diff.size)
    if n == 0:
        return {"samples": 0, "unmatched": int(rec_t.size), "max_abs_diff": None, "rms_diff": None,
                "worst_stamp_ns": None, "paired": paired}
    worst = int(np.argmax(diff))
    rms = float(np.sqrt(np.mean(diff**2)))
    return {"samples": n, "unmatched": int(rec_t.size - n), "max_abs_diff": float(diff[worst]),
            "rms_diff": rms if math.isfinite(rms) else float("inf"),
            "worst_stamp_ns": int(rec_t[i_rec[worst]]), "paired": paired}


def replay_bag(path: str, params_values: dict[str, Any], against: list[str] | None,
               tolerance: float, corner: str | None = None) -> dict[str, Any]:
    """``tire-start replay PATH --params P`` into a scratch bag, then each recorded output topic
    (``against``, default: the suspension outputs the bag holds) compared with the replay.
    ``corner``: as for :func:`diagnose_bag`."""
    from tire_start_ros.bags.writer import BagWriteError
    from tire_start_ros.config.settings import settings_from_values
    from tire_start_ros.runtime.replay import replay

    t0 = time.perf_counter()
    bag = Path(path)
    info: dict[str, Any] = {"namespace": None, "vehicle": None, "start_time": None, "duration_s": None}
    try:
        reader, info = _bag_info(bag, corner)
    except (BagError, OSError) as exc:
        return _error(info, f"cannot read the bag: {exc}", t0)
    ns = info["namespace"]
    wanted = list(against) if against else list(SUSPENSION_OUTPUTS)
    recorded = {t: name for t in wanted if (name := reader.resolve(t, ns)) is not None}
    if not recorded:
        return _error(info, f"{bag}: no recorded output topic to compare ({', '.join(wanted)}; the bag has "
                      f"{', '.join(sorted(reader.topics())) or 'no topics'})", t0)
    settings = settings_from_values(params_values)
    scratch = Path(tempfile.mkdtemp(prefix="tire_start_fleet_replay_"))
    try:
        try:
            replay(bag, settings, scratch / "replayed", compression="none", namespace=ns)
            rec = reader.read_arrays(recorded.values())
            replayed = BagReader(scratch / "replayed")  # its outputs in the bag's namespace, as recorded
            names = {t: name for t in recorded if (name := replayed.resolve(t, ns)) is not None}
            arrays = replayed.read_arrays(names.values())
            rep = {t: arrays[name] for t, name in names.items() if name in arrays}
        except (BagError, BagWriteError) as exc:
            return _error(info, str(exc), t0)
        except ValueError as exc:  # no wheel/force, or an --against topic that carries no one value
            return _error(info, str(exc), t0)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    start_ns = None if info["start_time"] is None else round(info["start_time"] * 1e9)
    if start_ns is None:  # no metadata and no summary (a truncated file): from its first recorded output
        firsts = [int(a.stamps_ns[0]) for a in rec.values() if len(a.stamps_ns)]
        start_ns = min(firsts) if firsts else None
    topics = []
    for topic in sorted(set(wanted) if against else set(recorded)):
        name = recorded.get(topic)
        r, p = (rec.get(name), rep.get(topic)) if name else (None, None)
        empty = np.zeros(0, dtype=np.int64)
        row = compare_samples(r.stamps_ns if r else empty, r.values if r else np.zeros(0),
                              p.stamps_ns if p else empty, p.values if p else np.zeros(0))
        w = row.pop("worst_stamp_ns")
        row["worst_time"] = None if w is None else (w - (start_ns or 0)) * 1e-9
        row["topic"] = topic
        row["tolerance"] = float(tolerance)
        row["passed"] = bool(row["samples"] > 0 and row["unmatched"] == 0
                             and row["max_abs_diff"] is not None and row["max_abs_diff"] <= tolerance)
        topics.append(row)
    return {"status": "ok", "bag": info, "topics": topics, "seconds": time.perf_counter() - t0}
