"""Bulk reads of the contract's one-float topics as arrays (the analysis loads bags through this).

:meth:`BagReader.read_arrays <tire_start_ros.bags.reader.BagReader.read_arrays>` returns, per topic,
the sample stamps (``header.stamp`` where the type has one, else the log time: contract §2), the log
times and the values. ``mcap``'s record objects cost about 15 µs a message, too slow for a
10-minute 1 kHz bag of four topics, so intact indexed files are walked here chunk by chunk over the
decompressed bytes (CRC checked), and equal-length messages of the contract's plain layouts are
decoded in one numpy pass (per-message zstd data is decompressed first, as the reader's messages
are). Anything unusual (a recovered file, another compression, another layout)
falls back to the reader's general path, which gives the same arrays.

A header.stamp of 0 means "unstamped": the live node replaces it by its own clock, so here the log
time (when the recorder received the message) takes its place, counted in ``TopicArrays.unstamped``.
Payloads that cannot be messages of the channel's declared type (a Float64 written under a
WrenchStamped channel, or the other way round) raise BagError naming topic, type and size.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from tire_start_ros.bags.cdr import STAMPED_VALUE_SKIP
from tire_start_ros.bags.mcap_file import (
    MESSAGE_DATA,
    MESSAGE_HEAD,
    MESSAGE_OPCODE,
    RECORD_LENGTH,
    BagError,
    chunk_records,
)

_FLOAT64 = "std_msgs/msg/Float64"
_FLOAT64_SIZE = 12  # encapsulation + one double
# Bytes after the 8-aligned end of the header: WrenchStamped's six doubles, Temperature's and
# FluidPressure's value and variance.
_STAMPED_BODY = {"geometry_msgs/msg/WrenchStamped": 48, "sensor_msgs/msg/Temperature": 16,
                 "sensor_msgs/msg/FluidPressure": 16}
_HEAD_FIXED = 16  # encapsulation, stamp sec and nanosec, frame_id length
# A serialiser may pad the payload's end to 4 bytes (the encapsulation options say by how much).
_END_PADDING = 3


@dataclass(frozen=True)
class TopicArrays:
    """One topic's messages in log-time order (equal lengths; int64 ns, float64 values)."""

    stamps_ns: np.ndarray  # header.stamp where the type has one, else the log time
    log_ns: np.ndarray
    values: np.ndarray
    type_name: str
    unstamped: int = 0  # messages whose header.stamp was 0: their log time is in stamps_ns

    def __len__(self) -> int:
        return len(self.values)


RawTopics = dict[str, tuple[str, list[int], list[bytes]]]  # topic → (type, log times, CDR bytes)


def walk_chunks(files: Iterable[Any], topics: set[str]) -> RawTopics | None:
    """topic → (type, log times, CDR bytes) of intact indexed MCAP files, without record objects.

    ``files`` are the reader's files (``path``, ``recovered``, ``skip_chunk(index, reason)``,
    ``message_unpacker()``: the data of a message compressed on its own → CDR, or None). None
    when a file needs the reader's recovery or uses a compression other than zstd or none: the
    caller then reads through ``raw_messages``. A chunk failing its CRC is skipped with the reader's
    warning, as the general path does.
    """
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader

    out: RawTopics = {}
    for f in files:
        if f.recovered is not None:
            return None
        unpack = f.message_unpacker()
        with open(f.path, "rb") as fh:
            summary = SeekingReader(fh).get_summary()
            if summary is None:
                return None
            wanted: dict[int, tuple[list[int], list[bytes]]] = {}
            channels = summary.channels
            for cid, ch in summary.channels.items():
                if ch.topic in topics:
                    schema = summary.schemas.get(ch.schema_id)
                    entry = out.setdefault(ch.topic, (schema.name if schema is not None else "", [], []))
                    wanted[cid] = (entry[1], entry[2])
            for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                if not set(wanted).intersection(index.message_index_offsets):
                    continue
                try:
                    data = chunk_records(fh, index)
                except McapError as exc:  # the CRC; anything else propagates
                    f.skip_chunk(index, str(exc))
                    continue
                if data is None:
                    return None
                # The walk of mcap_file.chunk_messages, appending straight into the per-channel
                # lists: 10 % faster on a 10-minute bag than going through its tuples.
                pos, end = 0, len(data)
                unpack_len, unpack_head = RECORD_LENGTH.unpack_from, MESSAGE_HEAD.unpack_from
                before = [(lists, len(lists[0])) for lists in wanted.values()]
                stray = None
                while pos < end:
                    op = data[pos]
                    (length,) = unpack_len(data, pos + 1)
                    body = pos + 9
                    pos = body + length
                    if op == MESSAGE_OPCODE:
                        cid, _, log = unpack_head(data, body)
                        lists = wanted.get(cid)
                        if lists is not None:
                            lists[0].append(log)
                            stored = data[body + MESSAGE_DATA:pos]
                            lists[1].append(stored if unpack is None else unpack(stored))
                        elif cid not in channels:
                            stray = cid
                            break
                if stray is not None:  # garbage in a chunk without a CRC: as the reader's path does
                    for lists, n in before:
                        del lists[0][n:], lists[1][n:]
                    f.skip_chunk(index, f"a message on channel {stray}, which the file does not have")
    return out


