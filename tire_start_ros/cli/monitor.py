"""``tire-start monitor``: a live terminal view of a running suspension_node (rich).

Shows the current x1, x2, tire and strut forces, tire temperature, gauge pressure, c1 and k1,
the message rates, a sparkline of x1 and x2, and the WARN/ERROR lines of /diagnostics. Exits on
``q`` (when stdin is a terminal) or Ctrl-C, or after ``--duration`` seconds. When stdout is not a
terminal it prints one plain-text frame on exit (``--json``: one JSON document instead).

Subscriptions use best-effort QoS, which matches reliable and best-effort publishers alike.
"""

from __future__ import annotations

import math
import os
import select
import sys
import time
from collections import deque
from typing import Any

from tire_start_ros.cli.common import UserError, print_json

SPARK = "▁▂▃▄▅▆▇█"
WINDOW_S = 2.0  # message rates over the last WINDOW_S seconds
SPARK_WIDTH = 60
SPARK_PERIOD_S = 0.05  # one sparkline column per 50 ms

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


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "monitor", help="live terminal view of a running suspension_node",
        description="Subscribe to suspension_node's outputs and /diagnostics and show them live. "
        "Quit with q or Ctrl-C.")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="exit after S seconds (default: run until q or Ctrl-C)")
    parser.add_argument("--namespace", default="", metavar="NS",
                        help="namespace the node runs in (default: none)")
    parser.add_argument("--json", action="store_true",
                        help="on exit, print the last values as one JSON document")
    parser.set_defaults(func=run)


def sparkline(values: list[float]) -> str:
    if not values:
        return ""
    lo, hi = min(values), max(values)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "?" * len(values)
    span = hi - lo
    if span <= 0:
        return SPARK[0] * len(values)
    return "".join(SPARK[min(len(SPARK) - 1, int((v - lo) / span * len(SPARK)))] for v in values)


class MonitorState:
    """What the monitor knows: last values, arrival times (rates), sparkline history, diagnostics."""

    def __init__(self) -> None:
        self.values: dict[str, float] = {}
        self.arrivals: dict[str, deque] = {t: deque() for t in {*RATE_TOPICS, *(f[1] for f in FIELDS)}}
        self.spark: dict[str, deque] = {"x1": deque(maxlen=SPARK_WIDTH), "x2": deque(maxlen=SPARK_WIDTH)}
        self._spark_t = 0.0
        self.warnings: list[str] = []
        self.diag_time: float | None = None

    def arrived(self, topic: str) -> None:
        q = self.arrivals[topic]
        now = time.monotonic()
        q.append(now)
        while q and now - q[0] > WINDOW_S:
            q.popleft()

    def value(self, key: str, topic: str, value: float) -> None:
        self.values[key] = value
        self.arrived(topic)

    def tick(self) -> None:
        """One sparkline column per SPARK_PERIOD_S of wall time (the latest x1, x2)."""
        now = time.monotonic()
        if now - self._spark_t >= SPARK_PERIOD_S and "x1" in self.values:
            self._spark_t = now
            for k in ("x1", "x2"):
                if k in self.values:
                    self.spark[k].append(self.values[k])

    def rates(self) -> dict[str, float]:
        now = time.monotonic()
        out = {}
        for t, q in self.arrivals.items():
            while q and now - q[0] > WINDOW_S:
                q.popleft()
            out[t] = len(q) / WINDOW_S
        return out

    def diagnostics(self, msg: Any) -> None:
        self.diag_time = time.monotonic()
        self.warnings = [f"{s.name}: {s.message}" for s in msg.status if s.level[0] >= 1]

    def snapshot(self) -> dict[str, Any]:
        return {"values": dict(self.values), "rates_hz": self.rates(),
                "sparkline": {k: sparkline(list(v)) for k, v in self.spark.items()},
                "warnings": list(self.warnings)}


def plain_frame(state: MonitorState) -> str:
    lines = ["tire-start monitor"]
    for key, _, label, unit in FIELDS:
        v = state.values.get(key)
        lines.append(f"{label:24s} {key:18s} {'-' if v is None else f'{v:.6g}'} {unit}")
    for t, r in sorted(state.rates().items()):
        if t in RATE_TOPICS:
            lines.append(f"rate {t:30s} {r:8.1f} Hz")
    for k, v in state.spark.items():
        lines.append(f"{k} {sparkline(list(v))}")
    lines += [f"WARN {w}" for w in state.warnings] or ["diagnostics: no warnings"
                                                       if state.diag_time else "diagnostics: none yet"]
    return "\n".join(lines)


