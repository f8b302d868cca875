"""Load a bag of measured data into a :class:`~tire_start_ros.analysis.dataset.Dataset`.

The grid is the measured outputs' sample times (``header.stamp`` where the type has one, else the
bag's log time, contract §2). Inputs are held per sample onto it (zero-order hold: the last sample
stamped at or before each grid instant, contract §1), so an input stamped t_n acts on the outputs
after t_n. Everything the loader had to do to get there goes into ``Dataset.notes``:

* ``measured/x1`` and ``measured/x2`` at different rates or stamps: both are resampled (linear
  interpolation) onto the uniform grid of the faster one, over the time both cover;
* stamps that are not uniform (jitter, dropped samples): resampled onto a uniform grid at the
  median sample interval;
* NaN/Inf samples: dropped; outputs are interpolated across them, inputs hold the previous value.
  More than :data:`MAX_BAD_FRACTION` of a topic's samples bad is refused;
* inputs slower or faster than the grid, starting late or ending early: said how they were held.

Data it cannot use raises :class:`LoadError` with what is missing or wrong: no measured output, no
input at all, too short to fit (:data:`MIN_SAMPLES`, :data:`MIN_DURATION_S`), an unreadable bag.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.bags import cdr
from tire_start_ros.bags.reader import BagError, BagReader, sample_time_ns
from tire_start_ros.bags.topics import message_value

MIN_SAMPLES = 200
MIN_DURATION_S = 2.0
MAX_BAD_FRACTION = 0.05
# Stamps count as uniform when every interval is within this fraction of the median interval.
JITTER_TOLERANCE = 1e-3

OUTPUTS = ("measured/x1", "measured/x2")
MODEL_INPUTS = ("wheel/force", "road/height", "suspension/actuator_force")
SIDE_INPUTS = ("ambient/temperature", "vehicle/speed")
TPMS = ("measured/tire_temperature", "measured/tire_pressure")
ALL_TOPICS = OUTPUTS + MODEL_INPUTS + SIDE_INPUTS + TPMS


class LoadError(ValueError):
    """The bag cannot be turned into data the analysis can use; the message says why."""


def _hz(dt: float) -> str:
    return f"{1.0 / dt:.4g} Hz"


def _decode_batch(type_name: str, datas: list[bytes]) -> tuple[np.ndarray, np.ndarray | None] | None:
    """Vectorised decode of equal-length one-float CDR messages: (values, stamps ns or None)."""
    n = len(datas)
    size = len(datas[0])
    if any(len(d) != size for d in datas) or size < 12:
        return None
    a = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(n, size)
    if not (np.all(a[:, 0] == 0) and np.all(a[:, 1] == 1)):
        return None
    if type_name == "std_msgs/msg/Float64":
        if size != 12:
            return None
        return np.ascontiguousarray(a[:, 4:12]).view("<f8").ravel().copy(), None
    if type_name == "geometry_msgs/msg/WrenchStamped":
        skip = 16
    elif type_name in ("sensor_msgs/msg/Temperature", "sensor_msgs/msg/FluidPressure"):
        skip = 0
    else:
        return None
    flen = np.ascontiguousarray(a[:, 12:16]).view("<u4").ravel()
    if not np.all(flen == flen[0]):
        return None
    pos = 16 + int(flen[0])
    pos += -(pos - 4) % 8
    pos += skip
    if pos + 8 > size:
        return None
    sec = np.ascontiguousarray(a[:, 4:8]).view("<i4").ravel().astype(np.int64)
    nsec = np.ascontiguousarray(a[:, 8:12]).view("<u4").ravel().astype(np.int64)
    values = np.ascontiguousarray(a[:, pos:pos + 8]).view("<f8").ravel().copy()
    return values, sec * 1_000_000_000 + nsec


_MESSAGE_OPCODE = 0x05
_MESSAGE_HEAD = struct.Struct("<HIQ")  # channel id, sequence, log time (then publish time, data)


def _fast_raw(reader: BagReader, names: dict[str, str]) -> tuple[dict, dict, dict] | None:
    """The raw messages of intact, indexed MCAP files, parsed chunk by chunk without per-record objects.

    ``mcap``'s record objects cost about 15 µs a message, too slow for a 10-minute 1 kHz bag of four
    topics; this walks the decompressed chunk bytes directly (with the CRC checked). None when a file
    needs the reader's recovery or anything is unusual: the caller then uses ``raw_messages``.
    """
    files = getattr(reader, "_files", None)
    if not files or reader.recovered:
        return None
    import zlib

    from mcap.data_stream import ReadDataStream
    from mcap.reader import SeekingReader
    from mcap.records import Chunk

    by_name = {v: k for k, v in names.items()}
    logs: dict[str, list[int]] = {k: [] for k in names}
    datas: dict[str, list[bytes]] = {k: [] for k in names}
    types: dict[str, str] = {}
    for f in files:
        with open(f.path, "rb") as fh:
            summary = SeekingReader(fh).get_summary()
            if summary is None:
                return None
            wanted = {cid: by_name[ch.topic] for cid, ch in summary.channels.items() if ch.topic in by_name}
            for cid, key in wanted.items():
                schema = summary.schemas.get(summary.channels[cid].schema_id)
                types[key] = schema.name if schema is not None else ""
            for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                if not set(wanted).intersection(index.message_index_offsets):
                    continue
                fh.seek(index.chunk_start_offset + 9)
                chunk = Chunk.read(ReadDataStream(fh))
                if chunk.compression == "zstd":
                    import zstandard

                    data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
                elif chunk.compression == "":
                    data = chunk.data
                else:
                    return None
                if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
                    f.skip_chunk(index, "CRC mismatch")  # as the reader does: warn, read the rest
                    continue
                pos, end = 0, len(data)
                unpack_len, unpack_head = _U64.unpack_from, _MESSAGE_HEAD.unpack_from
                while pos < end:
                    op = data[pos]
                    (length,) = unpack_len(data, pos + 1)
                    body = pos + 9
                    pos = body + length
                    if op == _MESSAGE_OPCODE:
                        cid, _, log = unpack_head(data, body)
                        key = wanted.get(cid)
                        if key is not None:
                            logs[key].append(log)
                            datas[key].append(data[body + 22:pos])
    return logs, datas, types


_U64 = struct.Struct("<Q")


def _read(reader: BagReader, names: dict[str, str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Topic key → (sample times ns, values), sorted by time. ``names``: key → the bag's name."""
    try:
        fast = _fast_raw(reader, names)
    except BagError:
        raise
    except Exception:  # noqa: BLE001 - anything unusual: the reader's general path below
        fast = None
    if fast is not None:
        logs, datas, types = fast
    else:
        by_name = {v: k for k, v in names.items()}
        logs = {k: [] for k in names}
        datas = {k: [] for k in names}
        types = {}
        for topic, ty, log, data in reader.raw_messages(list(names.values())):
            key = by_name[topic]
            types[key] = ty
            logs[key].append(log)
            datas[key].append(data)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    slow: list[str] = []
    for key in names:
        if not datas[key]:
            continue
        log = np.asarray(logs[key], dtype=np.int64)
        batch = _decode_batch(types[key], datas[key])
        if batch is None:
            vals = np.empty(len(log))
            stamps = np.empty(len(log), dtype=np.int64)
            for i, d in enumerate(datas[key]):
                dec = cdr.decode_value(types[key], d)
                if dec is None:
                    slow.append(key)
                    break
                vals[i] = dec[0]
                stamps[i] = log[i] if dec[1] is None else dec[1]
            else:
                out[key] = (stamps, vals)
            continue
        values, stamps = batch
        out[key] = (log if stamps is None else stamps, values)
    for key in slow:  # not the contract's plain layout: decode with the message classes / schema
        t, v = [], []
        for m in reader.messages([names[key]]):
            t.append(sample_time_ns(m.message, m.log_time_ns))
            v.append(message_value(key, m.message))
        out[key] = (np.asarray(t, dtype=np.int64), np.asarray(v, dtype=float))
    for key, (t, v) in list(out.items()):
        if len(t) > 1 and np.any(np.diff(t) < 0):
            order = np.argsort(t, kind="stable")
            out[key] = (t[order], v[order])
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


