"""The output topics' CDR for many samples at once (numpy), for the replay's batched writing.

Every output message has a fixed size for a given frame_id, and only its stamp and its floats
change from sample to sample. So each topic's rows are one template message with those fields
written in. The template and the field offsets come from the per-message encoder of
:data:`~tire_start_ros.runtime.outputs.OUTPUTS` itself: one message encoded with distinct sentinel
values shows where each field lands. The two encoders cannot drift apart, and the rows are the
same bytes as ``sample_cdr`` / ``tire_cdr`` (tests/test_output_columns.py).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from operator import attrgetter

import numpy as np

from tire_start_ros.bags import cdr
from tire_start_ros.runtime.outputs import OutputTopic
from tire_start_ros.runtime.realtime import SampleOutput

# Sentinels: values no template byte pattern holds by chance (found exactly once, else refused).
_SENTINEL_SEC, _SENTINEL_NSEC = 1_592_837_461, 918_273_645
_SENTINEL_STAMP = _SENTINEL_SEC * 1_000_000_000 + _SENTINEL_NSEC
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


def _sentinel(k: int) -> float:
    return -(1234.5678901 + 17.0 * k) * (1.0 + 2.0**-40)


class ColumnEncoder:
    """One output topic's CDR rows, ``(n, size)`` uint8, from a list of samples.

    Raises ValueError when a field cannot be located in the per-message encoding (a new layout);
    the caller then encodes message by message.
    """

    def __init__(self, topic: OutputTopic, frame_id: str) -> None:
        self.topic = topic.topic
        values = {f: 0.0 for f in SampleOutput.__dataclass_fields__ if f != "stamp_ns"}
        for k, name in enumerate(topic.fields):
            values[name] = _sentinel(k)
        probe = SampleOutput(stamp_ns=_SENTINEL_STAMP, **values)
        head = cdr.header_bytes(probe.stamp_ns, frame_id)
        encoded = topic.encode(probe, head, frame_id)
        self.fields: list[tuple[str, int]] = [(f, _find(encoded, struct.pack("<d", _sentinel(k)), f))
                                              for k, f in enumerate(topic.fields)]
        stamp = struct.pack("<iI", _SENTINEL_SEC, _SENTINEL_NSEC)  # header.stamp, where there is one
        self.stamp_offset = _find(encoded, stamp, "stamp") if stamp in encoded else None
        template = bytearray(encoded)
        for _, offset in self.fields:
            template[offset:offset + 8] = bytes(8)
        if self.stamp_offset is not None:
            template[self.stamp_offset:self.stamp_offset + 8] = bytes(8)
        self.template = np.frombuffer(bytes(template), dtype=np.uint8)
        self._get = {f: attrgetter(f) for f in topic.fields}

    @property
    def size(self) -> int:
        return len(self.template)

    def rows(self, samples: Sequence[SampleOutput]) -> np.ndarray:
        """The CDR of each sample's message, row by row."""
        n = len(samples)
        out = np.empty((n, self.size), dtype=np.uint8)
        out[:] = self.template
        for name, offset in self.fields:
            column = np.fromiter(map(self._get[name], samples), dtype="<f8", count=n)
            out[:, offset:offset + 8] = column.view(np.uint8).reshape(n, 8)
        if self.stamp_offset is not None:
            stamps = np.fromiter((s.stamp_ns for s in samples), dtype=np.int64, count=n)
            sec = stamps // 1_000_000_000
            if n and not (sec.min() >= _INT32_MIN and sec.max() <= _INT32_MAX):
                raise ValueError("a stamp outside builtin_interfaces/Time's int32 seconds")
            sec_nsec = np.empty((n, 2), dtype="<u4")
            sec_nsec[:, 0] = sec.astype("<i4").view("<u4")
            sec_nsec[:, 1] = stamps % 1_000_000_000
            out[:, self.stamp_offset:self.stamp_offset + 8] = sec_nsec.view(np.uint8).reshape(n, 8)
        return out


def _find(encoded: bytes, pattern: bytes, what: str) -> int:
    at = encoded.find(pattern)
    if at < 0 or encoded.find(pattern, at + 1) >= 0:
        raise ValueError(f"cannot locate {what} in the per-message encoding (not found or not unique)")
    return at
