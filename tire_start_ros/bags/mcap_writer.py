"""A small, fast MCAP writer: the records rosbag2's MCAP storage writes, nothing more.

The ``mcap`` package's Writer encodes every message through several Python calls (about 10 µs a
message here); a replay of a 10-minute 1 kHz bag writes millions of messages, and the node records
at 9 kHz. This writer appends each message record with one ``struct.pack`` into the open chunk
(about 1 µs) and builds the message indexes, chunk indexes and statistics the summary needs;
``add_messages`` appends a whole block of messages with numpy (the replay's batched writing).
Its method names follow ``mcap.writer.Writer`` so callers can use either. Format:
https://mcap.dev/spec (records: Header, Schema, Channel, Chunk, MessageIndex, Metadata, DataEnd, Statistics,
ChunkIndex, MetadataIndex, SummaryOffset, Footer). Every file it writes is read back in the tests by the
``mcap`` reader with CRC validation and by ``rosbags``.
"""

from __future__ import annotations

import struct
import zlib
from typing import IO

import numpy as np

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX = 0x07, 0x08, 0x0B, 0x0C, 0x0D
OP_SUMMARY_OFFSET, OP_DATA_END = 0x0E, 0x0F

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log time, publish time
_MESSAGE_FIXED = 2 + 4 + 8 + 8
# The same head as a numpy record, for add_messages (packed: 31 bytes, like _MESSAGE_HEAD).
_MESSAGE_HEAD_DTYPE = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"),
                                ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8")])
if _MESSAGE_HEAD_DTYPE.itemsize != _MESSAGE_HEAD.size:
    raise RuntimeError("the numpy and struct message heads differ")


