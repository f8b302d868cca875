"""What ``tire-start monitor`` draws: the fields it shows, the sparklines and their scale, a frame
as plain text or as rich renderables. No ROS here; :mod:`tire_start_ros.cli.monitor` subscribes and
keeps the state these functions read.
"""

from __future__ import annotations

import math
from typing import Any

SPARK = "▁▂▃▄▅▆▇█"
SPARK_WIDTH = 60
SPARK_PERIOD_S = 0.05  # one sparkline column per 50 ms
# Below this span a sparkline is drawn flat instead of stretched to full height (a drift of 1e-11 m
# would otherwise fill it). Assumption: 1 µm, finer than a suspension travel sensor resolves and far
# above the model's rounding noise at rest.
SPARK_RESOLUTION = {"x1": 1e-6, "x2": 1e-6}
SPARK_UNIT = {"x1": "m", "x2": "m"}

FIELDS = (  # (key, topic, label, unit)
    ("x1", "suspension/x1", "x1 wheel", "m"),
    ("x2", "suspension/x2", "x2 body", "m"),
    ("tire_force", "suspension/tire_wrench", "tire force", "N"),
    ("strut_force", "suspension/strut_wrench", "strut force", "N"),
    ("tire_temperature", "tire/temperature", "tire temperature", "degC"),
    ("tire_pressure", "tire/pressure", "tire pressure (gauge)", "Pa"),
    ("c1", "tire/stiffness", "c1 tire stiffness", "N/m"),
    ("k1", "tire/damping", "k1 tire damping", "N*s/m"),
)
RATE_TOPICS = ("wheel/force", "ambient/temperature", "suspension/x1", "tire/temperature")


def sparkline(values: list[float], resolution: float = 0.0) -> str:
    """One block per value, scaled to the values' range; a span below ``resolution`` is drawn flat."""
    if not values:
        return ""
    lo, hi = min(values), max(values)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "?" * len(values)
    span = hi - lo
    if span <= 0 or span < resolution:
        return SPARK[0] * len(values)
    return "".join(SPARK[min(len(SPARK) - 1, int((v - lo) / span * len(SPARK)))] for v in values)


def spark_scale(values: list[float], resolution: float = 0.0) -> dict[str, Any] | None:
    """The range a sparkline is drawn over (None without values or with a non-finite one)."""
    if not values or not all(math.isfinite(v) for v in values):
        return None
    lo, hi = min(values), max(values)
    return {"min": lo, "max": hi, "span": hi - lo, "resolution": resolution,
            "flat": hi - lo <= 0 or hi - lo < resolution}


def scale_text(scale: dict[str, Any] | None, unit: str) -> str:
    if scale is None:
        return "(no data)"
    if scale["flat"]:
        mid = (scale["min"] + scale["max"]) / 2
        return (f"flat at {mid:.6g} {unit} (span {scale['span']:.2g} {unit} < resolution "
                f"{scale['resolution']:g} {unit})")
    return f"{scale['min']:.6g} .. {scale['max']:.6g} {unit}, span {scale['span']:.3g} {unit}"


def plain_frame(state: Any) -> str:
    """One frame as text (``state``: a :class:`~tire_start_ros.cli.monitor.MonitorState`)."""
    lines = [f"tire-start monitor: {state.namespace or 'root namespace'}, {state.elapsed():.1f} s"]
    lines += state.problem_lines()
    for key, topic, label, unit in FIELDS:
        lines.append(f"{label:24s} {key:18s} {state.value_text(key, topic, unit)}")
    rates = state.rates()
    for t in RATE_TOPICS:
        lines.append(f"rate {state.topics[t]:36s} {rates[t]:8.1f} Hz")
    for k, scale in state.scales().items():
        lines.append(f"{k} {sparkline(list(state.spark[k]), SPARK_RESOLUTION[k])} "
                     f"{scale_text(scale, SPARK_UNIT[k])}")
    lines += state.diagnostics_lines()
    return "\n".join(lines)


def rich_frame(state: Any) -> Any:
    """One frame as rich renderables (``state``: a ``MonitorState``)."""
    from rich.console import Group
    from rich.panel import Panel
    from rich.table import Table
    from rich.text import Text

    parts: list[Any] = [Text(line, style="bold red") for line in state.problem_lines()]
    table = Table(title=f"suspension_node {state.namespace}".rstrip(), expand=False)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for key, topic, label, unit in FIELDS:
        text = state.value_text(key, topic, unit)
        table.add_row(label, Text(text, style="dim" if key not in state.values else ""))
    rates = Table(title="rates (Hz)")
    rates.add_column("topic")
    rates.add_column("Hz", justify="right")
    r = state.rates()
    for t in RATE_TOPICS:
        rates.add_row(state.topics[t], f"{r.get(t, 0.0):.1f}")
    spark = Text()
    for k, scale in state.scales().items():
        spark.append(f"{k} ", style="bold")
        spark.append(sparkline(list(state.spark[k]), SPARK_RESOLUTION[k]), style="cyan")
        spark.append(f"  {scale_text(scale, SPARK_UNIT[k])}\n")
    worst = max((lv for lv, _, _ in state.statuses.values()), default=None)
    style = "red" if worst is None or worst >= 2 else "yellow" if worst == 1 else "green"
    warn = Text("\n".join(state.diagnostics_lines()), style=style)
    parts += [table, rates, Panel(spark, title=f"x1, x2 (last {SPARK_WIDTH * SPARK_PERIOD_S:g} s)"),
              Panel(warn, title="diagnostics"), Text("q or Ctrl-C to quit", style="dim")]
    return Group(*parts)
