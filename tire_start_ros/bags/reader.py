"""Read rosbag2 directories and bare ``.mcap`` files (contract §3), recovering damaged files.

Messages decode with the schema stored in the file (``mcap_ros2``; the installed or bundled ``.msg``
definition when the file has none), so the bag layer needs no ROS; :meth:`BagReader.read_arrays`
decodes the contract's one-float topics in bulk without any message object. A file
without a valid summary (a recorder killed with SIGKILL, a full disk, a truncated copy) is read
chunk by chunk: every complete chunk is kept and :attr:`BagReader.warnings` says what was lost.

rosbag2's zstd compression is read in both modes: ``compression_mode: message`` (each message's data
a zstd frame, decompressed as it is read) and ``file`` (``*.mcap.zstd``, stream-decompressed into a
temporary ``.mcap`` that is removed with the reader). sqlite3 storage (``.db3``) and other
compression formats are refused with a BagError that says so.
"""

from __future__ import annotations

import contextlib
import heapq
import os
import tempfile
import weakref
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import yaml
import zstandard
from mcap.records import Channel, Schema

from tire_start_ros.bags import cdr
from tire_start_ros.bags.mcap_file import ZSTD_MAGIC, BagError, McapFile
from tire_start_ros.bags.schemas import SchemaError, full_type, schema_text
from tire_start_ros.bags.topics import message_value, stamp_ns

if TYPE_CHECKING:
    import numpy as np

    from tire_start_ros.bags.arrays import TopicArrays


_SQLITE_MAGIC = b"SQLite format 3\x00"
ZSTD_MCAP_SUFFIXES = (".mcap.zstd", ".mcap.zst")  # rosbag2's file compression adds .zstd


def _sqlite_error(bag: Path) -> BagError:
    where: Path | str = bag if bag.is_dir() else "BAG_DIR"
    if not bag.is_dir() and (bag.parent / "metadata.yaml").is_file():
        where = bag.parent  # a .db3 of a bag directory: convert the directory
    return BagError(f"{bag}: sqlite3 storage (.db3) is not supported, only MCAP; convert it first "
                    f"(e.g. `rosbags-convert --src {where} --dst NEW_DIR --dst-storage mcap`, or "
                    "`ros2 bag convert`)")


