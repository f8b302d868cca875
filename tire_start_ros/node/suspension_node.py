"""``suspension_node``: the quarter car with a warming tire as a real-time ROS 2 node (issue 4).

A thin adapter: every wheel-force sample goes to :class:`RealtimeSuspension.on_force` with its
``header.stamp`` (the node clock, which follows ``/clock`` with ``use_sim_time``, when the stamp is
zero); ambient temperature, speed, road height and actuator force are handed to the model as they
arrive and are held until the next force sample. The model's output for each accepted sample is
published on the contract's topics: x1, x2, the wrenches and ``suspension/state`` every
``output_decimation``-th sample, the tire state at ``tire_state_rate`` Hz of stamp time, both by
:class:`~tire_start_ros.runtime.outputs.OutputSchedule`, as in the replay. Bad input is the
model's policy (see :mod:`tire_start_ros.runtime.realtime`): counted, logged with throttling,
reported in ``/diagnostics``; the node never stops on it.

The per-sample path is kept short (issue 15): raw subscriptions (the few input fields read from
the CDR bytes by :mod:`.fastpath`, the same bytes recorded), outputs packed once per sample and
handed to the publishers' ``publish_raw``, rclpy's C++ EventsExecutor, and the cyclic garbage
collector on a clock (:class:`ScheduledCollector`) instead of inside a callback.

    ros2 run tire_start_ros suspension_node --ros-args --params-file adverse.yaml
    python -m tire_start_ros.node.suspension_node --ros-args -p warmup:=false
"""

from __future__ import annotations

import functools
import gc
import re
import signal
import sys
import time
import traceback
from typing import Any

import rclpy
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
    ParameterNotDeclaredException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Temperature
from std_msgs.msg import Float64

from tire_start_ros.bags.topics import INPUT_TOPICS, OUTPUT_TOPICS
from tire_start_ros.config.params_file import NODE_NAME, params_files_not_applied
from tire_start_ros.config.settings import Settings
from tire_start_ros.core.errors import ParameterError
from tire_start_ros.node import diagnostics as diag
from tire_start_ros.node.diagnostics import PROBLEMS, NodeStatistics
from tire_start_ros.node.fastpath import SamplePacker, float64_value, temperature_value, wrench_force_z
from tire_start_ros.node.messages import message_class
from tire_start_ros.node.parameters import coerce_parameters, declare_all, refusal_reason, settings_for
from tire_start_ros.node.qos import input_qos, output_qos
from tire_start_ros.runtime.outputs import OUTPUTS, OutputSchedule, sample_cdr, tire_cdr
from tire_start_ros.runtime.realtime import RealtimeSuspension

INPUTS = ("wheel/force", "ambient/temperature", "vehicle/speed", "road/height", "suspension/actuator_force")
INPUT_TYPES = {"wheel/force": WrenchStamped, "ambient/temperature": Temperature, "vehicle/speed": Float64,
               "road/height": Float64, "suspension/actuator_force": Float64}
LOG_THROTTLE_S = 2.0
GIL_SWITCH_INTERVAL_S = 0.0005
# How long the node waits for its executor to stop on exit (s); it then goes on exiting.
EXECUTOR_SHUTDOWN_S = 2.0
GC_PERIOD_S = 1.0  # ScheduledCollector: one pass over the young generations per second


