"""One ``.mcap`` file of a bag: its summary when that is sound, else recovered chunk by chunk.

The reader (:mod:`tire_start_ros.bags.reader`) merges these; :mod:`tire_start_ros.bags.arrays` walks
their chunks for the bulk read. A corrupt chunk is skipped with one warning in the reader's list.
The stored message data may be zstd frames (rosbag2 ``compression_mode: message``): both read paths
take it through :meth:`McapFile.message_unpacker`, so everything above sees plain CDR.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Container, Iterator
from operator import itemgetter
from pathlib import Path
from typing import Any

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk


class BagError(Exception):
    """The path is not a readable bag (missing, empty, not MCAP, ...)."""



MCAP_MAGIC = b"\x89MCAP0\r\n"  # the first and last bytes of every MCAP file
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"  # a zstd frame; CDR data starts with 0x00 (its encapsulation id)

_DECODE_ERRORS = (McapError, ValueError, EOFError, OSError, IndexError, KeyError, TypeError,
                  MemoryError, struct.error, zstandard.ZstdError)


# The layout of a Message record inside a chunk (shared with arrays.walk_chunks).
MESSAGE_OPCODE = 0x05
RECORD_LENGTH = struct.Struct("<Q")  # after the opcode byte
MESSAGE_HEAD = struct.Struct("<HIQ")  # channel id, sequence, log time (then publish time, data)
MESSAGE_DATA = 22  # bytes of a message record before its data (2 + 4 + 8 + 8)


def chunk_records(fh: Any, index: Any) -> bytes | None:
    """The records of the chunk at ``index`` (a ChunkIndex), decompressed and CRC-checked; None for
    a compression other than zstd or none. A damaged chunk raises one of ``_DECODE_ERRORS``."""
    fh.seek(index.chunk_start_offset + 9)  # past the record's opcode and length
    chunk = Chunk.read(ReadDataStream(fh))
    if chunk.compression == "zstd":
        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "":
        data = chunk.data
    else:
        return None
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise McapError("CRC mismatch")
    return data


def chunk_messages(data: bytes, wanted: Container[int],
                   channels: Container[int]) -> tuple[list[tuple[int, int, bytes]], int | None]:
    """(channel id, log time, stored data) of a chunk's message records on the ``wanted``
    channels, in file order, without record objects (mcap's cost about 15 µs a message); and the
    first channel id not in ``channels`` (garbage in a chunk without a CRC), else None."""
    out: list[tuple[int, int, bytes]] = []
    take = out.append
    unpack_len, unpack_head = RECORD_LENGTH.unpack_from, MESSAGE_HEAD.unpack_from
    pos, end = 0, len(data)
    while pos < end:
        op = data[pos]
        (length,) = unpack_len(data, pos + 1)
        body = pos + 9
        pos = body + length
        if pos > end:
            raise McapError("a record runs past the end of its chunk")
        if op == MESSAGE_OPCODE:
            cid, _, log = unpack_head(data, body)
            if cid in wanted:
                take((cid, log, data[body + MESSAGE_DATA:pos]))
            elif cid not in channels:
                return out, cid
    return out, None


def _kb(n: int) -> str:
    if n < 1000:
        return f"{n} bytes"
    return f"{n / 1000:.1f} kB" if n < 1_000_000 else f"{n / 1e6:.1f} MB"


# What the record a file was cut in held, by its MCAP opcode (the summary section's records
# carry no message: a file cut there lost none). Found from outside: a file 10 bytes short
# said "the last 0.0 kB (an incomplete chunk) were lost" although every message was read.
_CUT_RECORD = {0x03: "an incomplete schema", 0x04: "an incomplete channel", 0x05: "an incomplete message",
               0x06: "an incomplete chunk", 0x07: "an incomplete message index of a chunk"}
_NO_MESSAGES = "the end of the file's index and summary records, which hold no messages"


def _cut_in_header(fh: Any, size: int) -> bool:
    """Whether the file is an MCAP file's start cut inside its magic or its header record (a
    magic with garbage after it is corrupt, not cut)."""
    fh.seek(0)
    head = fh.read(len(MCAP_MAGIC) + 9)
    if len(head) <= len(MCAP_MAGIC):
        return bool(head) and MCAP_MAGIC.startswith(head)
    if not head.startswith(MCAP_MAGIC):
        return False
    if len(head) < len(MCAP_MAGIC) + 9:
        return head[len(MCAP_MAGIC)] == 0x01
    opcode, length = struct.unpack_from("<BQ", head, len(MCAP_MAGIC))
    return opcode == 0x01 and len(MCAP_MAGIC) + 9 + length > size


class McapFile:
    """One .mcap file: indexed when its summary is sound, else recovered chunk by chunk."""

    def __init__(self, path: Path, warnings: list[str], shown: Path | None = None) -> None:
        self.path = path  # the file read: a temporary one when the bag's file is zstd-compressed
        self.shown = shown or path  # the name messages give (the bag's own file)
        # rosbag2 per-message compression of the data: "" none, "zstd", None not declared (no
        # metadata.yaml): zstd frames are recognised by their magic, CDR never starts with it
        self.message_compression: str | None = ""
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
        good_end = salvaged = 0
        reason = "an incomplete record"
        summary_reached = False  # the data section's end read: what follows holds no messages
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
                    summary_reached = summary_reached or isinstance(rec, DataEnd)
                    if isinstance(rec, Footer):
                        break
            except _DECODE_ERRORS as exc:
                if good_end == 0:
                    if _cut_in_header(fh, self.size):  # found from outside: 5-30 byte cuts
                        raise BagError(f"{self.shown}: a truncated MCAP file: only {self.size} bytes, cut "
                                       "before its first complete record, so no message can be recovered"
                                       ) from None
                    raise BagError(f"{self.shown}: not an MCAP file ({type(exc).__name__}: {exc})") from None
                fh.seek(good_end)
                opcode = fh.read(1)
                # Only past the data section's end is a cut record sure to hold no messages: a cut
                # among a chunk's message indexes or a schema (found from outside) loses every chunk
                # after it. Messages of a chunk that was cut are lost in any case.
                if summary_reached:
                    reason = _NO_MESSAGES
                elif opcode:
                    reason = _CUT_RECORD.get(opcode[0], "an incomplete record")
                salvaged = self._salvage_cut_chunk(fh, good_end, msgs)
        msgs.sort(key=lambda m: (m[0], m[1]))
        self.recovered = msgs
        for _, _, cid, _ in msgs:
            self.counts[cid] = self.counts.get(cid, 0) + 1
        lost = self.size - good_end
        text = f"{self.shown.name}: no valid summary (truncated or unfinished); recovered {len(msgs)} " \
               f"messages from {chunks} complete chunks"
        if lost > 0 and salvaged:
            text += (f"; the last {_kb(lost)} were an incomplete uncompressed chunk: {salvaged} whole "
                     "messages were read from it record by record, the rest was lost")
        elif lost > 0 and reason == _NO_MESSAGES:
            text += f"; the last {_kb(lost)} were {reason}: no message was lost"
        elif lost > 0:
            text += (f"; the last {_kb(lost)} ({reason}) were lost, and with them any message "
                     "recorded after it")
        if bad_chunks:
            text += f"; {bad_chunks} corrupt chunks were skipped"
        warnings.append(text)

    def _salvage_cut_chunk(self, fh: Any, offset: int, msgs: list[tuple[int, int, int, bytes]]) -> int:
        """The whole records of an uncompressed chunk that the cut ended inside (writers such as
        rosbags write chunks of about a megabyte, seconds of data): read one by one up to the cut.
        A compressed chunk cannot be read in part; returns the number of messages taken."""
        fh.seek(offset)
        head = fh.read(1 + 8 + 8 + 8 + 8 + 4 + 4)
        if len(head) < 41 or head[0] != 0x06:  # not a chunk
            return 0
        (name_len,) = struct.unpack_from("<I", head, 37)
        name = fh.read(name_len)
        records_len = fh.read(8)
        if name != b"" or len(records_len) < 8:  # compressed, or cut inside the chunk's header
            return 0
        before = len(msgs)
        try:
            for rec in StreamReader(fh, skip_magic=True, record_size_limit=self.size).records:
                self._take(rec, msgs)
        except _DECODE_ERRORS:
            pass  # the cut: every record before it is whole
        return len(msgs) - before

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
        wanted = {cid for cid, ch in channels.items() if topics is None or ch.topic in topics}
        with open(self.path, "rb") as fh:
            for index in self.sequential_chunks or []:
                if topics is not None and not wanted.intersection(index.message_index_offsets):
                    continue
                try:
                    data = chunk_records(fh, index)
                    if data is None:  # another compression (lz4): mcap's own records
                        fh.seek(index.chunk_start_offset + 9)
                        records = breakup_chunk(Chunk.read(ReadDataStream(fh)), validate_crc=True)
                        msgs = [(r.channel_id, r.log_time, r.data) for r in records if isinstance(r, Message)
                                and r.channel_id in wanted]
                        stray = next((r.channel_id for r in records if isinstance(r, Message)
                                      and r.channel_id not in channels), None)
                    else:
                        msgs, stray = chunk_messages(data, wanted, channels)
                except _DECODE_ERRORS as exc:
                    self.skip_chunk(index, f"{type(exc).__name__}: {exc}")
                    continue
                if stray is not None:  # garbage in a chunk without a CRC (rosbags writes none)
                    self.skip_chunk(index, f"a message on channel {stray}, which the file does not have")
                    continue
                msgs.sort(key=itemgetter(1))  # by log time; stable, O(n) when already in order
                for cid, log, stored in msgs:
                    yield channels[cid], log, stored

    def skip_chunk(self, index: Any, reason: str) -> None:
        """A chunk that fails its CRC or does not decode: its messages are left out, the others are
        read, and one warning per chunk says which log times were lost."""
        if index.chunk_start_offset in self._skipped:
            return
        self._skipped.add(index.chunk_start_offset)
        self._warnings.append(
            f"{self.shown.name}: corrupt chunk at byte {index.chunk_start_offset} ({reason}): skipped; "
            f"messages logged {index.message_start_time / 1e9:.3f}–{index.message_end_time / 1e9:.3f} s "
            "are lost, the rest of the file is read")

    def message_unpacker(self) -> Callable[[bytes], bytes] | None:
        """The stored data of one message → its CDR bytes; None when the data is stored as is.
        A frame that does not decompress raises BagError naming the file."""
        if self.message_compression == "":
            return None
        dctx = zstandard.ZstdDecompressor()
        only_frames = self.message_compression is None
        shown = self.shown

        def unpack(data: bytes) -> bytes:
            if only_frames and data[:4] != ZSTD_MAGIC:
                return data
            try:
                return dctx.decompress(data)
            except zstandard.ZstdError:
                try:  # a frame without its content size in the header
                    return dctx.decompressobj().decompress(data)
                except zstandard.ZstdError as exc:
                    raise BagError(f"{shown}: a message's data (per-message zstd compression) does "
                                   f"not decompress ({exc})") from None

        return unpack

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
                    raise BagError(f"{self.shown}: corrupt data ({type(exc).__name__}: {exc})") from None
                yield ch, msg.log_time, msg.data
