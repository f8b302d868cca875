"""Bulk reads of the contract's one-float topics as arrays (the analysis loads bags through this).

:meth:`BagReader.read_arrays <tire_start_ros.bags.reader.BagReader.read_arrays>` returns, per topic,
the sample stamps (``header.stamp`` where the type has one, else the log time: contract §2), the log
times and the values. ``mcap``'s record objects cost about 15 µs a message, too slow for a
10-minute 1 kHz bag of four topics, so intact indexed files are walked here chunk by chunk over the
decompressed bytes (CRC checked), and equal-length messages of the contract's plain layouts are
decoded in one numpy pass (per-message zstd data is decompressed first, as the reader's messages
are). Anything unusual (a recovered file, another compression, another layout)
falls back to the reader's general path, which gives the same arrays.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from tire_start_ros.bags.cdr import STAMPED_VALUE_SKIP

_MESSAGE_OPCODE = 0x05
_MESSAGE_HEAD = struct.Struct("<HIQ")  # channel id, sequence, log time (then publish time, data)
_U64 = struct.Struct("<Q")
_MESSAGE_DATA = 22  # bytes of the message record before its data (2 + 4 + 8 + 8)


@dataclass(frozen=True)
class TopicArrays:
    """One topic's messages in log-time order (equal lengths; int64 ns, float64 values)."""

    stamps_ns: np.ndarray  # header.stamp where the type has one, else the log time
    log_ns: np.ndarray
    values: np.ndarray
    type_name: str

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
    from mcap.data_stream import ReadDataStream
    from mcap.reader import SeekingReader
    from mcap.records import Chunk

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
                fh.seek(index.chunk_start_offset + 9)  # past the record's opcode and length
                chunk = Chunk.read(ReadDataStream(fh))
                if chunk.compression == "zstd":
                    import zstandard

                    data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
                elif chunk.compression == "":
                    data = chunk.data
                else:
                    return None
                if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
                    f.skip_chunk(index, "CRC mismatch")
                    continue
                pos, end = 0, len(data)
                unpack_len, unpack_head = _U64.unpack_from, _MESSAGE_HEAD.unpack_from
                before = [(lists, len(lists[0])) for lists in wanted.values()]
                stray = None
                while pos < end:
                    op = data[pos]
                    (length,) = unpack_len(data, pos + 1)
                    body = pos + 9
                    pos = body + length
                    if op == _MESSAGE_OPCODE:
                        cid, _, log = unpack_head(data, body)
                        lists = wanted.get(cid)
                        if lists is not None:
                            lists[0].append(log)
                            stored = data[body + _MESSAGE_DATA:pos]
                            lists[1].append(stored if unpack is None else unpack(stored))
                        elif cid not in channels:
                            stray = cid
                            break
                if stray is not None:  # garbage in a chunk without a CRC: as the reader's path does
                    for lists, n in before:
                        del lists[0][n:], lists[1][n:]
                    f.skip_chunk(index, f"a message on channel {stray}, which the file does not have")
    return out


def decode_batch(type_name: str, datas: list[bytes]) -> tuple[np.ndarray, np.ndarray | None] | None:
    """Vectorised decode of equal-length one-float CDR messages: (values, stamps ns or None).

    None when the messages differ in length or are not the contract's little-endian layout of a
    Float64, WrenchStamped, Temperature or FluidPressure (then decode them one by one).
    """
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
    skip = STAMPED_VALUE_SKIP.get(type_name)
    if skip is None:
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


def in_log_order(arrays: TopicArrays) -> TopicArrays:
    """The same messages sorted by log time (stable), as ``raw_messages`` yields them."""
    log = arrays.log_ns
    if len(log) < 2 or not np.any(np.diff(log) < 0):
        return arrays
    order = np.argsort(log, kind="stable")
    return TopicArrays(arrays.stamps_ns[order], log[order], arrays.values[order], arrays.type_name)
