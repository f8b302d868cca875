"""``suspension_node``: the quarter car with a warming tire as a real-time ROS 2 node (issue 4).

A thin adapter: every wheel-force sample goes to :class:`RealtimeSuspension.on_force` with its
``header.stamp`` (the node clock, which follows ``/clock`` with ``use_sim_time``, when the stamp is
zero); ambient temperature, speed, road height and actuator force are handed to the model as they
arrive and are held until the next force sample. The model's output for each accepted sample is
published on the contract's topics: x1, x2, the wrenches and ``suspension/state`` every
``output_decimation``-th sample, the tire state at ``tire_state_rate`` Hz of stamp time, both by
:class:`~tire_start_ros.bags.samples.OutputSchedule`, as in the replay. Bad input is the
model's policy (see :mod:`tire_start_ros.model.realtime`): counted, logged with throttling,
reported in ``/diagnostics``; the node never stops on it.

    ros2 run tire_start_ros suspension_node --ros-args --params-file adverse.yaml
    python -m tire_start_ros.node.suspension_node --ros-args -p warmup:=false
"""

from __future__ import annotations

import gc
import signal
import statistics
import sys
import time
from collections import deque
from typing import Any

import rclpy
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import FluidPressure, JointState, Temperature
from std_msgs.msg import Float64

from tire_start_ros.bags.samples import SAMPLE_TOPICS, OutputSchedule, sample_cdr, tire_cdr
from tire_start_ros.bags.topics import INPUT_TOPICS, OUTPUT_TOPICS
from tire_start_ros.config.params_file import NODE_NAME
from tire_start_ros.model.params import ParameterError
from tire_start_ros.model.realtime import COUNTERS, RealtimeSuspension
from tire_start_ros.node import diagnostics as diag
from tire_start_ros.node.parameters import coerce_parameters, declare_all, refusal_reason, validate
from tire_start_ros.node.qos import input_qos, output_qos

INPUTS = ("wheel/force", "ambient/temperature", "vehicle/speed", "road/height", "suspension/actuator_force")
# Counters that mean a rejected or specially handled sample (no_temperature is informative).
PROBLEMS = tuple(c for c in COUNTERS if c != "no_temperature")
LOG_THROTTLE_S = 2.0
# Overload in /diagnostics: wheel/force arriving faster than BURST_FACTOR x its usual rate (the median
# of the last RATE_HISTORY periods, once MIN_RATE_HISTORY are known), callbacks busy more than
# BUSY_LIMIT of the period (its CPU time), or even the shortest lag of the period above max_lag.
BURST_FACTOR = 3.0
NO_LAG = 2**63 - 1
RATE_HISTORY = 60
MIN_RATE_HISTORY = 3
BUSY_LIMIT = 0.9
GIL_SWITCH_INTERVAL_S = 0.0005


