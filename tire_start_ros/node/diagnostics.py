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

:class:`NodeStatistics` counts what the node's callbacks saw and builds the four statuses from it;
the node (``suspension_node.py``) only feeds it and publishes what it builds.
"""

from __future__ import annotations

import math
import statistics
import time
from collections import deque
from collections.abc import Iterable, Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from tire_start_ros.runtime.realtime import COUNTERS, RealtimeSuspension, SampleOutput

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


# Counters that mean a rejected or specially handled sample (no_temperature is informative).
PROBLEMS = tuple(c for c in COUNTERS if c != "no_temperature")
# Overload in /diagnostics: wheel/force arriving faster than BURST_FACTOR x its usual rate (the median
# of the last RATE_HISTORY periods, once MIN_RATE_HISTORY are known), callbacks busy more than
# BUSY_LIMIT of the period (its CPU time), or even the shortest lag of the period above max_lag.
QUEUE_MARGIN_S = 1.0  # s: beyond the input queue's length by this much, a lag is a clock offset
BURST_FACTOR = 3.0
NO_LAG = 2**63 - 1
RATE_HISTORY = 60
MIN_RATE_HISTORY = 3
BUSY_LIMIT = 0.9


def problem_count(model: RealtimeSuspension) -> int:
    c = model.counters
    return sum(c[k] for k in PROBLEMS)


class NodeStatistics:
    """What the node's callbacks saw since the last report, and the /diagnostics built from it."""

    def __init__(self, inputs: tuple[str, ...]) -> None:
        self.inputs = inputs
        self.received = dict.fromkeys(inputs, 0)
        self._received_at_report = dict(self.received)
        self._last_rx: dict[str, float | None] = dict.fromkeys(inputs, None)
        self.accepted = 0
        self.published = 0
        self.unstamped = 0
        self.lag_ns = 0
        self._max_lag_ns = -NO_LAG
        self._min_lag_ns = NO_LAG
        self._proc_s = 0.0
        self._proc_n = 0
        self._problems_at_report = 0
        self.callback_errors = 0  # exceptions a guarded callback caught (suspension_node._guarded)
        self.last_callback_error = ""
        self._callback_errors_at_report = 0
        self._force_rates: deque[float] = deque(maxlen=RATE_HISTORY)
        self.overload_periods = 0
        self.busy = 0.0
        self._thread_cpu_at_report = time.thread_time()
        self.last_report = time.monotonic()
        self._stamp_at_report: int | None = None  # the model's last stamp and the accepted count then
        self._accepted_at_report = 0

    # --- fed by the callbacks -----------------------------------------------------------------

    def message(self, topic: str) -> None:
        self.received[topic] += 1
        self._last_rx[topic] = time.monotonic()

    def sample(self, lag_ns: int) -> None:
        """An accepted wheel-force sample, ``lag_ns`` after its stamp (node clock)."""
        self.accepted += 1
        self.lag_ns = lag_ns
        self._max_lag_ns = max(self._max_lag_ns, lag_ns)
        self._min_lag_ns = min(self._min_lag_ns, lag_ns)

    def processed(self, seconds: float) -> None:
        self._proc_s += seconds
        self._proc_n += 1

    def due(self, period_s: float) -> bool:
        return time.monotonic() - self.last_report >= period_s

    # --- the report -----------------------------------------------------------------------------

    def build(self, name: str, model: RealtimeSuspension, stamp: Any, *, decimation: int,
              stale_timeout: float, max_lag_ns: int, sim_time: bool, recorder: Any = None,
              last_output: SampleOutput | None = None, input_depth: int = 1000) -> DiagnosticArray:
        """The /diagnostics message for the period since the last call (see the module docstring).

        Status names and hardware_id carry the fully qualified node name (``/front_left/
        suspension_node: inputs``), as diagnostic_updater does, so corners in namespaces differ.
        """
        now = time.monotonic()
        period = max(now - self.last_report, 1e-9)
        self.last_report = now
        force_before = self._received_at_report["wheel/force"]
        inputs = self._inputs_status(name, model, now, period, stale_timeout)
        samples = self._samples_status(name, model, period, decimation)
        force_rate = (self.received["wheel/force"] - force_before) / period
        stamp_rate = self._stamp_rate(model)
        timing = self._timing_status(name, force_rate, period, max_lag_ns, sim_time, recorder, input_depth,
                                     stamp_rate)
        tire = _tire_status(name, model, last_output)
        return array(stamp, [inputs, samples, timing, tire])

    def _stamp_rate(self, model: RealtimeSuspension) -> float:
        """Samples per second of stamp time accepted since the last report (0: not known).

        The rate a queue of the node's inputs fills at, whatever the period caught of it: a batch
        split across two periods arrives at a low rate per period but keeps its stamps' spacing."""
        stamp, accepted = model.last_stamp_ns, self.accepted
        before, self._stamp_at_report = self._stamp_at_report, stamp
        n, self._accepted_at_report = accepted - self._accepted_at_report, accepted
        if stamp is None or before is None or stamp <= before or n <= 0:
            return 0.0
        return n / ((stamp - before) * 1e-9)

    def _inputs_status(self, name: str, model: RealtimeSuspension, now: float, period: float,
                       stale_timeout: float) -> DiagnosticStatus:
        rates, stale = [], []
        for t in self.inputs:
            n = self.received[t] - self._received_at_report[t]
            rates.append((f"{t} rate (Hz)", n / period))
            rates.append((f"{t} received", self.received[t]))
            last = self._last_rx[t]
            rates.append((f"{t} age (s)", "never" if last is None else now - last))
            if t == "wheel/force" and last is not None and now - last > stale_timeout:
                stale.append(f"{t} stopped {now - last:.1f} s ago")
        self._received_at_report = dict(self.received)
        if self._last_rx["wheel/force"] is None:
            stale.append("no wheel/force yet")
        if model.ambient_c is None and model.use_warmup:
            stale.append("no ambient/temperature yet (c1, k1 at their parameter values)")
        return status(f"{name}: inputs", name, WARN if stale else OK,
                      "; ".join(stale) if stale else "all inputs live",
                      [("stale", ", ".join(stale) or "none"), *rates])

    def _samples_status(self, name: str, model: RealtimeSuspension, period: float,
                        decimation: int) -> DiagnosticStatus:
        counters = model.counters
        problems = problem_count(model)
        new = problems - self._problems_at_report
        self._problems_at_report = problems
        errors = self.callback_errors - self._callback_errors_at_report
        self._callback_errors_at_report = self.callback_errors
        rejected = [f"{k} {counters[k]}" for k in PROBLEMS if counters[k]]
        if errors:
            level, text = ERROR, (f"{errors} callbacks failed in the last {period:.1f} s (the node went on): "
                                  f"{self.last_callback_error}")
        elif new:
            level, text = WARN, f"{new} bad samples in the last {period:.1f} s: {model.last_problem}"
        else:
            since = f" (since start: {', '.join(rejected)})" if rejected else ""
            level, text = OK, "no bad samples" + since
        return status(
            f"{name}: samples", name, level, text,
            [("accepted", self.accepted), ("published", self.published),
             ("callback errors", self.callback_errors),
             ("output_decimation", decimation), ("unstamped (node clock used)", self.unstamped),
             *((k, counters[k]) for k in COUNTERS), ("last problem", model.last_problem or "none")])

    def _timing_status(self, name: str, force_rate: float, period: float, max_lag_ns: int,
                       sim_time: bool, recorder: Any, input_depth: int = 1000,
                       stamp_rate: float = 0.0) -> DiagnosticStatus:
        queue_rate = max(force_rate, stamp_rate)  # the rate a queue of the inputs fills at
        overload, offset_s = self._overload(force_rate, period, max_lag_ns, input_depth, queue_rate)
        proc_us = self._proc_s / self._proc_n * 1e6 if self._proc_n else 0.0
        self._proc_s, self._proc_n = 0.0, 0
        max_lag, min_lag = self._max_lag_ns, self._min_lag_ns
        self._max_lag_ns, self._min_lag_ns = -NO_LAG, NO_LAG
        # every sample of the period stamped over QUEUE_MARGIN_S after the node's clock: another clock
        ahead_s = -max_lag * 1e-9 if min_lag != NO_LAG and max_lag < -QUEUE_MARGIN_S * 1e9 else None
        values = [("lag (ms)", self.lag_ns / 1e6),
                  ("max lag in period (ms)", 0.0 if min_lag == NO_LAG else max_lag / 1e6),
                  ("min lag in period (ms)", "none" if min_lag == NO_LAG else min_lag / 1e6),
                  ("processing per sample (us)", proc_us),
                  ("executor thread busy (%)", 100 * self.busy),
                  ("overloaded", "yes: " + "; ".join(overload) if overload else "no"),
                  ("overload periods", self.overload_periods),
                  ("clock", "sim (/clock)" if sim_time else "ros")]
        if recorder is not None:
            values += [("record", recorder.path), ("record backlog", recorder.backlog),
                       ("record dropped", recorder.dropped),
                       ("record skipped before /clock", recorder.before_clock),
                       ("record error", recorder.error or "none")]
        if recorder is not None and recorder.error:
            level, text = ERROR, f"recording failed: {recorder.error}"
        elif recorder is not None and recorder.dropped:
            level, text = WARN, (f"recording behind: {recorder.dropped} messages not recorded "
                                 f"(backlog full at {recorder.max_backlog})")
        elif overload:
            level, text = WARN, "overloaded: " + "; ".join(overload)
        elif offset_s is not None:
            level, text = WARN, (
                f"stamps {offset_s:.6g} s behind the node's clock, more than its input queue holds "
                f"({input_depth} samples at {queue_rate:.0f} Hz): another clock, not overload (a bag "
                "played without --clock? a sensor clock offset: raise max_lag)")
        elif ahead_s is not None:
            level, text = WARN, (
                f"stamps {ahead_s:.6g} s ahead of the node's clock: another clock (a sensor clock offset, "
                "or a bag's stamps while the node runs on wall time: use_sim_time with --clock)")
        else:
            level = OK
            text = f"lag {self.lag_ns / 1e6:.3f} ms" if self.accepted else "no samples yet"
        return status(f"{name}: timing", name, level, text, values)

    def _overload(self, force_rate: float, period: float, max_lag_ns: int,
                  input_depth: int, queue_rate: float) -> tuple[list[str], float | None]:
        """Why this diagnostics period counts as overload (empty: it does not), and the offset of
        the stamps from the node's clock when even the shortest lag is more than the input queue
        can hold (``input_depth`` samples at ``queue_rate``, the higher of the period's arrival
        rate and its stamps' rate, plus QUEUE_MARGIN_S): that is
        another clock, not a queue (found from outside: a bag played 5x without --clock was
        reported "waited 29259538113 ms"), else None.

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
        offset_s = None
        if self._min_lag_ns != NO_LAG and self._min_lag_ns > max_lag_ns:
            queue_s = input_depth / queue_rate if queue_rate > 0 else math.inf
            if self._min_lag_ns * 1e-9 > queue_s + QUEUE_MARGIN_S:
                offset_s = self._min_lag_ns * 1e-9
            else:
                reasons.append(f"falling behind: every sample waited {self._min_lag_ns / 1e6:.0f} ms or "
                               f"more (max_lag {max_lag_ns / 1e6:.0f} ms)")
        cpu = time.thread_time()  # the executor's thread: it runs every callback and this one
        self.busy = (cpu - self._thread_cpu_at_report) / period
        self._thread_cpu_at_report = cpu
        if self.busy > BUSY_LIMIT:
            reasons.append(f"executor thread busy {100 * self.busy:.0f} % of the period")
        if reasons:
            self.overload_periods += 1
        return reasons, offset_s


def _tire_status(name: str, m: RealtimeSuspension, out: SampleOutput | None) -> DiagnosticStatus:
    state = m._tire_state  # noqa: SLF001 - read-only look at the warm-up state for diagnostics
    values = [("warmup", "on" if m.use_warmup else "off"),
              ("ambient (degC)", "none" if m.ambient_c is None else m.ambient_c),
              ("speed (m/s)", m.speed)]
    if out is not None:
        values += [("tire temperature (degC)", out.tire_temperature_c),
                   ("tire pressure (Pa gauge)", out.tire_pressure_pa),
                   ("c1 tire_stiffness (N/m)", out.tire_stiffness),
                   ("k1 tire_damping (N*s/m)", out.tire_damping)]
    if state is not None:
        values.append(("flat spot (m)", state.flat_spot_amplitude))
    text = ("constant coefficients" if not m.use_warmup else
            "waiting for ambient temperature" if state is None else
            f"tire at {state.temperature_c:.1f} degC")
    return status(f"{name}: tire", name, OK, text, values)
