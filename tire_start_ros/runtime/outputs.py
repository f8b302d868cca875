"""How one model sample maps onto the contract's output topics (§2): shared by node and replay.

:data:`OUTPUTS` is the one table of which topic carries which :class:`SampleOutput` field, on which
schedule; the node's publishers, the replay's bag and the node's recorder are all made from it.

Two groups of topics, published on their own schedules (:class:`OutputSchedule`):

- per sample (every ``output_decimation``-th accepted wheel-force sample): x1, x2, the two
  wrenches and the stamped ``suspension/state`` (``sensor_msgs/JointState``);
- the tire state (temperature, pressure, c1, k1), which changes over seconds, at
  ``tire_state_rate`` Hz of *stamp* time, so a replay publishes exactly what the live node does.

Payloads are CDR bytes built here (no rclpy), byte-identical to rclpy's serialisation with zeroed
padding (tests/test_outputs_table.py, tests/test_bags_roundtrip.py), so node and replay write the
same bytes.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from operator import attrgetter
from typing import TYPE_CHECKING

from tire_start_ros.bags import cdr
from tire_start_ros.bags.topics import OUTPUT_TOPICS
from tire_start_ros.runtime.realtime import SampleOutput

if TYPE_CHECKING:
    from tire_start_ros.config.settings import RealtimeSettings

# JointState names of suspension/state, in the order of position, velocity and effort.
JOINT_NAMES = ("wheel", "body")
SAMPLE, TIRE = "sample", "tire"  # the two schedules of OutputSchedule

_TWO = struct.Struct("<2d")
_WRENCH = struct.Struct("<6d")
_U32 = struct.Struct("<I")
# name: sequence<string> ["wheel", "body"] (4-aligned lengths; "wheel\0" needs 2 bytes of padding)
_JOINT_NAMES_CDR = (_U32.pack(2) + _U32.pack(6) + b"wheel\x00" + b"\x00\x00" + _U32.pack(5) + b"body\x00")


def joint_state_cdr(stamp_ns: int, frame_id: str, position: tuple[float, float],
                    velocity: tuple[float, float], effort: tuple[float, float]) -> bytes:
    """CDR of sensor_msgs/msg/JointState with two joints (names ``wheel``, ``body``).

    Layout (XCDR1 little endian, alignment counted after the 4-byte encapsulation): header, then
    ``name`` (sequence of strings), then ``position``, ``velocity``, ``effort``: each a uint32
    count followed by float64 values aligned to 8.
    """
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    frame = frame_id.encode() + b"\x00"
    buf = bytearray(b"\x00\x01\x00\x00")
    buf += struct.pack("<iII", sec, nsec, len(frame)) + frame
    buf += bytes(-(len(buf) - 4) % 4)
    buf += _JOINT_NAMES_CDR
    for values in (position, velocity, effort):
        buf += bytes(-(len(buf) - 4) % 4)
        buf += _U32.pack(2)
        buf += bytes(-(len(buf) - 4) % 8)
        buf += _TWO.pack(*values)
    return bytes(buf)


# An encoder makes one topic's CDR from the sample, its header bytes (encapsulation, stamp, frame)
# and the frame id; the header is built once per sample and shared.
Encoder = Callable[[SampleOutput, bytes, str], bytes]


def _float64(field: str) -> Encoder:
    get, float64 = attrgetter(field), cdr.float64
    return lambda out, head, frame_id: float64(get(out))


def _wrench_z(field: str) -> Encoder:
    get, pack = attrgetter(field), _WRENCH.pack
    return lambda out, head, frame_id: head + pack(0.0, 0.0, get(out), 0.0, 0.0, 0.0)


def _value_and_variance(field: str) -> Encoder:
    get, pack = attrgetter(field), _TWO.pack
    return lambda out, head, frame_id: head + pack(get(out), 0.0)


def _joint_state(out: SampleOutput, head: bytes, frame_id: str) -> bytes:
    return joint_state_cdr(out.stamp_ns, frame_id, (out.x1, out.x2), (out.v1, out.v2),
                           (out.tire_force, out.strut_force))


@dataclass(frozen=True)
class OutputTopic:
    """One output topic: its message type, the :class:`SampleOutput` field(s) it carries, its schedule."""

    topic: str
    fields: tuple[str, ...]  # SampleOutput fields, in the order the message carries them
    schedule: str  # SAMPLE: every output_decimation-th sample; TIRE: at tire_state_rate Hz
    encode: Encoder

    @property
    def type_name(self) -> str:
        return OUTPUT_TOPICS[self.topic]


# THE table of outputs (contract §2): the node publishes, the replay writes and the recorder records
# these by topic name. A new output topic: add it to bags.topics.OUTPUT_TOPICS (its type) and here.
OUTPUTS: tuple[OutputTopic, ...] = (
    OutputTopic("suspension/x1", ("x1",), SAMPLE, _float64("x1")),
    OutputTopic("suspension/x2", ("x2",), SAMPLE, _float64("x2")),
    OutputTopic("suspension/tire_wrench", ("tire_force",), SAMPLE, _wrench_z("tire_force")),
    OutputTopic("suspension/strut_wrench", ("strut_force",), SAMPLE, _wrench_z("strut_force")),
    OutputTopic("suspension/state", ("x1", "x2", "v1", "v2", "tire_force", "strut_force"), SAMPLE,
                _joint_state),
    OutputTopic("tire/temperature", ("tire_temperature_c",), TIRE, _value_and_variance("tire_temperature_c")),
    OutputTopic("tire/pressure", ("tire_pressure_pa",), TIRE, _value_and_variance("tire_pressure_pa")),
    OutputTopic("tire/stiffness", ("tire_stiffness",), TIRE, _float64("tire_stiffness")),
    OutputTopic("tire/damping", ("tire_damping",), TIRE, _float64("tire_damping")),
)
OUTPUT_TABLE: dict[str, OutputTopic] = {o.topic: o for o in OUTPUTS}
PER_SAMPLE_TOPICS: tuple[str, ...] = tuple(o.topic for o in OUTPUTS if o.schedule == SAMPLE)
TIRE_TOPICS: tuple[str, ...] = tuple(o.topic for o in OUTPUTS if o.schedule == TIRE)
SAMPLE_TOPICS: tuple[str, ...] = PER_SAMPLE_TOPICS + TIRE_TOPICS
if set(SAMPLE_TOPICS) != set(OUTPUT_TOPICS) - {"diagnostics"}:
    raise RuntimeError("runtime.outputs.OUTPUTS and bags.topics.OUTPUT_TOPICS list different topics")
_SAMPLE_ENCODERS = tuple((o.topic, o.encode) for o in OUTPUTS if o.schedule == SAMPLE)
_TIRE_ENCODERS = tuple((o.topic, o.encode) for o in OUTPUTS if o.schedule == TIRE)


def output_values(out: SampleOutput) -> dict[str, float]:
    """topic -> the float it carries for this sample (the one-field topics)."""
    return {o.topic: getattr(out, o.fields[0]) for o in OUTPUTS if len(o.fields) == 1}


def sample_cdr(out: SampleOutput, frame_id: str = "") -> list[tuple[str, bytes]]:
    """(topic, CDR bytes) of the per-sample outputs; headers carry the sample stamp.

    The same bytes as :func:`tire_start_ros.bags.cdr.encode_value`, with the header built once
    per sample (this runs for every sample of a replay).
    """
    head = cdr.header_bytes(out.stamp_ns, frame_id)
    return [(topic, encode(out, head, frame_id)) for topic, encode in _SAMPLE_ENCODERS]


def tire_cdr(out: SampleOutput, frame_id: str = "") -> list[tuple[str, bytes]]:
    """(topic, CDR bytes) of the tire-state outputs at this sample."""
    head = cdr.header_bytes(out.stamp_ns, frame_id)
    return [(topic, encode(out, head, frame_id)) for topic, encode in _TIRE_ENCODERS]


class OutputSchedule:
    """Which outputs an accepted sample publishes; the node and the replay use the same one.

    Per-sample topics: the first accepted sample, then every ``decimation``-th. Tire topics: the
    first accepted sample, then the first sample at or after each instant of a grid of
    1/``tire_rate_hz`` from it (stamp time, not wall time), so that the rate is ``tire_rate_hz``
    on average whatever the input's rate; after a pause longer than a period the grid starts again
    at the next sample (no burst), and a stamp before the last tire publication (a reset)
    publishes at once. ``tire_rate_hz`` 0 means with every per-sample publication. (Until session
    22: 1/``tire_rate_hz`` past the last publication, which on a 30 Hz input stamped in float
    seconds, where three intervals come out a nanosecond short of 0.1 s, gave 7.5 Hz for 10, found
    from outside.)
    """

    def __init__(self, decimation: int, tire_rate_hz: float) -> None:
        self.configure(decimation, tire_rate_hz)
        self._count = 0
        self._last_tire_ns: int | None = None
        self._next_tire_ns = 0

    @classmethod
    def for_settings(cls, settings: RealtimeSettings) -> OutputSchedule:
        """The schedule of ``output_decimation`` and ``tire_state_rate``."""
        return cls(settings.output_decimation, settings.tire_state_rate)

    def configure(self, decimation: int, tire_rate_hz: float) -> None:
        """New settings at run time; the counting goes on."""
        self.decimation = max(1, int(decimation))
        self.tire_period_ns = 0 if tire_rate_hz <= 0 else int(round(1e9 / float(tire_rate_hz)))

    def __call__(self, stamp_ns: int) -> tuple[bool, bool]:
        """(publish the per-sample topics, publish the tire topics) for this accepted sample."""
        sample = self._count % self.decimation == 0
        self._count += 1
        if self.tire_period_ns == 0:
            return sample, sample
        last, period = self._last_tire_ns, self.tire_period_ns
        if last is None or stamp_ns < last:
            self._next_tire_ns = stamp_ns + period
        elif stamp_ns >= self._next_tire_ns:
            self._next_tire_ns += period
            if stamp_ns >= self._next_tire_ns:  # a pause: the grid from here
                self._next_tire_ns = stamp_ns + period
        else:
            return sample, False
        self._last_tire_ns = stamp_ns
        return sample, True