def cdr_size(type_name: str, data: bytes) -> int | None:
    """The size a little-endian CDR message of a one-float contract type has with ``data``'s
    frame_id (None: another type or encoding, for the schema decoder to judge; -1: too short to
    hold a header)."""
    if len(data) < 4 or data[0] != 0 or data[1] != 1:
        return None
    if type_name == _FLOAT64:
        return _FLOAT64_SIZE
    body = _STAMPED_BODY.get(type_name)
    if body is None:
        return None
    if len(data) < _HEAD_FIXED:
        return -1
    pos = _HEAD_FIXED + int.from_bytes(data[12:16], "little")
    return pos + (-(pos - 4) % 8) + body


def payload_misfit(topic: str, type_name: str, data: bytes) -> str | None:
    """Why ``data`` cannot be a message of ``type_name`` (a one-line BagError text), or None when it
    fits or is not a layout checked here (big-endian CDR, other types)."""
    want = cdr_size(type_name, data)
    if want is None or 0 <= want <= len(data) <= want + _END_PADDING:
        return None
    if want < 0:
        need = f"shorter than the {_HEAD_FIXED} bytes of a header's stamp and frame_id length"
    else:
        need = f"a {type_name} with its frame_id is {want} bytes"
    return (f"{topic}: a {len(data)}-byte payload cannot be a {type_name} ({need}): the messages are "
            "not of the type the bag declares for the topic (written under another type?)")


def _refuse_misfits(topic: str, type_name: str, datas: list[bytes]) -> None:
    """BagError for the first payload that cannot be of ``type_name``."""
    for d in datas:
        why = payload_misfit(topic, type_name, d)
        if why is not None:
            raise BagError(why)


def decode_batch(type_name: str, datas: list[bytes],
                 topic: str = "") -> tuple[np.ndarray, np.ndarray | None] | None:
    """Vectorised decode of equal-length one-float CDR messages: (values, header stamps ns or None).

    None when the messages differ in length or are not the contract's little-endian layout of a
    Float64, WrenchStamped, Temperature or FluidPressure (then decode them one by one). Raises
    BagError when a payload cannot be of ``type_name`` at all (``topic`` names it in the message):
    a wrong type would otherwise be read as garbage, or fail deep in numpy.
    """
    n = len(datas)
    size = len(datas[0])
    if any(len(d) != size for d in datas):
        _refuse_misfits(topic, type_name, datas)
        return None
    _refuse_misfits(topic, type_name, datas[:1])
    if size < _FLOAT64_SIZE:
        return None
    a = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(n, size)
    if not (np.all(a[:, 0] == 0) and np.all(a[:, 1] == 1)):
        return None
    if type_name == _FLOAT64:
        if size != _FLOAT64_SIZE:
            return None
        return np.ascontiguousarray(a[:, 4:12]).view("<f8").ravel().copy(), None
    skip = STAMPED_VALUE_SKIP.get(type_name)
    body = _STAMPED_BODY.get(type_name)
    if skip is None or body is None:
        return None
    flen = np.ascontiguousarray(a[:, 12:16]).view("<u4").ravel()
    if not np.all(flen == flen[0]):  # equal sizes, other frame_ids: each checked on its own
        _refuse_misfits(topic, type_name, datas)
        return None
    pos = _HEAD_FIXED + int(flen[0])
    pos += -(pos - 4) % 8
    pos += skip
    sec = np.ascontiguousarray(a[:, 4:8]).view("<i4").ravel().astype(np.int64)
    nsec = np.ascontiguousarray(a[:, 8:12]).view("<u4").ravel().astype(np.int64)
    values = np.ascontiguousarray(a[:, pos:pos + 8]).view("<f8").ravel().copy()
    return values, sec * 1_000_000_000 + nsec


def with_log_times_for_zero_stamps(stamps: np.ndarray, log: np.ndarray) -> tuple[np.ndarray, int]:
    """(sample times, how many were unstamped): a header.stamp of 0 replaced by the log time, the
    node's rule (it uses its own clock, which the recorder's log time stands for)."""
    zero = stamps == 0
    unstamped = int(np.count_nonzero(zero))
    return (np.where(zero, log, stamps) if unstamped else stamps), unstamped


def in_log_order(arrays: TopicArrays) -> TopicArrays:
    """The same messages sorted by log time (stable), as ``raw_messages`` yields them."""
    log = arrays.log_ns
    if len(log) < 2 or not np.any(np.diff(log) < 0):
        return arrays
    order = np.argsort(log, kind="stable")
    return TopicArrays(arrays.stamps_ns[order], log[order], arrays.values[order], arrays.type_name,
                       arrays.unstamped)
