"""How one model sample maps onto the contract's output topics (§2): shared by node and replay."""

from __future__ import annotations

import struct

from tire_start_ros.bags import cdr
from tire_start_ros.bags.topics import OUTPUT_TOPICS
from tire_start_ros.model.realtime import SampleOutput

# The output topics with one value per sample, in the order they are published.
SAMPLE_TOPICS: tuple[str, ...] = tuple(t for t in OUTPUT_TOPICS if t != "diagnostics")


def output_values(out: SampleOutput) -> dict[str, float]:
    """topic -> the float it carries for this sample."""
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


def output_cdr(out: SampleOutput, frame_id: str = "") -> list[tuple[str, bytes]]:
    """(fully qualified topic, CDR bytes) for every output; headers carry the sample stamp.

    The same bytes as :func:`tire_start_ros.bags.cdr.encode_value`, with the header built once
    per sample (this runs for every sample of a replay).
    """
    head = cdr.header_bytes(out.stamp_ns, frame_id)
    return [
        ("/suspension/x1", cdr.float64(out.x1)),
        ("/suspension/x2", cdr.float64(out.x2)),
        ("/suspension/tire_wrench", head + _WRENCH.pack(0.0, 0.0, out.tire_force, 0.0, 0.0, 0.0)),
        ("/suspension/strut_wrench", head + _WRENCH.pack(0.0, 0.0, out.strut_force, 0.0, 0.0, 0.0)),
        ("/tire/temperature", head + _TWO.pack(out.tire_temperature_c, 0.0)),
        ("/tire/pressure", head + _TWO.pack(out.tire_pressure_pa, 0.0)),
        ("/tire/stiffness", cdr.float64(out.tire_stiffness)),
        ("/tire/damping", cdr.float64(out.tire_damping)),
    ]
