"""Read rosbag2 directories and bare ``.mcap`` files (contract §3), recovering damaged files.

Messages decode with the installed ROS 2 classes (``rclpy.serialization``) and fall back to the
schema stored in the file (``mcap_ros2``) where a type or rclpy itself is not installed. A file
without a valid summary (a recorder killed with SIGKILL, a full disk, a truncated copy) is read
chunk by chunk: every complete chunk is kept and :attr:`BagReader.warnings` says what was lost.
"""

from __future__ import annotations

import heapq
import os
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

import yaml
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from tire_start_ros.bags.schemas import SchemaError, message_class
from tire_start_ros.bags.topics import stamp_ns


class BagError(Exception):
    """The path is not a readable bag (missing, empty, not MCAP, ...)."""


class BagMessage(NamedTuple):
    topic: str  # as stored in the bag (fully qualified when we wrote it)
    type_name: str
    log_time_ns: int
    message: Any  # decoded message, or CDR bytes from raw_messages()


def sample_time_ns(msg: Any, log_time_ns: int) -> int:
    """Time of a sample (contract §2): header.stamp where the type has one, else the log time."""
    t = stamp_ns(msg)
    return log_time_ns if t is None else t


def relative_topic(topic: str, namespace: str | None = None) -> str:
    """``/ns/wheel/force`` → ``wheel/force`` (namespace and leading slash removed)."""
    name = topic.strip("/")
    ns = (namespace or "").strip("/")
    if ns and name.startswith(ns + "/"):
        name = name[len(ns) + 1:]
    return name


_DECODE_ERRORS = (McapError, ValueError, EOFError, OSError, IndexError, KeyError, TypeError,
                  MemoryError, struct.error, zstandard.ZstdError)


def _kb(n: int) -> str:
    return f"{n / 1000:.1f} kB" if n < 1_000_000 else f"{n / 1e6:.1f} MB"