def _string(s: str) -> bytes:
    b = s.encode("utf-8")
    return struct.pack("<I", len(b)) + b


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def _string_map(items: dict[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in sorted(items.items()))
    return struct.pack("<I", len(body)) + body


class FastMcapWriter:
    """Write an MCAP file: ``start``, ``register_schema``/``register_channel``, ``add_message``,
    ``flush`` (close the open chunk and hand it to the OS), ``finish``."""

    def __init__(self, stream: IO[bytes], chunk_size: int = 1024 * 1024, compression: str = "zstd") -> None:
        if compression not in ("zstd", ""):
            raise ValueError(f"compression must be 'zstd' or '' (none), got {compression!r}")
        self._out = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._compressor = None
        if compression == "zstd":
            import zstandard

            self._compressor = zstandard.ZstdCompressor(level=3)
        self._offset = 0
        self._crc = 0  # CRC of the data section so far
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._t_start: int | None = None
        self._t_end = 0
        self._scratch_index = np.empty(0, dtype=np.int64)  # add_messages' gather buffers
        self._scratch_bytes = np.empty(0, dtype=np.uint8)
        self._new_chunk()

    # -- low level -------------------------------------------------------------------------
    def _emit(self, data: bytes) -> None:
        self._out.write(data)
        self._offset += len(data)
        self._crc = zlib.crc32(data, self._crc)

    def _new_chunk(self) -> None:
        self._buf = bytearray()
        self._index: dict[int, list[int]] = {}  # channel -> [log time, offset, ...]
        self._chunk_start: int | None = None
        self._chunk_end = 0

    # -- the mcap.writer.Writer interface ---------------------------------------------------
    def start(self, profile: str = "", library: str = "") -> None:
        self._emit(MAGIC)
        self._emit(_record(OP_HEADER, _string(profile) + _string(library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        rec = _record(OP_SCHEMA, struct.pack("<H", schema_id) + _string(name) + _string(encoding)
                      + struct.pack("<I", len(data)) + data)
        self._schemas.append(rec)
        self.flush(to_os=False)  # schemas and channels go between chunks, before their messages
        self._emit(rec)
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        channel_id = len(self._channels)  # rosbag2 numbers channels from 0
        rec = _record(OP_CHANNEL, struct.pack("<HH", channel_id, schema_id) + _string(topic)
                      + _string(message_encoding) + _string_map(metadata or {}))
        self._channels.append(rec)
        self._channel_counts[channel_id] = 0
        self.flush(to_os=False)
        self._emit(rec)
        return channel_id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record (rosbag2 stores its bag information in one named "rosbag2")."""
        self.flush(to_os=False)
        offset = self._offset
        rec = _record(OP_METADATA, _string(name) + _string_map(data))
        self._emit(rec)
        self._metadata_indexes.append(
            _record(OP_METADATA_INDEX, struct.pack("<QQ", offset, len(rec)) + _string(name)))

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        buf = self._buf
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = []
        index.append(log_time)
        index.append(len(buf))
        buf += _MESSAGE_HEAD.pack(OP_MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence,
                                  log_time, publish_time)
        buf += data
        if self._chunk_start is None or log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        self._channel_counts[channel_id] += 1
        self._message_count += 1
        if len(buf) >= self._chunk_size:
            self.flush(to_os=False)

    def add_messages(self, channel_ids: np.ndarray, log_times: np.ndarray, publish_times: np.ndarray,
                     sequences: np.ndarray, data: np.ndarray, offsets: np.ndarray, sizes: np.ndarray) -> None:
        """Many messages at once, in the order given: the same records and index entries as
        ``add_message`` called for each, built with numpy (one gather of heads and payloads).

        Message i is ``data[offsets[i]:offsets[i] + sizes[i]]`` (``data``: flat uint8). The whole
        block goes into the open chunk, which is closed after it if it reached ``chunk_size``.
        """
        n = len(log_times)
        if n == 0:
            return
        sizes = np.asarray(sizes, dtype=np.int64)
        heads = np.empty(n, dtype=_MESSAGE_HEAD_DTYPE)
        heads["opcode"] = OP_MESSAGE
        heads["length"] = _MESSAGE_FIXED + sizes
        heads["channel"] = channel_ids
        heads["sequence"] = sequences
        heads["log_time"] = log_times
        heads["publish_time"] = publish_times
        head = _MESSAGE_HEAD.size
        source = np.concatenate((heads.view(np.uint8), np.asarray(data, dtype=np.uint8)))
        # Two segments per message, head then payload, gathered into one block.
        heads_at = np.arange(n, dtype=np.int64) * head
        starts = np.column_stack((heads_at, n * head + np.asarray(offsets))).ravel()
        lengths = np.column_stack((np.full(n, head, dtype=np.int64), sizes)).ravel()
        placed = np.cumsum(lengths) - lengths
        block = self._gather(source, starts, lengths)
        record_offsets = len(self._buf) + placed[::2]
        for channel in np.unique(channel_ids).tolist():
            mine = channel_ids == channel
            entries = np.column_stack((np.asarray(log_times)[mine], record_offsets[mine])).ravel()
            index = self._index.get(channel)
            if index is None:
                index = self._index[channel] = []
            index.extend(entries.tolist())
            self._channel_counts[channel] += int(np.count_nonzero(mine))
        self._buf += memoryview(block)
        lo, hi = int(np.min(log_times)), int(np.max(log_times))
        if self._chunk_start is None or lo < self._chunk_start:
            self._chunk_start = lo
        if hi > self._chunk_end:
            self._chunk_end = hi
        self._message_count += n
        if len(self._buf) >= self._chunk_size:
            self.flush(to_os=False)

    def _gather(self, source: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """``source[starts[k]:starts[k] + lengths[k]]`` for every k, one after the other: an index
        that counts up by one inside a segment and jumps between them (a cumulative sum), in
        buffers kept from call to call (fresh ones per block cost page faults: 2× the time)."""
        keep = lengths > 0
        starts, lengths = starts[keep], lengths[keep]
        total = int(lengths.sum())
        if len(self._scratch_index) < total:
            size = 1 << max(16, (total - 1).bit_length())
            self._scratch_index = np.empty(size, dtype=np.int64)
            self._scratch_bytes = np.empty(size, dtype=np.uint8)
        index = self._scratch_index[:total]
        index[:] = 1
        index[0] = starts[0]
        index[np.cumsum(lengths[:-1])] = starts[1:] - (starts[:-1] + lengths[:-1] - 1)
        np.cumsum(index, out=index)
        return np.take(source, index, out=self._scratch_bytes[:total])

    def flush(self, to_os: bool = True) -> None:
        """Close the open chunk (if it holds messages); with ``to_os``, flush the stream too."""
        if self._buf:
            self._write_chunk()
        if to_os:
            self._out.flush()

    def finish(self) -> None:
        """Write the last chunk, the summary and the footer."""
        self.flush(to_os=False)
        self._emit(_record(OP_DATA_END, struct.pack("<I", self._crc)))
        summary_start = self._offset
        groups: list[tuple[int, int, int]] = []
        summary = bytearray()

        def group(opcode: int, records: list[bytes]) -> None:
            if records:
                start = summary_start + len(summary)
                for r in records:
                    summary.extend(r)
                groups.append((opcode, start, summary_start + len(summary) - start))

        group(OP_SCHEMA, self._schemas)
        group(OP_CHANNEL, self._channels)
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in sorted(self._channel_counts.items()))
        stats = struct.pack("<QHIIIIQQ", self._message_count, len(self._schemas), len(self._channels),
                            0, len(self._metadata_indexes), len(self._chunk_indexes), self._t_start or 0,
                            self._t_end)
        group(OP_STATISTICS, [_record(OP_STATISTICS, stats + struct.pack("<I", len(counts)) + counts)])
        group(OP_CHUNK_INDEX, self._chunk_indexes)
        group(OP_METADATA_INDEX, self._metadata_indexes)
        offsets_start = summary_start + len(summary)
        for opcode, start, length in groups:
            summary.extend(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", opcode, start, length)))
        footer_head = struct.pack("<BQQQ", OP_FOOTER, 8 + 8 + 4, summary_start, offsets_start)
        crc = zlib.crc32(footer_head, zlib.crc32(bytes(summary)))
        self._out.write(bytes(summary) + footer_head + struct.pack("<I", crc) + MAGIC)
        self._out.flush()

    # -- chunks ------------------------------------------------------------------------------
    def _write_chunk(self) -> None:
        raw = bytes(self._buf)
        data = self._compressor.compress(raw) if self._compressor is not None else raw
        start = self._offset
        body = (struct.pack("<QQQI", self._chunk_start, self._chunk_end, len(raw), zlib.crc32(raw))
                + _string(self._compression) + struct.pack("<Q", len(data)))
        self._emit(struct.pack("<BQ", OP_CHUNK, len(body) + len(data)) + body)
        self._emit(data)
        chunk_length = self._offset - start
        index_offsets = []
        for channel, entries in sorted(self._index.items()):
            index_offsets.append(struct.pack("<HQ", channel, self._offset))
            pairs = struct.pack(f"<{len(entries)}Q", *entries)
            self._emit(_record(OP_MESSAGE_INDEX, struct.pack("<HI", channel, len(pairs)) + pairs))
        offsets = b"".join(index_offsets)
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, struct.pack(
            "<QQQQ", self._chunk_start, self._chunk_end, start, chunk_length)
            + struct.pack("<I", len(offsets)) + offsets
            + struct.pack("<Q", self._offset - start - chunk_length)
            + _string(self._compression) + struct.pack("<QQ", len(data), len(raw))))
        if self._t_start is None or self._chunk_start < self._t_start:
            self._t_start = self._chunk_start
        self._t_end = max(self._t_end, self._chunk_end)
        self._new_chunk()