def rich_frame(state: MonitorState) -> Any:
    from rich.console import Group
    from rich.panel import Panel
    from rich.table import Table
    from rich.text import Text

    table = Table(title="suspension_node", expand=False)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for key, _, label, unit in FIELDS:
        v = state.values.get(key)
        table.add_row(label, "-" if v is None else f"{v:.6g}", unit)
    rates = Table(title="rates (Hz)")
    rates.add_column("topic")
    rates.add_column("Hz", justify="right")
    r = state.rates()
    for t in RATE_TOPICS:
        rates.add_row(t, f"{r.get(t, 0.0):.1f}")
    spark = Text()
    for k, v in state.spark.items():
        spark.append(f"{k} ", style="bold")
        spark.append(sparkline(list(v)) + "\n", style="cyan")
    warn = Text("\n".join(state.warnings) or ("no warnings" if state.diag_time else "no /diagnostics yet"),
                style="yellow" if state.warnings else "green")
    return Group(table, rates, Panel(spark, title="x1, x2 (last 3 s)"), Panel(warn, title="diagnostics"),
                 Text("q or Ctrl-C to quit", style="dim"))


class _Keys:
    """stdin in cbreak mode while the monitor runs (only when it is a terminal)."""

    def __init__(self) -> None:
        self.fd = None
        self.saved = None
        if sys.stdin.isatty():
            import termios
            import tty

            self.fd = sys.stdin.fileno()
            self.saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)

    def quit_pressed(self) -> bool:
        if self.fd is None:
            return False
        ready, _, _ = select.select([self.fd], [], [], 0)
        return bool(ready) and os.read(self.fd, 32).lower().find(b"q") >= 0

    def restore(self) -> None:
        if self.fd is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)


def _topic(ns: str, name: str) -> str:
    if name.startswith("/") or not ns:
        return name
    return "/" + ns.strip("/") + "/" + name


def run(args: Any) -> int:
    try:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import FluidPressure, Temperature
        from std_msgs.msg import Float64
    except ImportError as exc:
        raise UserError(f"monitor needs ROS 2 (rclpy): {exc}") from None

    if args.duration is not None and not args.duration > 0:
        raise UserError("--duration must be positive")
    state = MonitorState()
    # Ctrl-C stays a KeyboardInterrupt in this loop (spin_once returns every 50 ms)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"tire_start_monitor_{os.getpid()}")
    qos = qos_profile_sensor_data
    ns = args.namespace
    extract = {Float64: lambda m: m.data, WrenchStamped: lambda m: m.wrench.force.z,
               Temperature: lambda m: m.temperature, FluidPressure: lambda m: m.fluid_pressure}
    types = {"suspension/x1": Float64, "suspension/x2": Float64, "suspension/tire_wrench": WrenchStamped,
             "suspension/strut_wrench": WrenchStamped, "tire/temperature": Temperature,
             "tire/pressure": FluidPressure, "tire/stiffness": Float64, "tire/damping": Float64}
    for key, topic, _, _ in FIELDS:
        get = extract[types[topic]]
        node.create_subscription(types[topic], _topic(ns, topic),
                                 lambda m, k=key, t=topic, g=get: state.value(k, t, g(m)), qos)
    node.create_subscription(WrenchStamped, _topic(ns, "wheel/force"),
                             lambda m: state.arrived("wheel/force"), qos)
    node.create_subscription(Temperature, _topic(ns, "ambient/temperature"),
                             lambda m: state.arrived("ambient/temperature"), qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", state.diagnostics, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    tty = sys.stdout.isatty()
    keys = _Keys()
    live = None
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        if tty and not args.json:
            from rich.live import Live

            live = Live(rich_frame(state), refresh_per_second=8, screen=False)
            live.start()
        last_draw = 0.0
        while end is None or time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
            state.tick()
            if keys.quit_pressed():
                break
            if live is not None and time.monotonic() - last_draw > 0.125:
                live.update(rich_frame(state))
                last_draw = time.monotonic()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if live is not None:
            live.stop()
        keys.restore()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    if args.json:
        print_json(state.snapshot())
    elif not tty:
        print(plain_frame(state))
    return 0