class ScheduledCollector:
    """Python's cyclic garbage collector on a clock instead of on allocation counts (issue 15).

    CPython runs a collection whenever allocations minus deallocations pass a threshold, so it
    lands inside a callback at random, and its oldest generation scans every object the process
    made since start-up. Here automatic collection is off; every ``period_s``, between two
    samples, one pass over the young generations collects what became garbage since the last
    pass, and :func:`gc.freeze` moves the survivors out of sight of every later pass. Each pass
    then costs what one period allocated and still holds (a few thousand objects at 1 kHz), not
    the heap. The price: a cycle that becomes garbage after its objects were frozen is never
    collected; the per-sample path makes no cycles (tests/test_node_fastpath.py).
    """

    def __init__(self, period_s: float = GC_PERIOD_S) -> None:
        self.period_s = period_s
        self.passes = 0
        self.longest_s = 0.0
        gc.collect()
        gc.freeze()  # start-up objects (rclpy, numpy, the node) out of every later pass
        gc.disable()
        self._next = time.monotonic() + period_s

    def __call__(self) -> None:
        """Collect if a period has passed (called after each sample and by the idle timer)."""
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.period_s
        t0 = time.perf_counter()
        gc.collect(1)
        gc.freeze()
        self.passes += 1
        self.longest_s = max(self.longest_s, time.perf_counter() - t0)

    def close(self) -> None:
        """Back to CPython's own schedule (shutdown, tests)."""
        gc.unfreeze()
        gc.enable()


def _no_collection() -> None:
    """The collector hook of a node whose process keeps CPython's automatic collection (tests)."""


def _change_key(params: list) -> tuple[tuple[str, str], ...]:
    """What a parameter change is, to match the post-set callback's list to the validated one."""
    return tuple((p.name, repr(p.value)) for p in params)


class UndeclaredParameter(ParameterNotDeclaredException):
    """A set of a parameter the node does not have; its text is the reason `ros2 param set` prints."""

    def __init__(self, node: str, names: list[str]) -> None:
        # the node's own (fully qualified, remapped) name: found from outside, /front_left/corner_fl
        # was told "suspension_node has no parameter"
        Exception.__init__(self, f"{node} has no parameter {', '.join(map(repr, names))} "
                                 "(`ros2 param list` shows its parameters; the README lists them)")