class SuspensionNode(Node):
    """The real-time node; ``SuspensionNode(parameter_overrides=[...])`` in tests."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = declare_all(self)
        self._values = validate(values, {})  # ParameterError: main() reports it and exits
        self.model = RealtimeSuspension(self._values)
        self._schedule = OutputSchedule(1, 0.0)
        self._apply_settings()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._problem_loggers = {c: self.get_logger().get_child(c) for c in PROBLEMS}
        self._seen = dict.fromkeys(PROBLEMS, 0)

        # statistics for /diagnostics
        self.received = dict.fromkeys(INPUTS, 0)
        self._received_at_report = dict(self.received)
        self._last_rx: dict[str, float | None] = dict.fromkeys(INPUTS, None)
        self.accepted = 0
        self.published = 0
        self.unstamped = 0
        self.lag_ns = 0
        self._max_lag_ns = 0
        self._min_lag_ns = NO_LAG
        self._proc_s = 0.0
        self._proc_n = 0
        self._problems_at_report = 0
        self._force_rates: deque[float] = deque(maxlen=RATE_HISTORY)
        self.overload_periods = 0
        self.busy = 0.0
        self._thread_cpu_at_report = time.thread_time()
        self._last_report = time.monotonic()
        self.last_output = None

        v = self._values
        in_qos = input_qos(v["input_qos"], int(v["input_depth"]))
        out_qos = output_qos(v["output_reliability"], int(v["output_depth"]))
        out_types = {"std_msgs/msg/Float64": Float64, "geometry_msgs/msg/WrenchStamped": WrenchStamped,
                     "sensor_msgs/msg/Temperature": Temperature,
                     "sensor_msgs/msg/FluidPressure": FluidPressure, "sensor_msgs/msg/JointState": JointState}
        # one publisher per output topic; samples.sample_cdr/tire_cdr name the topic of each payload
        self._pub = {t: self.create_publisher(out_types[OUTPUT_TOPICS[t]], t, out_qos)
                     for t in SAMPLE_TOPICS}
        self._diag_pub = self.create_publisher(diag.DiagnosticArray, "/diagnostics", 10)
        types = {"wheel/force": WrenchStamped, "ambient/temperature": Temperature,
                 "vehicle/speed": Float64, "road/height": Float64, "suspension/actuator_force": Float64}
        callbacks = {"wheel/force": self._on_force, "ambient/temperature": self._on_temperature,
                     "vehicle/speed": self._on_speed, "road/height": self._on_road_height,
                     "suspension/actuator_force": self._on_actuator_force}
        self._sub = {t: self.create_subscription(types[t], t, callbacks[t], in_qos) for t in INPUTS}
        self._topic_name = {t: s.topic_name for t, s in self._sub.items()}
        self._topic_name.update({t: p.topic_name for t, p in self._pub.items()})
        self._topic_name["diagnostics"] = self._diag_pub.topic_name

        self.recorder = None
        if v["record"]:
            from tire_start_ros.node.recorder import Recorder

            self.recorder = Recorder(v["record"], self.get_logger())
            type_of = {**{t: INPUT_TOPICS[t] for t in INPUTS}, **{t: OUTPUT_TOPICS[t] for t in SAMPLE_TOPICS},
                       "diagnostics": OUTPUT_TOPICS["diagnostics"]}
            for t, type_name in type_of.items():
                qos = in_qos if t in INPUTS else (out_qos if t != "diagnostics" else None)
                self.recorder.add_topic(self._topic_name[t], type_name, qos)
            self.get_logger().info(f"recording to {v['record']}")

        self._diag_period = float(v["diagnostics_period"])
        self._diag_timer = self.create_timer(self._diag_period, self._on_diagnostics_timer,
                                             clock=self._steady)
        self.add_pre_set_parameters_callback(self._before_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self.get_logger().info(
            f"ready: warmup={'on' if self.model.use_warmup else 'off'}, c1={self.model.base.c1:g} N/m, "
            f"k1={self.model.base.k1:g} N*s/m, inputs {v['input_qos']} depth {v['input_depth']}, "
            f"outputs {v['output_reliability']} depth {v['output_depth']}")

    # --- parameters ---------------------------------------------------------------------------

    @property
    def executor_kind(self) -> str:
        return str(self._values["executor"])

    def _apply_settings(self) -> None:
        self.decimation = int(self._values["output_decimation"])
        self._schedule.configure(self.decimation, float(self._values["tire_state_rate"]))
        self.stale_timeout = float(self._values["stale_timeout"])
        self.max_lag_ns = int(float(self._values["max_lag"]) * 1e9)
        self.frame_id = str(self._values["frame_id"])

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
        """Refuse impossible values with a reason naming the parameter; nothing changes then."""
        try:
            validate(self._values, {p.name: p.value for p in params})
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list) -> None:
        """Apply accepted changes at run time, keeping the state (x1, x2, the tire temperature)."""
        self._values = validate(self._values, {p.name: p.value for p in params})
        self.model.set_parameters(self._values, reset=False)
        self._apply_settings()
        names = ", ".join(p.name for p in params)
        self.get_logger().info(f"parameters changed ({names}); state kept")

    # --- inputs -------------------------------------------------------------------------------

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _received(self, topic: str, msg: Any, now_ns: int) -> None:
        self.received[topic] += 1
        self._last_rx[topic] = time.monotonic()
        if self.recorder is not None:
            self.recorder.write(self._topic_name[topic], serialize_message(msg), now_ns)

    def _problem_count(self) -> int:
        c = self.model.counters
        return sum(c[k] for k in PROBLEMS)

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

    def _on_force(self, msg: WrenchStamped) -> None:
        if not self.context.ok():
            return  # shutting down (a signal arrived): publishing would fail
        t0 = time.perf_counter()
        now = self._now_ns()
        self._received("wheel/force", msg, now)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp == 0:
            self.unstamped += 1
            stamp = now
        out = self.model.on_force(stamp, msg.wrench.force.z)
        self._report()
        if out is None:
            return
        self.accepted += 1
        self.last_output = out
        self.lag_ns = now - stamp
        self._max_lag_ns = max(self._max_lag_ns, self.lag_ns)
        self._min_lag_ns = min(self._min_lag_ns, self.lag_ns)
        sample, tire = self._schedule(out.stamp_ns)
        if sample:
            self._publish(sample_cdr(out, self.frame_id), now)
            self.published += 1
        if tire:
            self._publish(tire_cdr(out, self.frame_id), now)
        self._proc_s += time.perf_counter() - t0
        self._proc_n += 1
        if time.monotonic() - self._last_report >= self._diag_period:
            # Overloaded, the executor may not get round to the timer: report from here.
            self._publish_diagnostics()

    def _on_temperature(self, msg: Temperature) -> None:
        self._received("ambient/temperature", msg, self._now_ns())
        if not self.model.on_ambient_temperature(msg.temperature):
            self._report()

    def _on_speed(self, msg: Float64) -> None:
        self._received("vehicle/speed", msg, self._now_ns())
        if not self.model.on_speed(msg.data):
            self._report()

    def _on_road_height(self, msg: Float64) -> None:
        self._received("road/height", msg, self._now_ns())
        if not self.model.on_road_height(msg.data):
            self._report()

    def _on_actuator_force(self, msg: Float64) -> None:
        self._received("suspension/actuator_force", msg, self._now_ns())
        if not self.model.on_actuator_force(msg.data):
            self._report()

    # --- outputs ------------------------------------------------------------------------------

    def _publish(self, encoded: list[tuple[str, bytes]], now_ns: int) -> None:
        """Outputs as CDR (the same bytes replay writes), published and recorded by topic name."""
        pub, names = self._pub, self._topic_name
        for topic, data in encoded:
            pub[topic].publish(data)
        if self.recorder is not None:
            self.recorder.write_many([(names[topic], data) for topic, data in encoded], now_ns)

    # --- diagnostics --------------------------------------------------------------------------

    def diagnostics(self) -> diag.DiagnosticArray:
        """The /diagnostics message for the period since the last call.

        Status names and hardware_id carry the fully qualified node name (``/front_left/
        suspension_node: inputs``), as diagnostic_updater does, so corners in namespaces differ.
        """
        name = self.get_fully_qualified_name()
        now = time.monotonic()
        period = max(now - self._last_report, 1e-9)
        self._last_report = now

        rates, stale = [], []
        force_before = self._received_at_report["wheel/force"]
        for t in INPUTS:
            n = self.received[t] - self._received_at_report[t]
            rates.append((f"{t} rate (Hz)", n / period))
            rates.append((f"{t} received", self.received[t]))
            last = self._last_rx[t]
            rates.append((f"{t} age (s)", "never" if last is None else now - last))
            if t == "wheel/force" and last is not None and now - last > self.stale_timeout:
                stale.append(f"{t} stopped {now - last:.1f} s ago")
        self._received_at_report = dict(self.received)
        if self._last_rx["wheel/force"] is None:
            stale.append("no wheel/force yet")
        if self.model.ambient_c is None:
            stale.append("no ambient/temperature yet (c1, k1 at their parameter values)")
        inputs = diag.status(f"{name}: inputs", name, diag.WARN if stale else diag.OK,
                             "; ".join(stale) if stale else "all inputs live",
                             [("stale", ", ".join(stale) or "none"), *rates])

        counters = self.model.counters
        problems = self._problem_count()
        new = problems - self._problems_at_report
        self._problems_at_report = problems
        rejected = [f"{k} {counters[k]}" for k in PROBLEMS if counters[k]]
        samples = diag.status(
            f"{name}: samples", name, diag.WARN if new else diag.OK,
            (f"{new} bad samples in the last {period:.1f} s: {self.model.last_problem}" if new
             else "no bad samples" + (f" (since start: {', '.join(rejected)})" if rejected else "")),
            [("accepted", self.accepted), ("published", self.published),
             ("output_decimation", self.decimation), ("unstamped (node clock used)", self.unstamped),
             *((k, counters[k]) for k in COUNTERS), ("last problem", self.model.last_problem or "none")])

        force_rate = (self.received["wheel/force"] - force_before) / period
        overload = self._overload(force_rate, period)
        proc_us = self._proc_s / self._proc_n * 1e6 if self._proc_n else 0.0
        self._proc_s, self._proc_n = 0.0, 0
        max_lag, min_lag = self._max_lag_ns, self._min_lag_ns
        self._max_lag_ns, self._min_lag_ns = 0, NO_LAG
        timing_values = [("lag (ms)", self.lag_ns / 1e6), ("max lag in period (ms)", max_lag / 1e6),
                         ("min lag in period (ms)", "none" if min_lag == NO_LAG else min_lag / 1e6),
                         ("processing per sample (us)", proc_us),
                         ("executor thread busy (%)", 100 * self.busy),
                         ("overloaded", "yes: " + "; ".join(overload) if overload else "no"),
                         ("overload periods", self.overload_periods),
                         ("clock", "sim (/clock)" if self.get_parameter("use_sim_time").value else "ros")]
        if self.recorder is not None:
            timing_values += [("record", self.recorder.path), ("record backlog", self.recorder.backlog),
                              ("record error", self.recorder.error or "none")]
        if self.recorder is not None and self.recorder.error:
            level, text = diag.ERROR, f"recording failed: {self.recorder.error}"
        elif overload:
            level, text = diag.WARN, "overloaded: " + "; ".join(overload)
        else:
            level = diag.OK
            text = f"lag {self.lag_ns / 1e6:.3f} ms" if self.accepted else "no samples yet"
        timing = diag.status(f"{name}: timing", name, level, text, timing_values)

        m = self.model
        state = m._tire_state  # noqa: SLF001 - read-only look at the warm-up state for diagnostics
        out = self.last_output
        tire_values = [("warmup", "on" if m.use_warmup else "off"),
                       ("ambient (degC)", "none" if m.ambient_c is None else m.ambient_c),
                       ("speed (m/s)", m.speed)]
        if out is not None:
            tire_values += [("tire temperature (degC)", out.tire_temperature_c),
                            ("tire pressure (Pa gauge)", out.tire_pressure_pa),
                            ("c1 tire_stiffness (N/m)", out.tire_stiffness),
                            ("k1 tire_damping (N*s/m)", out.tire_damping)]
        if state is not None:
            tire_values.append(("flat spot (m)", state.flat_spot_amplitude))
        msg_text = ("constant coefficients" if not m.use_warmup else
                    "waiting for ambient temperature" if state is None else
                    f"tire at {state.temperature_c:.1f} degC")
        tire = diag.status(f"{name}: tire", name, diag.OK, msg_text, tire_values)
        return diag.array(self.get_clock().now().to_msg(), [inputs, samples, timing, tire])

    def _overload(self, force_rate: float, period: float) -> list[str]:
        """Why this diagnostics period counts as overload (empty: it does not).

        Three signs, any one enough: a burst (wheel/force faster than BURST_FACTOR x its usual
        rate, the median over past periods, so recovery is seen when the burst ends); falling behind
        (even the shortest lag of the period above ``max_lag``: a standing queue, whereas a single
        late sample, a GC pause say, raises only the longest); no headroom (the executor thread's
        CPU time above BUSY_LIMIT of the period).
        """
        reasons = []
        history = [r for r in self._force_rates if r > 0]
        if len(history) >= MIN_RATE_HISTORY:
            usual = statistics.median(history)
            if force_rate > BURST_FACTOR * usual:
                reasons.append(f"wheel/force at {force_rate:.0f} Hz, {force_rate / usual:.1f}x its usual "
                               f"{usual:.0f} Hz")
        self._force_rates.append(force_rate)
        if self._min_lag_ns != NO_LAG and self._min_lag_ns > self.max_lag_ns:
            reasons.append(f"falling behind: every sample waited {self._min_lag_ns / 1e6:.0f} ms or more "
                           f"(max_lag {self.max_lag_ns / 1e6:.0f} ms)")
        cpu = time.thread_time()  # the executor's thread: it runs every callback and this one
        self.busy = (cpu - self._thread_cpu_at_report) / period
        self._thread_cpu_at_report = cpu
        if self.busy > BUSY_LIMIT:
            reasons.append(f"executor thread busy {100 * self.busy:.0f} % of the period")
        if reasons:
            self.overload_periods += 1
        return reasons

    def _on_diagnostics_timer(self) -> None:
        """The idle path (no forces arriving); while forces arrive, _on_force reports when due."""
        if time.monotonic() - self._last_report >= 0.9 * self._diag_period:
            self._publish_diagnostics()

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
            self.recorder.close()
            if self.recorder.error:
                print(f"[{NODE_NAME}] bag {self.recorder.path}: {self.recorder.error}", file=sys.stderr)
            else:
                print(f"[{NODE_NAME}] bag {self.recorder.path} finalised ({self.recorder.written} "
                      "messages)", file=sys.stderr)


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
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = SuspensionNode()
        gc.freeze()  # start-up objects out of the collector's sight: shorter GC pauses per sample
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
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["SuspensionNode", "main"]
