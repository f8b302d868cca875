"""The few fields the node reads, parsed straight from the CDR bytes of its raw subscriptions.

rclpy turns every received message into a Python object (a C conversion plus the Python
constructor and field setters: tens of µs for a WrenchStamped); the node needs two numbers of it.
With ``raw=True`` subscriptions the callback gets the serialised bytes, which these functions read
with :mod:`struct` (about 1 µs), and the recorder stores those same bytes.

Only the layout every ROS 2 middleware sends is parsed here: XCDR1 little endian (encapsulation
``00 01``), alignment counted from the end of the 4-byte encapsulation header. Anything else (big
endian, XCDR2, a short buffer) returns None and the caller falls back to rclpy's own
``deserialize_message``, so a different sender costs time, never a wrong value.
"""

from __future__ import annotations

import struct
from operator import attrgetter
from typing import Any

_STAMP = struct.Struct("<iII")  # header.stamp.sec (int32), .nanosec (uint32), frame_id length
_F64 = struct.Struct("<d")
_CDR_LE = 1  # the second encapsulation byte: CDR little endian (PLAIN_CDR, XCDR1)
_OFF = 4  # alignment origin: the end of the encapsulation header


def _after_header(data: bytes) -> tuple[int, int] | None:
    """(stamp in ns, offset of the first float64 after the header, 8-aligned), or None."""
    if len(data) < 16 or data[1] != _CDR_LE or data[0] != 0:
        return None
    sec, nsec, n = _STAMP.unpack_from(data, _OFF)
    end = _OFF + 12 + n  # past frame_id (its length counts the NUL)
    end += -(end - _OFF) % 8
    return sec * 1_000_000_000 + nsec, end


def wrench_force_z(data: bytes) -> tuple[int, float] | None:
    """(header.stamp in ns, wrench.force.z) of a geometry_msgs/msg/WrenchStamped, or None."""
    head = _after_header(data)
    if head is None:
        return None
    stamp, pos = head
    if len(data) < pos + 48:  # force x, y, z, torque x, y, z
        return None
    return stamp, _F64.unpack_from(data, pos + 16)[0]


def temperature_value(data: bytes) -> float | None:
    """``temperature`` of a sensor_msgs/msg/Temperature (header, temperature, variance), or None."""
    head = _after_header(data)
    if head is None or len(data) < head[1] + 16:
        return None
    return _F64.unpack_from(data, head[1])[0]


def float64_value(data: bytes) -> float | None:
    """``data`` of a std_msgs/msg/Float64, or None."""
    if len(data) < 12 or data[1] != _CDR_LE or data[0] != 0:
        return None
    return _F64.unpack_from(data, _OFF)[0]


# --- the per-sample outputs, packed with one struct call per topic -------------------------------

_FLOAT64 = struct.Struct("<4sd")
_ENCAPS = b"\x00\x01\x00\x00"


def _header_format(frame: bytes, align: int) -> tuple[str, int]:
    """struct format of encapsulation + std_msgs/Header (sec, nanosec, frame_id), padded so the
    next field is ``align``-aligned; and the offset after it (from the encapsulation's end)."""
    end = 12 + len(frame)
    pad = -end % align
    return f"4siI I{len(frame)}s{pad}x", end + pad


def _wrench(field: str, frame: bytes) -> Any:
    head, _ = _header_format(frame, 8)
    pack = struct.Struct("<" + head + "6d").pack
    n = len(frame)

    def encode(out: Any, sec: int, nsec: int) -> bytes:  # force.z carries the value, the rest 0
        return pack(_ENCAPS, sec, nsec, n, frame, 0.0, 0.0, getattr(out, field), 0.0, 0.0, 0.0)
    return encode


def _float64(field: str, frame: bytes) -> Any:
    pack = _FLOAT64.pack

    def encode(out: Any, sec: int, nsec: int) -> bytes:
        return pack(_ENCAPS, getattr(out, field))
    return encode


def _joint_state(fields: tuple[str, ...], frame: bytes) -> Any:
    """sensor_msgs/JointState, joints ``wheel`` and ``body``: (position, velocity, effort) pairs
    from ``fields`` in that order, as runtime.outputs.joint_state_cdr lays them out."""
    from tire_start_ros.runtime.outputs import JOINT_NAMES

    head, pos = _header_format(frame, 4)
    names = struct.pack("<I", len(JOINT_NAMES))
    for name in JOINT_NAMES:
        text = name.encode() + b"\x00"
        names += struct.pack("<I", len(text)) + text
        names += bytes(-len(names) % 4) if name != JOINT_NAMES[-1] else b""
    fmt, pos = head + f"{len(names)}s", pos + len(names)
    for _ in range(3):  # position, velocity, effort: uint32 count (4-aligned), doubles (8-aligned)
        pad4 = -pos % 4
        pos += pad4 + 4
        pad8 = -pos % 8
        pos += pad8 + 16
        fmt += f"{pad4}xI{pad8}x2d"
    pack = struct.Struct("<" + fmt).pack
    n = len(frame)
    get = [attrgetter(f) for f in fields]
    a, b, c, d, e, f = get

    def encode(out: Any, sec: int, nsec: int) -> bytes:
        return pack(_ENCAPS, sec, nsec, n, frame, names,
                    2, a(out), b(out), 2, c(out), d(out), 2, e(out), f(out))
    return encode


_PACKERS = {"std_msgs/msg/Float64": _float64, "geometry_msgs/msg/WrenchStamped": _wrench}


class SamplePacker:
    """The per-sample outputs of :data:`tire_start_ros.runtime.outputs.OUTPUTS` as CDR, the same
    bytes as :func:`~tire_start_ros.runtime.outputs.sample_cdr` (tests/test_node_fastpath.py)
    with the header layout worked out once per frame_id: one ``struct.pack`` per topic.

    Raises ValueError for an output it has no layout for (a new topic or type in the table);
    the node then uses ``sample_cdr`` itself.
    """

    def __init__(self, frame_id: str = "") -> None:
        from tire_start_ros.runtime.outputs import OUTPUTS, SAMPLE

        frame = frame_id.encode() + b"\x00"
        self.frame_id = frame_id
        self.encoders: list[tuple[str, Any]] = []
        for o in OUTPUTS:
            if o.schedule != SAMPLE:
                continue
            if o.type_name == "sensor_msgs/msg/JointState" and len(o.fields) == 6:
                self.encoders.append((o.topic, _joint_state(o.fields, frame)))
            elif o.type_name in _PACKERS and len(o.fields) == 1:
                self.encoders.append((o.topic, _PACKERS[o.type_name](o.fields[0], frame)))
            else:
                raise ValueError(f"no packed layout for {o.topic} ({o.type_name}, fields {o.fields})")

    def __call__(self, out: Any) -> list[tuple[str, bytes]]:
        """(topic, CDR) of each per-sample output of ``out`` (a SampleOutput), in table order."""
        sec, nsec = divmod(out.stamp_ns, 1_000_000_000)
        return [(topic, encode(out, sec, nsec)) for topic, encode in self.encoders]
