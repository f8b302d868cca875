"""/diagnostics of suspension_node: DiagnosticArray messages built directly (diagnostic_updater has
no PyPI wheel). Four statuses, named ``<fully qualified node name>: <part>`` with hardware_id = the
fully qualified node name (``/front_left/suspension_node``), as diagnostic_updater does:

- ``<node>: inputs``: message rate of every input (Hz over the last period), stale inputs (no
  ambient temperature yet, wheel force never seen or silent longer than ``stale_timeout``);
- ``<node>: samples``: samples accepted and published, every rejection counter of the model and
  the last problem; WARN while rejections are increasing;
- ``<node>: timing``: real-time lag (node clock minus sample stamp, last and max over the period),
  processing time per sample, recording backlog;
- ``<node>: tire``: the warm-up state: warmup on/off, ambient and tire temperature, gauge pressure,
  the current c1 and k1.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.10g}"
    return str(value)


def status(name: str, hardware_id: str, level: bytes, message: str,
           values: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> DiagnosticStatus:
    items = values.items() if isinstance(values, Mapping) else values
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=str(k), value=_fmt(v)) for k, v in items])


def array(stamp: Any, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    msg = DiagnosticArray(status=statuses)
    msg.header.stamp = stamp
    return msg


def worst(levels: Iterable[bytes]) -> bytes:
    return max(levels, key=lambda b: b[0] if isinstance(b, bytes) else int(b), default=OK)