def _is_uniform(t: np.ndarray, dt: float) -> bool:
    d = np.diff(t).astype(float)
    return bool(np.all(np.abs(d - dt) <= JITTER_TOLERANCE * dt + 1.0))


def _zoh(t_in: np.ndarray, v_in: np.ndarray, grid: np.ndarray, before: float | None) -> np.ndarray:
    """The last input sample stamped at or before each grid time; ``before`` (or the first) earlier."""
    idx = np.searchsorted(t_in, grid, side="right") - 1
    out = v_in[np.clip(idx, 0, None)].astype(float)
    if before is not None:
        out[idx < 0] = before
    return out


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
    try:
        series = _read(reader, names)
    except BagError as exc:
        raise LoadError(f"cannot read the bag: {exc}") from None
    notes: list[str] = [f"{path.name}: {w}" for w in reader.warnings]  # after reading: skipped chunks too

    outputs = [k for k in OUTPUTS if k in series]
    if not outputs:
        raise LoadError(f"{path}: no measured/x1 or measured/x2 topic{where}: nothing to compare the model "
                        f"with (the bag has {available})")
    inputs = [k for k in MODEL_INPUTS if k in series]
    if not inputs:
        raise LoadError(f"{path}: no input topic{where} (wheel/force, road/height or "
                        f"suspension/actuator_force): nothing drives the model (the bag has {available})")

    for k in list(series):
        t, v = series[k]
        how = "interpolated across" if k in OUTPUTS or k in TPMS else "the previous value held"
        series[k] = _drop_bad(k, t, v, how, notes)

    # -- the grid ------------------------------------------------------------------------------
    dts = {k: _median_dt_ns(series[k][0]) for k in outputs}
    for k in outputs:
        if dts[k] <= 0:
            raise LoadError(f"{path}: {k} has {len(series[k][0])} sample(s) at one instant: too short to fit "
                            f"(need at least {MIN_SAMPLES} samples over {MIN_DURATION_S:g} s)")
    fast = min(outputs, key=lambda k: dts[k])
    dt_ns = dts[fast]
    t_start = max(series[k][0][0] for k in outputs)
    t_end = min(series[k][0][-1] for k in outputs)
    same = (len(outputs) == 2 and len(series[OUTPUTS[0]][0]) == len(series[OUTPUTS[1]][0])
            and np.array_equal(series[OUTPUTS[0]][0], series[OUTPUTS[1]][0]))
    if len(outputs) == 2 and not same:
        a, b = (series[k][0] for k in OUTPUTS)
        if abs(dts[OUTPUTS[0]] - dts[OUTPUTS[1]]) > JITTER_TOLERANCE * dt_ns + 1:
            notes.append(f"measured/x1 at {_hz(dts[OUTPUTS[0]] * 1e-9)} and measured/x2 at "
                         f"{_hz(dts[OUTPUTS[1]] * 1e-9)}: both resampled (linear interpolation) onto the "
                         f"faster one's uniform {_hz(dt_ns * 1e-9)} grid over the time both cover")
        else:
            notes.append(f"measured/x1 and measured/x2 have different stamps ({len(a)} and {len(b)} "
                         "samples): "
                         f"both resampled (linear interpolation) onto a uniform {_hz(dt_ns * 1e-9)} grid "
                         "over the time both cover")
    uniform = all(_is_uniform(series[k][0], dt_ns) for k in outputs)
    if not uniform and (same or len(outputs) == 1):
        d = np.diff(series[fast][0]).astype(float)
        worst = float(np.max(np.abs(d - dt_ns)))
        notes.append(f"{fast}: stamps not uniform (intervals deviate from the median {dt_ns * 1e-6:.4g} ms "
                     f"by up to {worst * 1e-6:.4g} ms); resampled (linear interpolation) onto a uniform grid "
                     f"at the median interval ({_hz(dt_ns * 1e-9)})")
    n = int(np.floor((t_end - t_start) / dt_ns + 1e-6)) + 1 if t_end >= t_start else 0
    duration = (n - 1) * dt_ns * 1e-9 if n > 0 else 0.0
    if n < MIN_SAMPLES or duration < MIN_DURATION_S:
        raise LoadError(f"{path}: too short to fit: {max(n, 0)} samples over {max(duration, 0.0):.3g} s of "
                        f"measured data (need at least {MIN_SAMPLES} samples and {MIN_DURATION_S:g} s)")
    exact = (same or len(outputs) == 1) and uniform and len(series[fast][0]) == n
    if exact:
        grid = series[fast][0].astype(np.int64)
        dt_s = (grid[-1] - grid[0]) * 1e-9 / (n - 1)
    else:
        grid = t_start + np.round(np.arange(n) * dt_ns).astype(np.int64)
        dt_s = dt_ns * 1e-9
    t_rel = np.arange(n) * dt_s

    def interp(key: str) -> np.ndarray:
        t, v = series[key]
        if exact and key in OUTPUTS and np.array_equal(t, grid):
            return v.astype(float)
        return np.interp((grid - t_start).astype(float), (t - t_start).astype(float), v)

    values: dict[str, np.ndarray | None] = {k: (interp(k) if k in series else None) for k in OUTPUTS}

    # -- inputs, held onto the grid --------------------------------------------------------------
    held: dict[str, np.ndarray | None] = {}
    for k in MODEL_INPUTS + SIDE_INPUTS:
        if k not in series:
            held[k] = None
            continue
        t, v = series[k]
        side = k in SIDE_INPUTS  # slow signals: the first value also before it arrived
        held[k] = _zoh(t, v, grid, None if side else 0.0)
        dti = _median_dt_ns(t)
        late = int(np.sum(grid < t[0]))
        if late and not side:
            notes.append(f"{k}: starts {late * dt_s:.3g} s after the measurements; 0 held before its "
                         "first sample")
        elif late:
            notes.append(f"{k}: starts {late * dt_s:.3g} s after the measurements; its first value held "
                         "before it")
        early = int(np.sum(grid > t[-1] + max(dti, dt_ns)))
        if early:
            notes.append(f"{k}: ends {early * dt_s:.3g} s before the measurements; its last value held "
                         "after it")
        if dti > 0 and abs(dti - dt_ns) > 0.01 * dt_ns:
            notes.append(f"{k} at {_hz(dti * 1e-9)}, held per sample (zero-order hold) onto the "
                         f"{_hz(dt_s)} grid of the measurements")
    for k in TPMS:
        if k in series:
            t, v = series[k]
            held[k] = np.interp((grid - t_start).astype(float), (t - t_start).astype(float), v)
        else:
            held[k] = None
    missing = [k for k in MODEL_INPUTS if k not in series]
    if missing:
        notes.append(f"absent inputs taken as zero: {', '.join(missing)}")

    z = np.zeros(n)
    start_iso = np.datetime64(int(grid[0]), "ns").astype("datetime64[ms]")
    notes.insert(0, f"{path.name}: {n} samples at {_hz(dt_s)} ({duration:.1f} s) from {start_iso} UTC; "
                    f"outputs {', '.join(outputs)}; inputs {', '.join(inputs)}")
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
    )


__all__ = ["LoadError", "load_bag"]
