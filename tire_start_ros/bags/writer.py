"""Write a rosbag2 MCAP bag exactly as rosbag2 Jazzy lays it out (contract §3).

``BAG/`` holds ``BAG_0.mcap`` (profile ``ros2``, ``ros2msg`` schemas with full definitions, ``cdr``
messages, channel metadata ``offered_qos_profiles`` and ``topic_type_hash``, statistics, chunk and
message indexes, zstd chunks by default) and ``metadata.yaml`` (version 9).

Crash safety: the open chunk is closed and flushed to the OS before it would span
``chunk_interval_s`` of log time, and at least every ``chunk_interval_s`` of wall time (a
background timer does it while no messages arrive), so a recorder killed with SIGKILL leaves
complete, readable chunks. Offline writers (import, replay, generators) pass ``wall_clock=False``:
chunks then depend on log time only, and the same input gives a byte-identical file.
The MCAP records are written by :class:`~tire_start_ros.bags.mcap_writer.FastMcapWriter` (about
1 µs a message); the ``mcap`` package's reader checks every file in the tests.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from tire_start_ros.bags.mcap_writer import FastMcapWriter
from tire_start_ros.bags.qos import qos_profiles, qos_profiles_yaml
from tire_start_ros.bags.schemas import full_type, schema_text, type_hash
from tire_start_ros.bags.topics import qualify

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
_COMPRESSION = {"zstd": "zstd", "none": ""}  # the MCAP chunk compression names


def _tick(ref: weakref.ref) -> None:
    """The wall-clock chunk timer; holds the writer weakly, so a dropped writer is collected."""
    writer = ref()
    if writer is None:
        return
    stop, period = writer._stop, min(0.1, writer._chunk_interval_s / 4)
    del writer
    while not stop.wait(period):
        writer = ref()
        if writer is None or not writer._tick_once():
            return
        del writer


class _Block(NamedTuple):
    """A block's messages as columns, in the order they are written (BagWriter.write_block)."""

    channels: np.ndarray
    log: np.ndarray  # log time = publish time, ns
    sequences: np.ndarray
    data: np.ndarray  # every payload, flat uint8; message i at offsets[i], sizes[i] bytes
    offsets: np.ndarray
    sizes: np.ndarray
    next_seq: dict[str, int]  # topic → its sequence counter after the block


class BagWriteError(OSError):
    """Writing the bag failed (disk full, file size limit, ...); earlier chunks stay readable."""


def _library() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"tire_start_ros {version('tire_start_ros')}; mcap {version('mcap')}"
    except PackageNotFoundError:
        return "tire_start_ros"


