"""How one model sample maps onto the contract's output topics (§2): shared by node and replay.

Two groups of topics, published on their own schedules (:class:`OutputSchedule`):

- per sample (every ``output_decimation``-th accepted wheel-force sample): x1, x2, the two
  wrenches and the stamped ``suspension/state`` (``sensor_msgs/JointState``);
- the tire state (temperature, pressure, c1, k1), which changes over seconds, at
  ``tire_state_rate`` Hz of *stamp* time, so a replay publishes exactly what the live node does.

Payloads are CDR bytes built here (no rclpy), byte-identical to rclpy's serialisation with zeroed
padding (tests/test_samples_cdr.py), so node and replay write the same bytes.
"""

from __future__ import annotations

import struct

from tire_start_ros.bags import cdr
from tire_start_ros.bags.topics import OUTPUT_TOPICS
from tire_start_ros.model.realtime import SampleOutput

# The output topics with one message per published sample, and the tire-state topics.
PER_SAMPLE_TOPICS: tuple[str, ...] = ("suspension/x1", "suspension/x2", "suspension/tire_wrench",
                                      "suspension/strut_wrench", "suspension/state")
TIRE_TOPICS: tuple[str, ...] = ("tire/temperature", "tire/pressure", "tire/stiffness", "tire/damping")
SAMPLE_TOPICS: tuple[str, ...] = PER_SAMPLE_TOPICS + TIRE_TOPICS
assert set(SAMPLE_TOPICS) == set(OUTPUT_TOPICS) - {"diagnostics"}
# JointState names of suspension/state, in the order of position, velocity and effort.
JOINT_NAMES = ("wheel", "body")


def output_values(out: SampleOutput) -> dict[str, float]:
    """topic -> the float it carries for this sample (suspension/state carries several)."""
    return {
        "suspension/x1": out.x1,
        "suspension/x2": out.x2,
        "suspension/tire_wrench": out.tire_force,
        "suspension/strut_wrench": out.strut_force,
        "tire/temperature": out.tire_temperature_c,
        "tire/pressure": out.tire_pressure_pa,
        "tire/stiffness": out.tire_stiffness,
        "tire/damping": out.tire_damping,
    }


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


def sample_cdr(out: SampleOutput, frame_id: str = "") -> list[tuple[str, bytes]]:
    """(topic, CDR bytes) of the per-sample outputs; headers carry the sample stamp.

    The same bytes as :func:`tire_start_ros.bags.cdr.encode_value`, with the header built once
    per sample (this runs for every sample of a replay).
    """
    head = cdr.header_bytes(out.stamp_ns, frame_id)
    return [
        ("suspension/x1", cdr.float64(out.x1)),
        ("suspension/x2", cdr.float64(out.x2)),
        ("suspension/tire_wrench", head + _WRENCH.pack(0.0, 0.0, out.tire_force, 0.0, 0.0, 0.0)),
        ("suspension/strut_wrench", head + _WRENCH.pack(0.0, 0.0, out.strut_force, 0.0, 0.0, 0.0)),
        ("suspension/state", joint_state_cdr(out.stamp_ns, frame_id, (out.x1, out.x2), (out.v1, out.v2),
                                             (out.tire_force, out.strut_force))),
    ]


def tire_cdr(out: SampleOutput, frame_id: str = "") -> list[tuple[str, bytes]]:
    """(topic, CDR bytes) of the tire-state outputs at this sample."""
    head = cdr.header_bytes(out.stamp_ns, frame_id)
    return [
        ("tire/temperature", head + _TWO.pack(out.tire_temperature_c, 0.0)),
        ("tire/pressure", head + _TWO.pack(out.tire_pressure_pa, 0.0)),
        ("tire/stiffness", cdr.float64(out.tire_stiffness)),
        ("tire/damping", cdr.float64(out.tire_damping)),
    ]


class OutputSchedule:
    """Which outputs an accepted sample publishes; the node and the replay use the same one.

    Per-sample topics: the first accepted sample, then every ``decimation``-th. Tire topics: the
    first accepted sample, then whenever the stamp is at least 1/``tire_rate_hz`` past the last
    tire publication (stamp time, not wall time); a stamp before it (a reset) publishes at once.
    ``tire_rate_hz`` 0 means with every per-sample publication.
    """

    def __init__(self, decimation: int, tire_rate_hz: float) -> None:
        self.configure(decimation, tire_rate_hz)
        self._count = 0
        self._last_tire_ns: int | None = None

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
        last = self._last_tire_ns
        tire = last is None or stamp_ns < last or stamp_ns - last >= self.tire_period_ns
        if tire:
            self._last_tire_ns = stamp_ns
        return sample, tire
