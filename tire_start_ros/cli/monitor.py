"""``tire-start monitor``: a live terminal view of a running suspension_node (rich).

Shows the current x1, x2, tire and strut forces, tire temperature, gauge pressure, c1 and k1,
the message rates, a sparkline of x1 and x2 with its scale, and the statuses of the node's
/diagnostics (only nodes in ``--namespace``: four corners share /diagnostics). Says plainly which
topics nothing was received on, and for how long. Exits on ``q`` (when stdin is a terminal) or
Ctrl-C, or after ``--duration`` seconds. When stdout is not a terminal it prints one plain-text
frame on exit (``--json``: one JSON document instead).

Subscriptions use best-effort QoS, which matches reliable and best-effort publishers alike.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import time
from collections import deque
from typing import Any

from tire_start_ros.cli.common import UserError, print_json, require_ros
from tire_start_ros.cli.monitor_view import (
    FIELDS,
    RATE_TOPICS,
    SPARK_PERIOD_S,
    SPARK_RESOLUTION,
    SPARK_UNIT,
    SPARK_WIDTH,
    plain_frame,
    rich_frame,
    spark_scale,
    sparkline,
)

WINDOW_S = 2.0  # message rates over the last WINDOW_S seconds
STALE_S = 1.0  # a value older than this is shown with its age
MONITOR_DEPTH = 1000  # keep-last depth of its best-effort subscriptions: 1 s at 1 kHz, 5 s at 200 Hz
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
NODE_NAME = "suspension_node"
INPUT_NAMES = ("wheel/force", "ambient/temperature")  # monitored topics the node subscribes to
GRAPH_LOOK_S = (0.5, 5.0)  # how often to look the node's (remapped) topic names up: until found, then

DIAGNOSTICS = "/diagnostics"


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "monitor", help="live terminal view of a running suspension_node",
        description="Subscribe to suspension_node's outputs and /diagnostics and show them live. "
        "Quit with q or Ctrl-C.")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="exit after S seconds (default: run until q or Ctrl-C)")
    parser.add_argument("--namespace", default="", metavar="NS",
                        help="namespace the node runs in, e.g. /front_left (default: none); "
                        "/diagnostics is shown for nodes in this namespace only")
    parser.add_argument("--json", action="store_true",
                        help="on exit, print the last values as one JSON document")
    parser.set_defaults(func=run)


def normalize_namespace(ns: str) -> str:
    """``front_left``, ``/front_left/`` → ``/front_left``; the root namespace → ``""``."""
    inner = ns.strip().strip("/")
    return "/" + inner if inner else ""


def topic_name(ns: str, name: str) -> str:
    """A relative topic name resolved in the namespace, as the node resolves it."""
    if name.startswith("/"):
        return name
    return normalize_namespace(ns) + "/" + name


def remapped_topics(topics: dict[str, str], node_topics: list[str]) -> dict[str, str]:
    """Where the running node's topics actually are: ``{relative: name}`` for each monitored topic
    the node does not use under its default name but under exactly one remapped name ending in the
    relative one (a corner's ``ambient/temperature`` remapped to ``/ambient/temperature``)."""
    out = {}
    for rel, current in topics.items():
        if current in node_topics or rel.startswith("/"):
            continue
        candidates = [n for n in node_topics if n.endswith("/" + rel)]
        if len(candidates) == 1:
            out[rel] = candidates[0]
    return out


def remapped_by_type(wanted: dict[str, str], node_topics: list[tuple[str, list[str]]],
                     taken: set[str]) -> dict[str, str]:
    """``{relative: name}`` for the monitored topics ``wanted`` (relative → type) that no name
    matched, where the node has exactly one topic of that type not ``taken`` by another: a force
    remapped to any name (``-r wheel/force:=/my/force``; found from outside, the monitor said it was
    never received while the node's /diagnostics showed it live). Ambiguous types (the Float64s,
    the two wrenches) are left alone."""
    out = {}
    for rel, type_name in wanted.items():
        candidates = [n for n, types in node_topics if type_name in types and n not in taken]
        if len(candidates) == 1:
            out[rel] = candidates[0]
    return out


def _node_of(status: Any) -> str:
    """The fully qualified node name of a diagnostic status (hardware_id, else the name's prefix)."""
    hw = str(status.hardware_id)
    if not hw:
        hw = str(status.name).split(":", 1)[0]
    return hw if hw.startswith("/") else "/" + hw


def _namespace_of(node: str) -> str:
    return node.rsplit("/", 1)[0]


class MonitorState:
    """What the monitor knows: last values, arrivals (rates, counts, ages), sparklines, diagnostics."""

    def __init__(self, namespace: str = "") -> None:
        self.namespace = normalize_namespace(namespace)
        self.started = time.monotonic()
        self.values: dict[str, float] = {}
        relative = (*RATE_TOPICS, *(f[1] for f in FIELDS))
        self.topics = {t: topic_name(self.namespace, t) for t in dict.fromkeys(relative)}
        self.topics[DIAGNOSTICS] = DIAGNOSTICS
        self.arrivals: dict[str, deque] = {t: deque() for t in self.topics}
        self.counts: dict[str, int] = dict.fromkeys(self.topics, 0)
        self.last_rx: dict[str, float | None] = dict.fromkeys(self.topics, None)
        self.spark: dict[str, deque] = {"x1": deque(maxlen=SPARK_WIDTH), "x2": deque(maxlen=SPARK_WIDTH)}
        self._spark_t = 0.0
        self.statuses: dict[str, tuple[int, str, str]] = {}  # name -> (level, message, node)
        self.other_nodes: set[str] = set()  # /diagnostics senders outside the namespace
        self.diag_time: float | None = None
        self.undecodable: dict[str, int] = {}  # topic -> messages that could not be deserialised
        self.undecodable_reason: dict[str, str] = {}

    def arrived(self, topic: str) -> None:
        q = self.arrivals[topic]
        now = time.monotonic()
        q.append(now)
        self.counts[topic] += 1
        self.last_rx[topic] = now
        while q and now - q[0] > WINDOW_S:
            q.popleft()

    def bad_message(self, topic: str, reason: str) -> None:
        """A message on ``topic`` that did not deserialise: counted and shown, never fatal."""
        self.undecodable[topic] = self.undecodable.get(topic, 0) + 1
        self.undecodable_reason[topic] = reason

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

    def elapsed(self) -> float:
        return time.monotonic() - self.started

    def age(self, topic: str) -> float | None:
        last = self.last_rx[topic]
        return None if last is None else time.monotonic() - last

    def rates(self) -> dict[str, float]:
        now = time.monotonic()
        out = {}
        for t, q in self.arrivals.items():
            while q and now - q[0] > WINDOW_S:
                q.popleft()
            out[t] = len(q) / WINDOW_S
        return out

    def diagnostics(self, msg: Any) -> None:
        """Keep the statuses of nodes in the monitored namespace; note the other senders."""
        self.arrived(DIAGNOSTICS)
        for s in msg.status:
            node = _node_of(s)
            if _namespace_of(node) != self.namespace:
                self.other_nodes.add(node)
                continue
            self.diag_time = time.monotonic()
            self.statuses[str(s.name)] = (s.level[0] if isinstance(s.level, bytes) else int(s.level),
                                          str(s.message), node)

    @property
    def warnings(self) -> list[str]:
        return [f"{name}: {msg}" for name, (level, msg, _) in sorted(self.statuses.items()) if level >= 1]

    def never_received(self) -> list[str]:
        """Fully qualified names of the topics nothing has arrived on."""
        return [self.topics[t] for t, n in self.counts.items() if n == 0]

    def problem_lines(self) -> list[str]:
        """What was not received and what could not be decoded, said plainly (empty when every
        topic delivered something decodable)."""
        bad = [f"{n} undecodable message(s) on {self.topics[t]} (last: {self.undecodable_reason[t]})"
               for t, n in sorted(self.undecodable.items())]
        return self.silence_lines() + bad

    def silence_lines(self) -> list[str]:
        """What was not received, said plainly (empty when every topic delivered something)."""
        missing = self.never_received()
        if not missing:
            return []
        elapsed = self.elapsed()
        if len(missing) == len(self.topics):
            where = f"namespace {self.namespace}" if self.namespace else "the root namespace"
            domain = os.environ.get("ROS_DOMAIN_ID", "0")
            return [f"NOTHING RECEIVED in {elapsed:.1f} s on any of the {len(missing)} topics "
                    f"({', '.join(missing)}): is suspension_node running in {where}, "
                    f"ROS_DOMAIN_ID {domain}?"]
        return [f"nothing received in {elapsed:.1f} s on: {', '.join(missing)}"]

    def diagnostics_lines(self) -> list[str]:
        if self.statuses:
            return [f"{LEVELS.get(level, level)!s:5s} {name}: {msg}"
                    for name, (level, msg, _) in sorted(self.statuses.items())]
        where = self.namespace or "the root namespace"
        if self.other_nodes:
            return [f"diagnostics: none from nodes in {where} in {self.elapsed():.1f} s "
                    f"(received from {', '.join(sorted(self.other_nodes))}; --namespace?)"]
        return [f"diagnostics: nothing received on {DIAGNOSTICS} in {self.elapsed():.1f} s"]

    def value_text(self, key: str, topic: str, unit: str) -> str:
        v = self.values.get(key)
        if v is None:
            return "not received"
        age = self.age(topic)
        stale = f" (last {age:.1f} s ago)" if age is not None and age > STALE_S else ""
        return f"{v:.6g} {unit}{stale}"

    def scales(self) -> dict[str, dict[str, Any] | None]:
        return {k: spark_scale(list(v), SPARK_RESOLUTION[k]) for k, v in self.spark.items()}

    def snapshot(self) -> dict[str, Any]:
        scales = self.scales()
        return {"namespace": self.namespace, "elapsed_s": self.elapsed(), "values": dict(self.values),
                "rates_hz": self.rates(), "received": dict(self.counts), "topics": dict(self.topics),
                "never_received": self.never_received(),
                "undecodable": {self.topics[t]: n for t, n in self.undecodable.items()},
                "sparkline": {k: sparkline(list(v), SPARK_RESOLUTION[k]) for k, v in self.spark.items()},
                "sparkline_scale": {k: None if s is None else {**s, "unit": SPARK_UNIT[k]}
                                    for k, s in scales.items()},
                "diagnostics": [{"name": n, "level": LEVELS.get(lv, str(lv)), "message": m, "node": node}
                                for n, (lv, m, node) in sorted(self.statuses.items())],
                "diagnostics_from_other_namespaces": sorted(self.other_nodes),
                "warnings": self.warnings}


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


class _StopRequest:
    """SIGINT and SIGTERM as a flag while the monitor runs; the previous handlers come back after."""

    def __init__(self) -> None:
        self.requested = False
        self.saved = {sig: signal.signal(sig, self._handle) for sig in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum: int, frame: Any) -> None:
        self.requested = True

    def restore(self) -> None:
        for sig, handler in self.saved.items():
            signal.signal(sig, handler)


def run(args: Any) -> int:
    require_ros()  # a plain install (no [ros] extra): one line naming what to install
    try:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from rclpy.serialization import deserialize_message
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import FluidPressure, Temperature
        from std_msgs.msg import Float64
    except ImportError as exc:
        raise UserError(f"monitor needs ROS 2 (rclpy): {exc}") from None

    if args.duration is not None and not args.duration > 0:
        raise UserError("--duration must be positive")
    ns = normalize_namespace(args.namespace)
    if any(not part.isidentifier() for part in ns.split("/")[1:]):
        raise UserError(f"--namespace {args.namespace!r}: not a ROS namespace (e.g. /front_left)")
    state = MonitorState(ns)
    # Ctrl-C and SIGTERM set a flag the loop looks at (spin_once returns every 50 ms): a
    # KeyboardInterrupt raised inside a callback or inside rclpy's executor could leave work it
    # tracks unfinished, and executor.shutdown() then waits for it forever (seen under load).
    stop = _StopRequest()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"tire_start_monitor_{os.getpid()}")
    # best effort (matches either output reliability and never slows the node), but a deep keep-last
    # queue: with the sensor-data depth of 5 a starved monitor lost 45 % of a 200 Hz stream in one
    # 25 ms stall, and its counts and rates read low (seen under load)
    qos = QoSProfile(depth=MONITOR_DEPTH, reliability=qos_profile_sensor_data.reliability,
                     durability=qos_profile_sensor_data.durability, history=qos_profile_sensor_data.history)
    extract = {Float64: lambda m: m.data, WrenchStamped: lambda m: m.wrench.force.z,
               Temperature: lambda m: m.temperature, FluidPressure: lambda m: m.fluid_pressure}
    types = {"suspension/x1": Float64, "suspension/x2": Float64, "suspension/tire_wrench": WrenchStamped,
             "suspension/strut_wrench": WrenchStamped, "tire/temperature": Temperature,
             "tire/pressure": FluidPressure, "tire/stiffness": Float64, "tire/damping": Float64}
    def decoded(topic: str, cls: Any, use: Any) -> Any:
        """A raw-subscription callback: deserialise here, so that a message rclpy cannot convert
        (seen under load with best-effort readers) is counted instead of raising out of spin_once."""
        def callback(data: bytes) -> None:
            try:
                msg = deserialize_message(data, cls)
            except Exception as exc:  # noqa: BLE001 - any decoding failure is the message's
                state.bad_message(topic, f"{type(exc).__name__}: {exc}"[:160])
                return
            use(msg)
        return callback

    callbacks: dict[str, tuple[Any, Any]] = {
        topic: (types[topic], lambda m, k=key, t=topic, g=extract[types[topic]]: state.value(k, t, g(m)))
        for key, topic, _, _ in FIELDS}
    def type_name(cls: Any) -> str:
        return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"

    callbacks["wheel/force"] = (WrenchStamped, lambda m: state.arrived("wheel/force"))
    callbacks["ambient/temperature"] = (Temperature, lambda m: state.arrived("ambient/temperature"))

    def subscribe(topic: str, name: str) -> Any:
        cls, use = callbacks[topic]
        return node.create_subscription(cls, name, decoded(topic, cls, use), qos, raw=True)

    subs = {t: subscribe(t, state.topics[t]) for t in callbacks}
    node.create_subscription(DiagnosticArray, DIAGNOSTICS,
                             decoded(DIAGNOSTICS, DiagnosticArray, state.diagnostics), 10, raw=True)

    retired: list[Any] = []

    def follow_remaps() -> bool:
        """Subscribe where the node really has its topics (remaps); True once the node was found."""
        try:
            node_subs = node.get_subscriber_names_and_types_by_node(NODE_NAME, ns or "/")
            node_pubs = node.get_publisher_names_and_types_by_node(NODE_NAME, ns or "/")
        except RuntimeError:  # NodeNameNonExistentError: the node is not (yet) in the graph
            return False
        names = [n for n, _ in (*node_subs, *node_pubs)]
        moved = remapped_topics({t: state.topics[t] for t in subs}, names)
        current = {t: moved.get(t, state.topics[t]) for t in subs}
        unmatched = {t for t in subs if current[t] not in names}
        taken = set(current.values())
        for kind in (node_subs, node_pubs):  # inputs among the node's subscriptions, outputs its publishers
            wanted = {t: type_name(callbacks[t][0]) for t in unmatched
                      if (t in INPUT_NAMES) == (kind is node_subs)}
            moved.update(remapped_by_type(wanted, kind, taken))
        for rel, name in moved.items():
            # The old subscription is kept, not destroyed: the executor may hold it in its ready
            # list, and taking from a destroyed handle raises inside spin_once (seen under load).
            # Nothing publishes under the old name, so it costs nothing.
            retired.append(subs[rel])
            state.topics[rel] = name
            subs[rel] = subscribe(rel, name)
        return True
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
        found, last_look = False, 0.0
        while (end is None or time.monotonic() < end) and not stop.requested:
            if time.monotonic() - last_look > GRAPH_LOOK_S[found]:
                last_look = time.monotonic()
                found = follow_remaps()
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
        stop.restore()
        if live is not None:
            live.stop()
        keys.restore()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    if args.json:
        print_json(state.snapshot())
    elif not tty:
        print(plain_frame(state))
    return 0