class SuspensionNode(Node):
    """The real-time node; ``SuspensionNode(parameter_overrides=[...])`` in tests."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        # Validated once: the typed settings are what the model and the node are built from.
        self._settings: Settings = settings_for(declare_all(self), {})  # ParameterError: main() exits
        # rclpy drops a start-up value (--params-file, -p) whose name the node does not declare
        # without a word: a misspelt tire_dampning left k1 at its default. Say so (not refused: a
        # shared `/**` section may hold other nodes' parameters).
        self.ignored_parameters = sorted(name for name in getattr(self, "_parameter_overrides", {})
                                         if not self.has_parameter(name))
        if self.ignored_parameters:
            self.get_logger().warn(
                f"ignored start-up parameter(s) this node does not have: {', '.join(self.ignored_parameters)}"
                " (misspelt in --params-file or -p? `ros2 param list` shows the node's)")
        self._validated: tuple[tuple, Settings] | None = None  # on-set callback -> post-set callback
        self.model = RealtimeSuspension(*self._settings.model)
        self._schedule = OutputSchedule.for_settings(self._settings.realtime)
        self._apply_settings()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._clock_handle = self.get_clock().handle  # the same clock use_sim_time switches to /clock
        self._context_ok = self.context.handle.ok  # Context.ok() without its lock and checks
        self._problem_loggers = {c: self.get_logger().get_child(c) for c in PROBLEMS}
        self._seen = dict.fromkeys(PROBLEMS, 0)
        self.stats = NodeStatistics(INPUTS)
        self.collect_garbage: Any = _no_collection  # main() installs a ScheduledCollector
        self.last_output = None

        n = self._settings.node
        in_qos = input_qos(n.input_qos, n.input_depth)
        out_qos = output_qos(n.output_reliability, n.output_depth)
        # one publisher per output topic of the table; sample_cdr/tire_cdr name the topic of each payload
        self._pub = {o.topic: self.create_publisher(message_class(o.type_name), o.topic, out_qos)
                     for o in OUTPUTS}
        # publish_raw of the rclpy handle: Publisher.publish(bytes) without its type checks and
        # context manager (the node's publishers live as long as the executor spins it)
        self._publish_raw = {t: p.handle.publish_raw for t, p in self._pub.items()}
        self._diag_pub = self.create_publisher(diag.DiagnosticArray, "/diagnostics", 10)
        # raw=True: the callbacks get the CDR bytes, read the few fields with struct (node.fastpath)
        # and record those same bytes; rclpy builds no message object per sample.
        callbacks = {"wheel/force": self._on_force, "ambient/temperature": self._on_temperature,
                     "vehicle/speed": self._on_speed, "road/height": self._on_road_height,
                     "suspension/actuator_force": self._on_actuator_force}
        self._sub = {t: self.create_subscription(INPUT_TYPES[t], t, self._guarded(callbacks[t]), in_qos,
                                                 raw=True)
                     for t in INPUTS}
        self._topic_name = {t: s.topic_name for t, s in self._sub.items()}
        self._topic_name.update({t: p.topic_name for t, p in self._pub.items()})
        self._topic_name["diagnostics"] = self._diag_pub.topic_name

        self.recorder = None
        self._unregistered_inputs: set[str] = set()
        if n.record:
            from tire_start_ros.node.recorder import Recorder

            self.recorder = Recorder(n.record, self.get_logger())
            # inputs at their first message, with the QoS their publishers offer (what rosbag2 stores,
            # so a player offers the same; found from outside: the node's own subscription QoS was
            # stored, best effort depth 1000 for a reliable publisher)
            self._unregistered_inputs = set(INPUTS)
            self._in_qos = in_qos
            for o in OUTPUTS:
                self.recorder.add_topic(self._topic_name[o.topic], o.type_name, out_qos)
            self.recorder.add_topic(self._topic_name["diagnostics"], OUTPUT_TOPICS["diagnostics"])
            self.get_logger().info(f"recording to {n.record}")

        self._diag_period = n.diagnostics_period
        self._diag_timer = self.create_timer(self._diag_period, self._guarded(self._on_diagnostics_timer),
                                             clock=self._steady)
        self.add_pre_set_parameters_callback(self._before_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self.get_logger().info(
            f"ready: warmup={'on' if self.model.use_warmup else 'off'}, c1={self.model.base.c1:g} N/m, "
            f"k1={self.model.base.k1:g} N*s/m, inputs {n.input_qos} depth {n.input_depth}, "
            f"outputs {n.output_reliability} depth {n.output_depth}")

    # --- parameters ---------------------------------------------------------------------------

    @property
    def settings(self) -> Settings:
        """The typed settings the node runs with now."""
        return self._settings

    @property
    def executor_kind(self) -> str:
        return self._settings.node.executor

    @property
    def accepted(self) -> int:
        return self.stats.accepted

    @property
    def received(self) -> dict[str, int]:
        return self.stats.received

    def _apply_settings(self) -> None:
        realtime, node = self._settings.realtime, self._settings.node
        self.decimation = realtime.output_decimation
        self._schedule.configure(realtime.output_decimation, realtime.tire_state_rate)
        self.stale_timeout = node.stale_timeout
        self.max_lag_ns = int(node.max_lag * 1e9)
        self.frame_id = node.frame_id
        try:
            self._pack_sample = SamplePacker(node.frame_id)
        except ValueError:  # an output the packer has no layout for: the table's own encoders
            self._pack_sample = functools.partial(sample_cdr, frame_id=node.frame_id)

    def set_parameters(self, parameter_list: list) -> list:
        self._refuse_undeclared(parameter_list)
        return super().set_parameters(parameter_list)

    def set_parameters_atomically(self, parameter_list: list) -> SetParametersResult:
        self._refuse_undeclared(parameter_list)
        return super().set_parameters_atomically(parameter_list)

    def _refuse_undeclared(self, parameter_list: list) -> None:
        """Name the parameter that does not exist (rclpy's own message lists none: it exhausts a
        generator before printing it, "Invalid access to undeclared parameter(s): []")."""
        unknown = [p.name for p in parameter_list if not self.has_parameter(p.name)]
        if unknown:
            raise UndeclaredParameter(self.get_fully_qualified_name(), unknown)

    def _before_set_parameters(self, params: list) -> list:
        """Each value in its parameter's declared type (1500000 or '1.6e6' for a double)."""
        return coerce_parameters(params, self.get_logger().info)

    def _apply_descriptor(self, parameter: Any, descriptor: Any = None,
                          check_read_only: bool = True) -> SetParametersResult:
        """rclpy's type and range check, refusing with the schema's reason, which names the
        parameter (rclpy's own says "Wrong parameter type, expected 'Type.DOUBLE' got
        'Type.STRING'"). The "Wrong parameter type" prefix stays: declare_parameters looks for it."""
        result = super()._apply_descriptor(parameter, descriptor, check_read_only)
        if not result.successful and not result.reason.startswith("Trying to set a read-only"):
            reason = refusal_reason(parameter.name, parameter.value)
            if reason is not None:
                wrong_type = result.reason.startswith("Wrong parameter type")
                result.reason = f"Wrong parameter type: {reason}" if wrong_type else reason
        return result

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        """Validate: refuse impossible values with a reason naming the parameter (nothing changes
        then); keep the typed settings of an accepted change for the post-set callback."""
        self._validated = None
        try:
            settings = settings_for(self._settings.values, {p.name: p.value for p in params})
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._validated = (_change_key(params), settings)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list) -> None:
        """Apply the accepted change at run time, keeping the state (x1, x2, the tire temperature)."""
        validated, self._validated = self._validated, None
        if validated is not None and validated[0] == _change_key(params):
            settings = validated[1]
        else:  # not seen by the on-set callback (rclpy always calls it first): validate here
            settings = settings_for(self._settings.values, {p.name: p.value for p in params})
        self._settings = settings
        self.model.configure(*settings.model)
        self._apply_settings()
        names = ", ".join(p.name for p in params)
        self.get_logger().info(f"parameters changed ({names}); state kept")

    # --- inputs -------------------------------------------------------------------------------

    def _now_ns(self) -> int:
        """The node clock (ROS time: the system clock, or /clock with use_sim_time) in ns."""
        return self._clock_handle.get_now().nanoseconds  # Clock.now() without its Time object

    def _received(self, topic: str, data: bytes, now_ns: int) -> None:
        self.stats.message(topic)
        self._record_input(topic, data, now_ns)

    def _register_input(self, topic: str) -> None:
        """The recorder's channel of an input, at its first message: the publishers' offered QoS
        (the node's own subscription QoS when none is known, e.g. a publisher already gone)."""
        self._unregistered_inputs.discard(topic)
        name = self._topic_name[topic]
        try:
            offered = [p.qos_profile for p in self.get_publishers_info_by_topic(name)]
        except Exception:  # noqa: BLE001 - a graph query must never cost the recording
            offered = []
        self.recorder.add_topic(name, INPUT_TOPICS[topic], offered or self._in_qos)

    def _decode(self, topic: str, data: bytes) -> Any:
        """rclpy's own deserialisation, for bytes node.fastpath does not read (not little-endian
        XCDR1); None (logged) if even rclpy cannot read them."""
        try:
            return deserialize_message(data, INPUT_TYPES[topic])
        except Exception as exc:  # noqa: BLE001 - a malformed message must not stop the node
            self.get_logger().warning(f"{topic}: cannot deserialise a message ({exc})",
                                      throttle_duration_sec=LOG_THROTTLE_S)
            return None

    def _report(self) -> None:
        """Log each new rejection, throttled per kind (one child logger per counter)."""
        counters, seen = self.model.counters, self._seen
        for kind in PROBLEMS:
            if counters[kind] != seen[kind]:
                seen[kind] = counters[kind]
                self._problem_loggers[kind].warning(
                    f"{self.model.last_problem} (counts: {self._counter_text()})",
                    throttle_duration_sec=LOG_THROTTLE_S)

    def _counter_text(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.model.counters.items() if v)

    def _guarded(self, callback: Any) -> Any:
        """``callback`` as the executor should run it: never fatal to the node.

        An RCLError because a signal shut the context down *during* the callback ends it quietly
        (rclpy's signal handler shuts the context down from its own thread, so a callback that found
        the context ok can still fail to publish; under the EventsExecutor that was fatal: exit code
        not 0, seen once on SIGINT while overloaded). Any other exception is a bug or an input no
        check foresaw (a bad tire_size was accepted and killed the node at the next temperature,
        found from outside): logged with its traceback (throttled), counted as ``callback errors``
        on /diagnostics, and the node goes on with the next message."""
        context_ok = self._context_ok
        logger = self.get_logger().get_child("callback")
        stats = self.stats

        def guarded(*args: Any) -> Any:
            try:
                return callback(*args)
            except RCLError:
                if context_ok():
                    raise
                return None
            except Exception as exc:  # noqa: BLE001 - the node must outlive one bad callback
                stats.callback_errors += 1
                stats.last_callback_error = f"{callback.__name__}: {type(exc).__name__}: {exc}"
                logger.error(f"{stats.last_callback_error} (the node goes on; {stats.callback_errors} "
                             f"so far)\n{traceback.format_exc()}", throttle_duration_sec=LOG_THROTTLE_S)
                return None

        return guarded

    def _on_force(self, data: bytes) -> None:
        if not self._context_ok():
            return  # shutting down (a signal arrived): publishing would fail
        t0 = time.perf_counter()
        now = self._now_ns()
        self.stats.message("wheel/force")
        parsed = wrench_force_z(data)
        if parsed is None:
            msg = self._decode("wheel/force", data)
            if msg is None:
                self._record_input("wheel/force", data, now)
                return
            parsed = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, msg.wrench.force.z)
        stamp, force = parsed
        frozen = False
        if stamp == 0:
            self.stats.unstamped += 1
            stamp = now
            frozen = stamp == self.model.last_stamp_ns  # the node clock has not moved since the last
        counters = self.model.counters
        problems = sum(counters.values())
        out = self.model.on_force(stamp, force)
        if sum(counters.values()) != problems:
            if frozen:  # say why: "repeats the previous one" alone read as a logger fault (from outside)
                sim = bool(self.get_parameter("use_sim_time").value)
                self.model.last_problem = (
                    "an unstamped wheel force (header.stamp 0) took the node clock, which has not "
                    "advanced since the previous sample"
                    + (" (use_sim_time: /clock is slower than the samples or stopped)" if sim else "")
                    + ": dropped as stamp_repeated; stamp the samples, or publish /clock at least as fast")
            self._report()
        if out is None:
            self._record_input("wheel/force", data, now)
            return
        self.last_output = out
        self.stats.sample(now - stamp)
        sample, tire = self._schedule(out.stamp_ns)
        encoded = self._pack_sample(out) if sample else []
        if tire:
            encoded += tire_cdr(out, self.frame_id)
        publish = self._publish_raw
        for topic, payload in encoded:
            publish[topic](payload)
        if sample:
            self.stats.published += 1
        if self.recorder is not None:  # the input and its outputs: one queue entry, one log time
            if "wheel/force" in self._unregistered_inputs:
                self._register_input("wheel/force")
            names = self._topic_name
            self.recorder.write_many([(names["wheel/force"], data),
                                      *[(names[topic], payload) for topic, payload in encoded]], now)
        self.stats.processed(time.perf_counter() - t0)
        if self.stats.due(self._diag_period):
            # Overloaded, the executor may not get round to the timer: report from here.
            self._publish_diagnostics()
        self.collect_garbage()

    def _record_input(self, topic: str, data: bytes, now_ns: int) -> None:
        if self.recorder is not None:
            if topic in self._unregistered_inputs:
                self._register_input(topic)
            self.recorder.write(self._topic_name[topic], data, now_ns)  # the bytes as they came

    def _value(self, topic: str, data: bytes, parse: Any, field: str) -> float | None:
        """One input's value: received and recorded, then read (None: unreadable, logged)."""
        self._received(topic, data, self._now_ns())
        value = parse(data)
        if value is None:
            msg = self._decode(topic, data)
            value = None if msg is None else getattr(msg, field)
        return value

    def _on_temperature(self, data: bytes) -> None:
        value = self._value("ambient/temperature", data, temperature_value, "temperature")
        if value is not None and not self.model.on_ambient_temperature(value):
            self._report()

    def _on_speed(self, data: bytes) -> None:
        value = self._value("vehicle/speed", data, float64_value, "data")
        if value is not None and not self.model.on_speed(value):
            self._report()

    def _on_road_height(self, data: bytes) -> None:
        value = self._value("road/height", data, float64_value, "data")
        if value is not None and not self.model.on_road_height(value):
            self._report()

    def _on_actuator_force(self, data: bytes) -> None:
        value = self._value("suspension/actuator_force", data, float64_value, "data")
        if value is not None and not self.model.on_actuator_force(value):
            self._report()

    # --- outputs ------------------------------------------------------------------------------

    # --- diagnostics --------------------------------------------------------------------------

    def diagnostics(self) -> diag.DiagnosticArray:
        """The /diagnostics message for the period since the last call (:mod:`.diagnostics`)."""
        return self.stats.build(
            self.get_fully_qualified_name(), self.model, self.get_clock().now().to_msg(),
            decimation=self.decimation, stale_timeout=self.stale_timeout, max_lag_ns=self.max_lag_ns,
            sim_time=bool(self.get_parameter("use_sim_time").value), recorder=self.recorder,
            last_output=self.last_output, input_depth=self._settings.node.input_depth)

    def _on_diagnostics_timer(self) -> None:
        """The idle path (no forces arriving); while forces arrive, _on_force reports when due."""
        if self.stats.due(0.9 * self._diag_period):
            self._publish_diagnostics()
        self.collect_garbage()

    def _publish_diagnostics(self) -> None:
        msg = self.diagnostics()
        self._diag_pub.publish(msg)
        if self.recorder is not None:
            self.recorder.write(self._topic_name["diagnostics"], serialize_message(msg), self._now_ns())

    # --- shutdown -----------------------------------------------------------------------------

    def close(self) -> None:
        """Finalise the bag (idempotent); called on every way out of main(), maybe after rclpy's
        shutdown, so it reports on stderr rather than through the node's (rosout) logger."""
        if self.recorder is not None:
            if not self.recorder.closed:  # the inputs that never came: listed, with no message
                for topic in sorted(self._unregistered_inputs):
                    self._unregistered_inputs.discard(topic)
                    self.recorder.add_topic(self._topic_name[topic], INPUT_TOPICS[topic], self._in_qos)
            self.recorder.close()
            if self.recorder.error:
                print(f"[{NODE_NAME}] bag {self.recorder.path}: {self.recorder.error}", file=sys.stderr)
            else:
                behind = (f"; {self.recorder.dropped} not recorded, the backlog was full"
                          if self.recorder.dropped else "")
                print(f"[{NODE_NAME}] bag {self.recorder.path} finalised ({self.recorder.written} "
                      f"messages{behind})", file=sys.stderr)