class BagWriter:
    """A rosbag2 MCAP bag being written. Thread-safe; use as a context manager or call close()."""

    def __init__(self, path: str | os.PathLike[str], compression: str = "zstd",
                 chunk_interval_s: float = 1.0, chunk_size: int = 1024 * 1024,
                 wall_clock: bool = True) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {', '.join(_COMPRESSION)}, got {compression!r}")
        if not chunk_interval_s > 0:
            raise ValueError(f"chunk_interval_s must be positive, got {chunk_interval_s}")
        self.path = Path(path)
        if self.path.suffix == ".mcap":
            raise ValueError(f"{self.path}: a bag is a directory; give it without the .mcap suffix")
        if self.path.exists():
            raise BagWriteError(f"{self.path} already exists; choose a new bag path")
        self.compression = compression
        self.chunk_interval_ns = int(chunk_interval_s * 1e9)
        self._chunk_interval_s = float(chunk_interval_s)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        try:
            self.path.mkdir(parents=True)
            self._fh = open(self.mcap_path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise BagWriteError(f"cannot create bag {self.path}: {exc.strerror or exc}") from None
        self._mcap = FastMcapWriter(self._fh, chunk_size=chunk_size, compression=_COMPRESSION[compression])
        self._lock = threading.RLock()
        self._topics: dict[str, dict[str, Any]] = {}
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._flushed_counts: dict[str, int] = {}
        self._t_min: int | None = None
        self._t_max: int | None = None
        self._chunk_t0: int | None = None  # log-time span of the open chunk
        self._chunk_t1 = 0
        self._pending = 0  # messages in the open chunk
        self._last_flush = time.monotonic()
        self._closed = False
        self._error: BagWriteError | None = None
        self._guard(self._mcap.start, profile="ros2", library=_library())
        self._wall_clock = bool(wall_clock)
        self._stop = threading.Event()
        if self._wall_clock:
            self._timer = threading.Thread(target=_tick, args=(weakref.ref(self),), name="bag-chunk-timer",
                                           daemon=True)
            self._timer.start()

    # -- topics ------------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, qos: Any = None) -> str:
        """Register a topic (name qualified with a leading slash); returns the stored name."""
        topic = qualify(name)
        type_name = full_type(type_name)
        with self._lock:
            self._check_open()
            if topic in self._topics:
                if self._topics[topic]["type"] != type_name:
                    raise ValueError(f"{topic} already has type {self._topics[topic]['type']}, "
                                     f"not {type_name}")
                return topic
            if type_name not in self._schemas:
                self._schemas[type_name] = self._guard(
                    self._mcap.register_schema, name=type_name, encoding="ros2msg",
                    data=schema_text(type_name).encode())
            digest = type_hash(type_name)
            self._channels[topic] = self._guard(
                self._mcap.register_channel, topic=topic, message_encoding="cdr",
                schema_id=self._schemas[type_name],
                metadata={"offered_qos_profiles": qos_profiles_yaml(qos), "topic_type_hash": digest})
            self._topics[topic] = {"type": type_name, "qos": qos_profiles(qos), "hash": digest}
            self._seq[topic] = 0
            self._counts[topic] = 0
            self._flushed_counts[topic] = 0
            return topic

    # -- messages ----------------------------------------------------------------------------
    def write(self, topic: str, message: Any, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Write one message's CDR bytes (the bag layer needs no ROS: serialise a message object first)."""
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise ValueError(f"{topic}: log time {log_time_ns} ns is negative (MCAP log times count from "
                             "1970, unsigned)")
        with self._lock:
            if self._error is not None or self._closed:
                self._check_open()
            name = topic
            channel = self._channels.get(name)
            if channel is None:
                name = qualify(topic)
                channel = self._channels.get(name)
                if channel is None:
                    raise ValueError(f"topic {topic} was not added to the bag (add_topic first)")
            if type(message) is bytes:
                data = message  # recorded bytes are kept exactly as they came
            elif isinstance(message, (bytearray, memoryview)):
                data = bytes(message)
            else:
                raise TypeError(f"{topic}: write CDR bytes, not a {type(message).__name__} "
                                "(tire_start_ros.node.messages.message_cdr serialises a ROS message)")
            self._add_locked(name, channel, data, log_time_ns,
                             log_time_ns if publish_time_ns is None else int(publish_time_ns))

    def _add_locked(self, name: str, channel: int, data: bytes, log_time_ns: int,
                    publish_time_ns: int) -> None:
        """Append one message to the open chunk (caller holds the lock and has checked the topic)."""
        self._track_time(log_time_ns)
        seq = self._seq[name]
        self._seq[name] = seq + 1
        try:
            self._mcap.add_message(channel, log_time_ns, data, publish_time_ns, seq & 0xFFFFFFFF)
        except OSError as exc:
            self._fail(exc)
            raise self._error from None  # type: ignore[misc]
        self._counts[name] += 1
        self._added(1)

    def _track_time(self, log_time_ns: int) -> None:
        """Before adding messages at log_time_ns: close the chunk if it would span too long."""
        t0 = self._chunk_t0
        if t0 is None:
            self._chunk_t0 = self._chunk_t1 = log_time_ns
        else:
            t1 = self._chunk_t1
            if log_time_ns > t1:
                t1 = log_time_ns
            elif log_time_ns < t0:
                t0 = log_time_ns
            if t1 - t0 >= self.chunk_interval_ns:  # it would stretch the chunk past the interval
                self._flush_locked()
                self._chunk_t0 = self._chunk_t1 = log_time_ns
            else:
                self._chunk_t0, self._chunk_t1 = t0, t1
        if self._t_min is None or log_time_ns < self._t_min:
            self._t_min = log_time_ns
        if self._t_max is None or log_time_ns > self._t_max:
            self._t_max = log_time_ns

    def _added(self, n: int) -> None:
        """After adding n messages: close the chunk if it is a chunk interval old (wall time)."""
        pending = self._pending + n
        self._pending = pending
        if (self._wall_clock and pending & 63 < n
                and time.monotonic() - self._last_flush >= self._chunk_interval_s):
            self._flush_locked()

    def write_many(self, messages: list[tuple[str, bytes]], log_time_ns: int) -> None:
        """Several CDR messages with one log time (one sample's outputs), under one lock."""
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise ValueError(f"log time {log_time_ns} ns is negative (MCAP log times count from 1970, "
                             "unsigned)")
        with self._lock:
            if self._error is not None or self._closed:
                self._check_open()
            channels, seq, counts = self._channels, self._seq, self._counts
            resolved = []
            for topic, data in messages:
                name = topic if topic in channels else qualify(topic)
                if name not in channels:
                    raise ValueError(f"topic {topic} was not added to the bag (add_topic first)")
                resolved.append((name, data))
            self._track_time(log_time_ns)
            add = self._mcap.add_message
            try:
                for name, data in resolved:
                    n = seq[name]
                    seq[name] = n + 1
                    add(channels[name], log_time_ns, data, log_time_ns, n & 0xFFFFFFFF)
                    counts[name] += 1
            except OSError as exc:
                self._fail(exc)
                raise self._error from None  # type: ignore[misc]
            self._added(len(resolved))

    def write_block(self, groups: Sequence[tuple[str, Any, np.ndarray | Sequence[bytes]]]) -> None:
        """Many messages at once (an offline writer's batch): per topic, log times in ns and CDR
        payloads, either an ``(n, size)`` uint8 array of fixed-size messages or a sequence of bytes.

        The groups are merged by log time, each kept in the order given (a group whose times go
        back, as outputs stamped after a clock reset, stays in its order: its running maximum is its
        key); ties keep the order of the groups. Sequence numbers count each topic's messages in the
        order given; publish time = log time. The block joins the open chunk if both together span
        less than ``chunk_interval_s`` of log time, else the open chunk is closed first; a block
        that spans more is a chunk of its own. Negative log times raise ValueError (MCAP's are
        unsigned, from 1970).
        """
        with self._lock:
            if self._error is not None or self._closed:
                self._check_open()
            block = self._block_of(groups)
            if block is None:
                return
            lo, hi = int(block.log.min()), int(block.log.max())
            t0, t1 = self._chunk_t0, self._chunk_t1
            if t0 is not None and max(hi, t1) - min(lo, t0) >= self.chunk_interval_ns:
                self._flush_locked()
                t0 = None
            self._chunk_t0, self._chunk_t1 = (lo, hi) if t0 is None else (min(lo, t0), max(hi, t1))
            self._t_min = lo if self._t_min is None else min(lo, self._t_min)
            self._t_max = hi if self._t_max is None else max(hi, self._t_max)
            try:
                self._mcap.add_messages(block.channels, block.log, block.log, block.sequences, block.data,
                                        block.offsets, block.sizes)
            except OSError as exc:
                self._fail(exc)
                raise self._error from None  # type: ignore[misc]
            for name, n in block.next_seq.items():
                self._counts[name] += n - self._seq[name]
                self._seq[name] = n
            if hi - lo >= self.chunk_interval_ns:
                self._flush_locked()
            else:
                self._added(len(block.log))

    def _block_of(self, groups: Sequence[tuple[str, Any, np.ndarray | Sequence[bytes]]]) -> _Block | None:
        """The groups' messages as columns in the order they are written (None: no message);
        checks each group's topic, times and payloads first, so a bad block writes nothing."""
        logs, keys, channels, seqs, datas, offsets, sizes = [], [], [], [], [], [], []
        next_seq: dict[str, int] = {}
        base = 0
        for topic, log_times, payloads in groups:
            name = topic if topic in self._channels else qualify(topic)
            if name not in self._channels:
                raise ValueError(f"topic {topic} was not added to the bag (add_topic first)")
            log = np.asarray(log_times, dtype=np.int64)
            n = len(log)
            if n and log.min() < 0:
                raise ValueError(f"{topic}: log time {int(log.min())} ns is negative (MCAP log times "
                                 "count from 1970, unsigned)")
            if isinstance(payloads, np.ndarray):
                if payloads.dtype != np.uint8 or payloads.ndim != 2 or len(payloads) != n:
                    raise ValueError(f"{topic}: payload rows must be an (n, size) uint8 array, "
                                     "one row per log time")
                size = np.full(n, payloads.shape[1], dtype=np.int64)
                data = payloads.ravel()
            else:
                if len(payloads) != n:
                    raise ValueError(f"{topic}: {len(payloads)} payloads for {n} log times")
                size = np.fromiter(map(len, payloads), dtype=np.int64, count=n)
                data = np.frombuffer(b"".join(payloads), dtype=np.uint8)
            first = next_seq.get(name, self._seq[name])
            next_seq[name] = first + n
            logs.append(log)
            keys.append(np.maximum.accumulate(log) if n else log)
            channels.append(np.full(n, self._channels[name], dtype=np.int64))
            seqs.append((first + np.arange(n, dtype=np.int64)) & 0xFFFFFFFF)
            datas.append(data)
            offsets.append(base + np.cumsum(size) - size)
            sizes.append(size)
            base += len(data)
        if not sum(map(len, logs)):
            return None
        order = np.argsort(np.concatenate(keys), kind="stable")
        return _Block(np.concatenate(channels)[order], np.concatenate(logs)[order],
                      np.concatenate(seqs)[order], np.concatenate(datas), np.concatenate(offsets)[order],
                      np.concatenate(sizes)[order], next_seq)

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def _flush_locked(self) -> None:
        self._guard(self._mcap.flush)
        self._last_flush = time.monotonic()
        self._chunk_t0 = None
        self._pending = 0
        self._flushed_counts = dict(self._counts)

    def _tick_once(self) -> bool:
        """Close the open chunk if it is a chunk interval old; False when the timer should stop."""
        with self._lock:
            if self._closed or self._error is not None:
                return False
            if self._pending and time.monotonic() - self._last_flush >= self._chunk_interval_s:
                try:
                    self._flush_locked()
                except BagWriteError:
                    return False  # reported by the next write() or close()
            return True

    # -- state -------------------------------------------------------------------------------
    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (fully qualified names)."""
        with self._lock:
            return dict(self._counts)

    @property
    def message_count(self) -> int:
        with self._lock:
            return sum(self._counts.values())

    @property
    def topics(self) -> dict[str, str]:
        return {t: v["type"] for t, v in self._topics.items()}

    def _check_open(self) -> None:
        if self._error is not None:
            raise self._error
        if self._closed:
            raise BagWriteError(f"bag {self.path} is closed")

    def _guard(self, fn: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except OSError as exc:
            self._fail(exc)
            raise self._error from None  # type: ignore[misc]

    def _fail(self, exc: OSError) -> None:
        kept = sum(self._flushed_counts.values())
        self._error = BagWriteError(
            f"writing {self.mcap_path} failed: {exc.strerror or exc} (disk full or file size limit?); "
            f"the complete chunks written before (at least {kept} messages) stay readable")
        self._stop.set()
        with contextlib.suppress(OSError):
            self._fh.close()
        with contextlib.suppress(OSError):
            self._write_metadata(self._flushed_counts)

    # -- closing -----------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the MCAP summary and write metadata.yaml. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._stop.set()
            if self._error is not None:
                return  # already reported; metadata.yaml was written for the complete chunks
            try:
                self._mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
                    self._metadata(self._counts)["rosbag2_bagfile_information"], sort_keys=False),
                    "ros_distro": ROS_DISTRO})
                self._mcap.finish()
                self._fh.close()
                self._write_metadata(self._counts)
            except OSError as exc:
                self._fail(exc)
                raise self._error from None  # type: ignore[misc]

    def _metadata(self, counts: dict[str, int]) -> dict[str, Any]:
        start = self._t_min or 0
        duration = (self._t_max - self._t_min) if self._t_min is not None else 0  # type: ignore[operator]
        total = sum(counts.values())
        fname = self.mcap_path.name
        return {"rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t, "type": v["type"], "serialization_format": "cdr",
                                    "offered_qos_profiles": v["qos"], "type_description_hash": v["hash"]},
                 "message_count": counts.get(t, 0)}
                for t, v in self._topics.items()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [fname],
            "files": [{"path": fname, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": total}],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }}

    def _write_metadata(self, counts: dict[str, int]) -> None:
        text = yaml.safe_dump(self._metadata(counts), sort_keys=False, default_flow_style=False)
        (self.path / "metadata.yaml").write_text(text, encoding="utf-8")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        stop = getattr(self, "_stop", None)
        if stop is not None:
            stop.set()