def _remove(path: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


def _unpacked(it: Iterator[tuple[Channel, int, bytes]], unpack: Any) -> Iterator[tuple[str, int, bytes]]:
    for ch, log, data in it:
        yield ch.topic, log, unpack(data)


class BagMessage(NamedTuple):
    topic: str  # as stored in the bag (fully qualified when we wrote it)
    type_name: str
    log_time_ns: int
    message: Any  # decoded message, or CDR bytes from raw_messages()


def sample_time_ns(msg: Any, log_time_ns: int) -> int:
    """Time of a sample (contract §2): header.stamp where the type has one, else the log time; a
    stamp of 0 is unstamped and gives the log time too (the node uses its clock for it)."""
    t = stamp_ns(msg)
    return t or log_time_ns


def relative_topic(topic: str, namespace: str | None = None) -> str:
    """``/ns/wheel/force`` → ``wheel/force`` (namespace and leading slash removed)."""
    name = topic.strip("/")
    ns = (namespace or "").strip("/")
    if ns and name.startswith(ns + "/"):
        name = name[len(ns) + 1:]
    return name


class BagReader:
    """A rosbag2 directory (metadata.yaml + .mcap files) or a bare .mcap file."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.warnings: list[str] = []
        self.metadata: dict[str, Any] | None = None
        # per-message compression: "" none, "zstd", None not declared (no metadata.yaml): zstd frames
        # are recognised by their magic
        self._message_compression: str | None = None
        if not self.path.exists():
            raise BagError(f"{self.path}: no such bag (neither a directory nor an .mcap file)")
        files = self._files_of_directory() if self.path.is_dir() else [self.path]
        self._files = [self._open(f) for f in files]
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
            if self.metadata is not None:
                self._check_storage(self.metadata)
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
            mcaps = sorted(p for p in self.path.iterdir() if p.name.endswith(ZSTD_MCAP_SUFFIXES))
        if not mcaps:
            if any(self.path.glob("*.db3")):
                raise _sqlite_error(self.path)
            raise BagError(f"{self.path}: a directory with no .mcap file, not a bag")
        return mcaps

    def _check_storage(self, info: dict[str, Any]) -> None:
        """Refuse what cannot be read (sqlite3, another storage or compression format) in one line;
        note per-message zstd compression for the read paths."""
        storage = str(info.get("storage_identifier") or "mcap").strip().lower()
        if storage == "sqlite3":
            raise _sqlite_error(self.path)
        if storage != "mcap":
            raise BagError(f"{self.path}: storage {storage!r} (metadata.yaml storage_identifier) is not "
                           "supported, only MCAP")
        mode = str(info.get("compression_mode") or "").strip().lower()
        fmt = str(info.get("compression_format") or "").strip().lower()
        if mode in ("", "none", "storage"):  # storage: the MCAP chunks' own compression
            self._message_compression = ""
        elif mode not in ("message", "file"):
            raise BagError(f"{self.path}: compression_mode {mode!r} in metadata.yaml is not supported "
                           "(only none, message or file)")
        elif fmt != "zstd":
            raise BagError(f"{self.path}: {mode} compression with {fmt or 'an unnamed format'!r} is not "
                           "supported, only zstd; convert the bag first (e.g. `rosbags-convert --src "
                           f"{self.path} --dst NEW_DIR --compress zstd --compress-mode {mode}`)")
        else:
            self._message_compression = "zstd" if mode == "message" else ""

    def _open(self, path: Path) -> McapFile:
        """One file of the bag: an .mcap, or a zstd-compressed one (rosbag2 ``compression_mode:
        file``) read from a temporary decompressed copy; a sqlite3 file is refused."""
        with open(path, "rb") as fh:
            head = fh.read(len(_SQLITE_MAGIC))
        if head.startswith(_SQLITE_MAGIC) or path.suffix == ".db3":
            raise _sqlite_error(self.path)
        f = self._decompressed(path) if head.startswith(ZSTD_MAGIC) else McapFile(path, self.warnings)
        f.message_compression = self._message_compression
        return f

    def _decompressed(self, path: Path) -> McapFile:
        """A zstd-compressed .mcap streamed into a temporary file (bounded memory; it takes the
        uncompressed size on disk) that is removed when the McapFile is garbage (or at exit)."""
        fd, name = tempfile.mkstemp(prefix="tire-start-", suffix=".mcap")
        try:
            with open(path, "rb") as src, os.fdopen(fd, "wb") as dst:
                zstandard.ZstdDecompressor().copy_stream(src, dst)
            f = McapFile(Path(name), self.warnings, shown=path)
        except zstandard.ZstdError as exc:
            _remove(name)
            raise BagError(f"{path}: the zstd-compressed file does not decompress ({exc})") from None
        except OSError as exc:
            _remove(name)
            raise BagError(f"{path}: cannot decompress it into a temporary file in "
                           f"{tempfile.gettempdir()} ({exc.strerror or exc})") from None
        except BaseException:
            _remove(name)
            raise
        weakref.finalize(f, _remove, name)
        return f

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
        types = self._types
        for topic, log, data in self._merged(selected, unpack=True):
            yield BagMessage(topic, types[topic], log, data)

    def _merged(self, selected: set[str] | None, unpack: bool) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time, data) of every file in log-time order; ``unpack``: per-message
        compression undone (not needed for times and counts)."""
        gens: list[Iterator[tuple[str, int, bytes]]] = []
        for f in self._files:
            fn = f.message_unpacker() if unpack else None
            if fn is None:
                gens.append((ch.topic, log, data) for ch, log, data in f.iter_raw(selected))
            else:
                gens.append(_unpacked(f.iter_raw(selected), fn))
        return gens[0] if len(gens) == 1 else heapq.merge(*gens, key=lambda m: m[1])

    def messages(self, topics: Iterable[str] | None = None,
                 namespace: str | None = None) -> Iterator[BagMessage]:
        """(topic, type, log_time_ns, decoded message) in log-time order."""
        for topic, ty, log, data in self.raw_messages(topics, namespace):
            yield BagMessage(topic, ty, log, self.decode(topic, ty, data))

    def read_arrays(self, topics: Iterable[str]) -> dict[str, TopicArrays]:
        """Topic (as stored) → its messages as arrays (:mod:`tire_start_ros.bags.arrays`), in log-time
        order; absent or empty topics are left out. A header.stamp of 0 is unstamped: the log time
        is used (the node's rule), counted in ``unstamped``. Payloads that cannot be of the topic's
        declared type, or a message that does not decode, raise BagError."""
        import numpy as np  # here: the live tools read bags without paying for numpy

        from tire_start_ros.bags.arrays import (
            TopicArrays,
            decode_batch,
            in_log_order,
            walk_chunks,
            with_log_times_for_zero_stamps,
        )

        wanted = set(topics)
        try:
            raw = walk_chunks(self._files, wanted)
        except BagError:
            raise
        except Exception:  # noqa: BLE001 - anything unusual in the file: the general path below
            raw = None
        if raw is None:
            raw = {}
            for topic, ty, log, data in self.raw_messages(wanted):
                raw.setdefault(topic, (ty, [], []))
                raw[topic][1].append(log)
                raw[topic][2].append(data)
        out: dict[str, TopicArrays] = {}
        for topic, (ty, logs, datas) in raw.items():
            if not datas:
                continue
            log = np.asarray(logs, dtype=np.int64)
            batch = decode_batch(ty, datas, topic)
            if batch is None:
                stamps, values = self._decode_each(topic, ty, log, datas)
            else:
                values, stamps = batch
            unstamped = 0
            if stamps is None:
                stamps = log
            else:
                stamps, unstamped = with_log_times_for_zero_stamps(stamps, log)
            out[topic] = in_log_order(TopicArrays(stamps, log, values, ty, unstamped))
        return out

    def _decode_each(self, topic: str, type_name: str, log: np.ndarray,
                     datas: list[bytes]) -> tuple[np.ndarray | None, np.ndarray]:
        """(header stamps or None for a type without a header, values) message by message: the
        plain layouts directly, anything else through the schema decoder (:meth:`decode`)."""
        import numpy as np

        values = np.empty(len(log))
        stamps = np.array(log, dtype=np.int64)
        stamped = False
        for i, data in enumerate(datas):
            fast = cdr.decode_value(type_name, data)
            if fast is None:
                msg = self.decode(topic, type_name, data)
                values[i] = message_value(topic, msg)
                stamp = stamp_ns(msg)
            else:
                values[i], stamp = fast
            if stamp is not None:
                stamps[i] = stamp
                stamped = True
        return (stamps if stamped else None), values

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
        """A decoder from the schema stored in the bag (``mcap_ros2``), else from the installed (or
        bundled) ``.msg`` definition of the type: no rclpy, so a plain install reads every bag."""
        from mcap_ros2.decoder import DecoderFactory

        schema = None
        for f in self._files:
            for ch in f.channels.values():
                if ch.topic == topic:
                    schema = f.schemas.get(ch.schema_id)
        if schema is None:
            try:
                text = schema_text(type_name)
            except SchemaError:
                raise BagError(f"{self.path}: {topic} has type {type_name!r}, which is not installed, "
                               "and the bag has no schema for it") from None
            schema = Schema(id=0, name=full_type(type_name), encoding="ros2msg", data=text.encode())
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
        for _, log, _ in self._merged(None, unpack=False):
            if first is None:
                first = log
            last = log
        return None if first is None else (first, last)  # type: ignore[return-value]


__all__ = ["BagError", "BagMessage", "BagReader", "relative_topic", "sample_time_ns"]