def make_executor(kind: str) -> Any:
    """rclpy's EventsExecutor (``events``) or the SingleThreadedExecutor."""
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except ImportError:  # an rclpy without it: fall back
            pass
    return SingleThreadedExecutor()


def _ignore_signal(signum: int, frame: Any) -> None:
    """Python-level handler under rclpy's: the shutdown itself is rclpy's."""


def _start_up_error(exc: Exception) -> str:
    """A refused start-up value in one plain line: rclpy's exceptions end in ": <name>" and wrap a
    refused value as "Invalid parameter value (-1.0) for parameter. Reason: <reason>", where our
    reason names the parameter already."""
    text = str(exc)
    if isinstance(exc, (InvalidParameterValueException, InvalidParameterTypeException)):  # one name each
        text = text.rpartition(": ")[0] or text
        text = text.partition(" for parameter. Reason: ")[2] or text
    # a value of the wrong type: "Trying to set parameter 'soak_hours' to 'long' of type 'STRING', ..."
    wrong_type = re.match(r"Trying to set parameter '([^']+)' to '(.*)' of type '[A-Z_]+'", text)
    if wrong_type:
        return refusal_reason(*wrong_type.groups()) or text
    return text


def _init_error(exc: Exception) -> str:
    """rcl's refusal of the command line in one plain line, without its C source locations:
    "failed to initialize rcl: Couldn't parse params file: '--params-file x.yaml'. Error: Error
    opening YAML file, at /project/src/parser.c:271, at ..." (found from outside: a traceback)."""
    text = str(exc).removeprefix("failed to initialize rcl: ")
    return re.sub(r",? at /\S+:\d+", "", text).strip()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run tire_start_ros suspension_node`` (ROS arguments after --ros-args)."""
    # rclpy's signal handlers (SIGINT and SIGTERM in Jazzy) shut the context down and spin() raises
    # ExternalShutdownException; the finally block then closes the bag. They chain to the Python
    # handlers installed before them: no-ops here, so no KeyboardInterrupt can arrive later, in the
    # middle of finalising the bag.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _ignore_signal)
    # The recorder thread shares the GIL with the callbacks: hand it back within 0.5 ms, not 5 ms.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    try:
        rclpy.init(args=args)
    except RCLError as exc:  # a params file that cannot be read or parsed, a malformed --ros-args rule
        print(f"{NODE_NAME}: error: {_init_error(exc)}", file=sys.stderr)
        return 2
    node = None
    executor = None
    code = 0
    try:
        node = SuspensionNode()
        for warning in params_files_not_applied(sys.argv[1:] if args is None else list(args),
                                                node.get_fully_qualified_name()):
            node.get_logger().warn(warning)
        collector = ScheduledCollector()  # no collection inside a callback (see its docstring)
        node.collect_garbage = collector
        executor = make_executor(node.executor_kind)
        executor.add_node(node)
        while rclpy.ok():  # spin() of the EventsExecutor does not return on shutdown: poll
            try:
                executor.spin_once(timeout_sec=0.2)
            except RCLError:
                if rclpy.ok():
                    raise
                break  # a signal shut the context down while a callback was publishing
        raise ExternalShutdownException
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ParameterException, OSError) as exc:
        print(f"{NODE_NAME}: error: {_start_up_error(exc)}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.close()  # the bag first: what is recorded is safe whatever follows
            if executor is not None:
                _stop_executor(executor, node)
            node.destroy_node()
        rclpy.try_shutdown()
        # Everything is finalised: a later Ctrl-C or SIGTERM (a second one from `ros2 run` or a
        # supervisor) must not turn this clean exit into a death by signal. A Python handler is
        # reset to SIG_DFL when the interpreter finalises (a CI run under load exited -2 there,
        # its bag finalised); SIG_IGN is kept.
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    return code


def _stop_executor(executor: Any, node: Node) -> None:
    """Take the node out of the executor and stop it before the node's entities are destroyed (as
    rclpy.spin does): the C++ EventsExecutor still holds callbacks on them otherwise. A corner of
    the four-corner test once finalised its bag and then did not exit (a candidate cause)."""
    try:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_S)
    except Exception as exc:  # noqa: BLE001 - the node is exiting; say why, never hang on it
        print(f"{NODE_NAME}: warning: executor did not stop cleanly: {exc}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["SuspensionNode", "main"]
