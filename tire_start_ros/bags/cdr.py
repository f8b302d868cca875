"""Zero the CDR alignment padding that ``rclpy.serialization`` leaves uninitialised.

rclpy (Fast CDR) does not clear the padding bytes it skips for alignment, so the same message
serialises to different bytes from run to run. Bags written from message objects would then not be
byte-for-byte reproducible (replay's determinism, the bundled bags). :func:`canonical_cdr` clears
the padding for the contract's types (§2); other types pass through unchanged.
"""

from __future__ import annotations

import struct

_U32 = struct.Struct("<I")
_HEADER_THEN_FLOAT64 = {"geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/Temperature",
                        "sensor_msgs/msg/FluidPressure"}
_OFF = 4  # alignment is counted from the end of the 4-byte encapsulation header


def _zero_to(buf: bytearray, pos: int, align: int) -> int:
    end = pos + (-(pos - _OFF) % align)
    buf[pos:end] = bytes(end - pos)
    return end


def _string(buf: bytearray, pos: int) -> int:
    pos = _zero_to(buf, pos, 4)
    (n,) = _U32.unpack_from(buf, pos)
    return pos + 4 + n


def _header(buf: bytearray) -> int:
    return _string(buf, _OFF + 8)  # stamp (sec, nanosec), then frame_id


def canonical_cdr(type_name: str, data: bytes) -> bytes:
    """The same CDR with every alignment padding byte set to zero (little-endian CDR only)."""
    if len(data) < 4 or data[1] != 1:  # not CDR_LE: leave it alone
        return data
    try:
        if type_name in _HEADER_THEN_FLOAT64:
            buf = bytearray(data)
            _zero_to(buf, _header(buf), 8)
            return bytes(buf)
        if type_name == "sensor_msgs/msg/JointState":
            buf = bytearray(data)
            pos = _zero_to(buf, _header(buf), 4)
            (count,) = _U32.unpack_from(buf, pos)
            pos += 4
            for _ in range(count):  # name
                pos = _string(buf, pos)
            for _ in range(3):  # position, velocity, effort
                pos = _zero_to(buf, pos, 4)
                (n,) = _U32.unpack_from(buf, pos)
                pos = _zero_to(buf, pos + 4, 8) + 8 * n
            return bytes(buf)
        if type_name == "diagnostic_msgs/msg/DiagnosticArray":
            buf = bytearray(data)
            pos = _zero_to(buf, _header(buf), 4)
            (count,) = _U32.unpack_from(buf, pos)
            pos += 4
            for _ in range(count):
                pos += 1  # level (byte)
                for _ in range(3):  # name, message, hardware_id
                    pos = _string(buf, pos)
                pos = _zero_to(buf, pos, 4)
                (nvalues,) = _U32.unpack_from(buf, pos)
                pos += 4
                for _ in range(2 * nvalues):  # key, value
                    pos = _string(buf, pos)
            return bytes(buf)
    except (struct.error, IndexError):
        return data
    return data


# -- fast encode/decode of the one-float contract types (no rclpy in the loop) --------------------
_ENCAPS = b"\x00\x01\x00\x00"  # CDR little-endian, no options
_F64 = struct.Struct("<d")
_STAMP = struct.Struct("<iII")  # sec, nanosec, frame_id length (with NUL)


def header_bytes(stamp_ns: int, frame_id: str = "") -> bytes:
    """Encapsulation + std_msgs/Header, padded so the doubles that follow are 8-aligned."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    frame = frame_id.encode() + b"\x00"
    head = _ENCAPS + _STAMP.pack(sec, nsec, len(frame)) + frame
    return head + bytes(-(len(head) - _OFF) % 8)


def encode_value(type_name: str, value: float, stamp_ns: int = 0, frame_id: str = "") -> bytes:
    """CDR of a one-float contract message, byte-identical to rclpy's with zeroed padding.

    Float64: data. WrenchStamped: header, force.z = value, the rest 0. Temperature and
    FluidPressure: header, the value, variance 0.
    """
    if type_name == "std_msgs/msg/Float64":
        return _ENCAPS + _F64.pack(value)
    if type_name == "geometry_msgs/msg/WrenchStamped":
        return header_bytes(stamp_ns, frame_id) + struct.pack("<6d", 0.0, 0.0, value, 0.0, 0.0, 0.0)
    if type_name in ("sensor_msgs/msg/Temperature", "sensor_msgs/msg/FluidPressure"):
        return header_bytes(stamp_ns, frame_id) + struct.pack("<2d", value, 0.0)
    raise ValueError(f"{type_name} is not a one-float contract type")


def float64(value: float) -> bytes:
    """CDR of std_msgs/msg/Float64."""
    return _ENCAPS + _F64.pack(value)


def wrench_stamped(stamp_ns: int, force_z: float, frame_id: str = "") -> bytes:
    """CDR of geometry_msgs/msg/WrenchStamped with only force.z set."""
    return encode_value("geometry_msgs/msg/WrenchStamped", force_z, stamp_ns, frame_id)


def temperature(stamp_ns: int, celsius: float, frame_id: str = "") -> bytes:
    """CDR of sensor_msgs/msg/Temperature (variance 0)."""
    return encode_value("sensor_msgs/msg/Temperature", celsius, stamp_ns, frame_id)


def fluid_pressure(stamp_ns: int, pascal: float, frame_id: str = "") -> bytes:
    """CDR of sensor_msgs/msg/FluidPressure (variance 0)."""
    return encode_value("sensor_msgs/msg/FluidPressure", pascal, stamp_ns, frame_id)


# Bytes between the 8-aligned end of the header and the one float of each stamped contract type.
STAMPED_VALUE_SKIP = {"geometry_msgs/msg/WrenchStamped": 16,  # force.x, force.y before force.z
                      "sensor_msgs/msg/Temperature": 0, "sensor_msgs/msg/FluidPressure": 0}


def decode_value(type_name: str, data: bytes) -> tuple[float, int | None] | None:
    """(value, header.stamp in ns or None) from the CDR of a one-float contract message.

    None when the type is not one of them or the bytes are not little-endian CDR of the expected
    size: the caller then decodes with rclpy (which reports real damage).
    """
    try:
        if len(data) < 12 or data[0] != 0 or data[1] != 1:
            return None
        if type_name == "std_msgs/msg/Float64":
            return _F64.unpack_from(data, 4)[0], None
        skip = STAMPED_VALUE_SKIP.get(type_name)
        if skip is None:
            return None
        sec, nsec, n = _STAMP.unpack_from(data, 4)
        pos = 16 + n
        pos += -(pos - _OFF) % 8
        return _F64.unpack_from(data, pos + skip)[0], sec * 1_000_000_000 + nsec
    except struct.error:
        return None