class _McapFile:
    """One .mcap file: indexed when its summary is sound, else recovered chunk by chunk."""

    def __init__(self, path: Path, warnings: list[str]) -> None:
        self.path = path
        self._warnings = warnings  # the reader's list: a corrupt chunk found while reading adds to it
        self._skipped: set[int] = set()  # offsets of corrupt chunks already reported
        size = path.stat().st_size
        if size == 0:
            raise BagError(f"{path}: empty file (0 bytes), not an MCAP bag")
        self.size = size
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.recovered: list[tuple[int, int, int, bytes]] | None = None  # (log, order, channel, data)
        self.summary_message_count: int | None = None
        self.sequential_chunks: list[Any] | None = None  # chunk indexes when they do not overlap
        try:
            with open(path, "rb") as fh:
                summary = SeekingReader(fh).get_summary()
            if summary is None or summary.statistics is None or (
                    summary.statistics.message_count and not summary.chunk_indexes):
                raise McapError("no summary")
        except _DECODE_ERRORS:
            self._recover(warnings)
            return
        self.schemas = dict(summary.schemas)
        self.channels = dict(summary.channels)
        self.counts = dict(summary.statistics.channel_message_counts)
        self.summary_message_count = summary.statistics.message_count
        chunks = sorted(summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
        if all(a.message_end_time <= b.message_start_time for a, b in zip(chunks, chunks[1:], strict=False)):
            self.sequential_chunks = chunks

    def _recover(self, warnings: list[str]) -> None:
        msgs: list[tuple[int, int, int, bytes]] = []
        chunks = bad_chunks = 0
        good_end = 0
        reason = "an incomplete record"
        with open(self.path, "rb") as fh:
            reader = StreamReader(fh, emit_chunks=True, record_size_limit=self.size)
            stream = reader._stream  # noqa: SLF001 - its byte count marks the last complete record
            try:
                for rec in reader.records:
                    if isinstance(rec, Chunk):
                        try:
                            inner = breakup_chunk(rec, validate_crc=True)
                        except _DECODE_ERRORS:
                            bad_chunks += 1
                            good_end = stream.count
                            continue
                        chunks += 1
                        for r in inner:
                            self._take(r, msgs)
                    else:
                        self._take(rec, msgs)
                    good_end = stream.count
                    if isinstance(rec, Footer):
                        break
            except _DECODE_ERRORS as exc:
                if good_end == 0:
                    raise BagError(f"{self.path}: not an MCAP file ({type(exc).__name__}: {exc})") from None
                reason = "an incomplete chunk" if msgs or chunks else "an incomplete record"
        msgs.sort(key=lambda m: (m[0], m[1]))
        self.recovered = msgs
        for _, _, cid, _ in msgs:
            self.counts[cid] = self.counts.get(cid, 0) + 1
        lost = self.size - good_end
        text = f"{self.path.name}: no valid summary (truncated or unfinished); recovered {len(msgs)} " \
               f"messages from {chunks} complete chunks"
        if lost > 0:
            text += f"; the last {_kb(lost)} ({reason}) were lost"
        if bad_chunks:
            text += f"; {bad_chunks} corrupt chunks were skipped"
        warnings.append(text)

    def _take(self, rec: Any, msgs: list[tuple[int, int, int, bytes]]) -> None:
        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self.channels[rec.id] = rec
        elif isinstance(rec, Message):
            msgs.append((rec.log_time, len(msgs), rec.channel_id, rec.data))

    def _iter_sequential(self, topics: set[str] | None) -> Iterator[tuple[Channel, int, bytes]]:
        """Fast path: chunks that do not overlap in time are read one after the other."""
        channels = self.channels
        wanted = None if topics is None else {cid for cid, ch in channels.items() if ch.topic in topics}
        with open(self.path, "rb") as fh:
            for index in self.sequential_chunks or []:
                if wanted is not None and not wanted.intersection(index.message_index_offsets):
                    continue
                try:
                    fh.seek(index.chunk_start_offset + 9)
                    chunk = Chunk.read(ReadDataStream(fh))
                    records = breakup_chunk(chunk, validate_crc=True)
                except _DECODE_ERRORS as exc:
                    self.skip_chunk(index, f"{type(exc).__name__}: {exc}")
                    continue
                msgs = [r for r in records if isinstance(r, Message)
                        and (wanted is None or r.channel_id in wanted)]
                msgs.sort(key=lambda m: m.log_time)  # stable, O(n) when already in order
                for m in msgs:
                    yield channels[m.channel_id], m.log_time, m.data

    def skip_chunk(self, index: Any, reason: str) -> None:
        """A chunk that fails its CRC or does not decode: its messages are left out, the others are
        read, and one warning per chunk says which log times were lost."""
        if index.chunk_start_offset in self._skipped:
            return
        self._skipped.add(index.chunk_start_offset)
        self._warnings.append(
            f"{self.path.name}: corrupt chunk at byte {index.chunk_start_offset} ({reason}): skipped; "
            f"messages logged {index.message_start_time / 1e9:.3f}–{index.message_end_time / 1e9:.3f} s "
            "are lost, the rest of the file is read")

    def iter_raw(self, topics: set[str] | None) -> Iterator[tuple[Channel, int, bytes]]:
        if self.recovered is not None:
            for log_time, _, cid, data in self.recovered:
                ch = self.channels.get(cid)
                if ch is not None and (topics is None or ch.topic in topics):
                    yield ch, log_time, data
            return
        if self.sequential_chunks is not None:
            yield from self._iter_sequential(topics)
            return
        with open(self.path, "rb") as fh:
            reader = SeekingReader(fh, validate_crcs=True, record_size_limit=self.size)
            it = reader.iter_messages(topics=sorted(topics) if topics is not None else None,
                                      log_time_order=True)
            while True:
                try:
                    _, ch, msg = next(it)
                except StopIteration:
                    return
                except _DECODE_ERRORS as exc:
                    raise BagError(f"{self.path}: corrupt data ({type(exc).__name__}: {exc})") from None
                yield ch, msg.log_time, msg.data


class BagReader:
    """A rosbag2 directory (metadata.yaml + .mcap files) or a bare .mcap file."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.warnings: list[str] = []
        self.metadata: dict[str, Any] | None = None
        if not self.path.exists():
            raise BagError(f"{self.path}: no such bag (neither a directory nor an .mcap file)")
        files = self._files_of_directory() if self.path.is_dir() else [self.path]
        self._files = [_McapFile(f, self.warnings) for f in files]
        self._types: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        for f in self._files:
            for cid, ch in f.channels.items():
                schema = f.schemas.get(ch.schema_id)
                self._types.setdefault(ch.topic, schema.name if schema else "")
                self._counts[ch.topic] = self._counts.get(ch.topic, 0) + f.counts.get(cid, 0)
        self._decoders: dict[str, Any] = {}  # topic → decode(bytes), made on first use
        self._check_metadata()

    def _files_of_directory(self) -> list[Path]:
        meta = self.path / "metadata.yaml"
        mcaps = sorted(self.path.glob("*.mcap"))
        if meta.is_file():
            try:
                doc = yaml.safe_load(meta.read_text(encoding="utf-8"))
                info = doc["rosbag2_bagfile_information"]
                rel = [self.path / p for p in info.get("relative_file_paths", [])]
                self.metadata = info
            except (OSError, yaml.YAMLError, TypeError, KeyError, AttributeError, UnicodeDecodeError) as exc:
                self.warnings.append(f"{meta}: unreadable ({type(exc).__name__}); reading the .mcap "
                                     "files without it")
                rel = []
            if rel:
                missing = [p.name for p in rel if not p.is_file()]
                if missing:
                    self.warnings.append(f"{meta}: lists {', '.join(missing)}, which "
                                         f"{'is' if len(missing) == 1 else 'are'} not there")
                rel = [p for p in rel if p.is_file()]
                if rel:
                    return rel
        else:
            if mcaps:
                self.warnings.append(f"{self.path}: no metadata.yaml; reading "
                                     f"{', '.join(p.name for p in mcaps)} without it")
        if not mcaps:
            raise BagError(f"{self.path}: a directory with no .mcap file, not a bag")
        return mcaps

    def _check_metadata(self) -> None:
        if self.metadata is None:
            return
        try:
            listed = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], int(t["message_count"]))
                      for t in self.metadata.get("topics_with_message_count", [])}
            total = int(self.metadata.get("message_count", -1))
        except (TypeError, KeyError, ValueError, AttributeError):
            self.warnings.append("metadata.yaml: malformed topic list; trusting the .mcap file")
            return
        problems = []
        if total != sum(self._counts.values()):
            problems.append(f"message_count {total} vs {sum(self._counts.values())} in the file")
        for name, (ty, n) in listed.items():
            if name not in self._types:
                if n:
                    problems.append(f"{name} is not in the file")
            elif self._types[name] != ty:
                problems.append(f"{name} type {ty} vs {self._types[name]}")
            elif self._counts[name] != n:
                problems.append(f"{name} {n} messages vs {self._counts[name]}")
        for name in self._types:
            if name not in listed:
                problems.append(f"{name} is missing from metadata.yaml")
        if problems:
            self.warnings.append("metadata.yaml disagrees with the .mcap file (" + "; ".join(problems[:4])
                                 + ("; ..." if len(problems) > 4 else "") + "); trusting the file")

    # -- topics ------------------------------------------------------------------------------
    def topics(self) -> dict[str, tuple[str, int]]:
        """Topic name (as stored) → (type name, message count)."""
        return {t: (self._types[t], self._counts.get(t, 0)) for t in self._types}

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    def resolve(self, topic: str, namespace: str | None = None) -> str | None:
        """The bag's name for a topic given with or without a leading slash or under a namespace."""
        want = topic.strip("/")
        ns = (namespace or "").strip("/")
        candidates = [want] + ([f"{ns}/{want}"] if ns and not topic.startswith("/") else [])
        for c in candidates:
            for name in self._types:
                if name.strip("/") == c:
                    return name
        return None

    def _select(self, topics: Iterable[str] | None, namespace: str | None) -> set[str] | None:
        if topics is None:
            return None
        if isinstance(topics, str):
            topics = [topics]
        out = set()
        for t in topics:
            name = self.resolve(t, namespace)
            if name is not None:
                out.add(name)
        return out

    # -- messages ----------------------------------------------------------------------------
    def raw_messages(self, topics: Iterable[str] | None = None,
                     namespace: str | None = None) -> Iterator[BagMessage]:
        """(topic, type, log_time_ns, CDR bytes) in log-time order; absent topics are skipped."""
        selected = self._select(topics, namespace)
        if selected is not None and not selected:
            return
        gens = [((ch.topic, log, data) for ch, log, data in f.iter_raw(selected)) for f in self._files]
        it = gens[0] if len(gens) == 1 else heapq.merge(*gens, key=lambda m: m[1])
        types = self._types
        for topic, log, data in it:
            yield BagMessage(topic, types[topic], log, data)

    def messages(self, topics: Iterable[str] | None = None,
                 namespace: str | None = None) -> Iterator[BagMessage]:
        """(topic, type, log_time_ns, decoded message) in log-time order."""
        for topic, ty, log, data in self.raw_messages(topics, namespace):
            yield BagMessage(topic, ty, log, self.decode(topic, ty, data))

    def decode(self, topic: str, type_name: str, data: bytes) -> Any:
        """One message of ``topic`` (as stored) from its CDR bytes; BagError when they do not decode."""
        dec = self._decoders.get(topic)
        if dec is None:
            dec = self._decoders[topic] = self._decoder(topic, type_name)
        try:
            return dec(data)
        except Exception as exc:  # noqa: BLE001 - any decoder failure is bad data in the bag
            raise BagError(f"{self.path}: cannot decode a {type_name} message on {topic} "
                           f"({type(exc).__name__}: {exc})") from None

    def _decoder(self, topic: str, type_name: str) -> Any:
        """The installed ROS 2 class where there is one, else the schema stored in the bag
        (``mcap_ros2``): a plain install without rclpy reads every bag that carries its schemas."""
        try:
            cls = message_class(type_name)
            from rclpy.serialization import deserialize_message

            return lambda data: deserialize_message(data, cls)
        except (SchemaError, ImportError):
            pass
        from mcap_ros2.decoder import DecoderFactory

        schema = None
        for f in self._files:
            for ch in f.channels.values():
                if ch.topic == topic:
                    schema = f.schemas.get(ch.schema_id)
        if schema is None:
            raise BagError(f"{self.path}: {topic} has type {type_name!r}, which is not installed, and "
                           "the bag has no schema for it")
        try:
            decode = DecoderFactory().decoder_for("cdr", schema)
        except Exception as exc:  # noqa: BLE001 - a bad schema text in the file
            raise BagError(f"{self.path}: cannot parse the schema of {type_name} ({exc})") from None
        if decode is None:
            raise BagError(f"{self.path}: no decoder for schema encoding {schema.encoding!r}")
        return decode

    def offered_qos(self, topic: str) -> list[dict[str, Any]]:
        """The recorded offered QoS profiles of a topic (empty list if none)."""
        from tire_start_ros.bags.qos import parse_qos_profiles

        for f in self._files:
            for ch in f.channels.values():
                if ch.topic == topic:
                    try:
                        return parse_qos_profiles(ch.metadata.get("offered_qos_profiles", ""))
                    except yaml.YAMLError:
                        return []
        return []

    @property
    def recovered(self) -> bool:
        return any(f.recovered is not None for f in self._files)

    def time_range_ns(self) -> tuple[int, int] | None:
        """(first, last) log time, or None for an empty bag."""
        first = last = None
        for m in self.raw_messages():
            if first is None:
                first = m.log_time_ns
            last = m.log_time_ns
        return None if first is None else (first, last)  # type: ignore[return-value]


__all__ = ["BagError", "BagMessage", "BagReader", "relative_topic", "sample_time_ns"]
