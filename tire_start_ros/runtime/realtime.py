"""The quarter car sample by sample with a warming tire: the node's, the replay's and the analysis's
one model code path (no ROS).

Inputs arrive as events with integer nanosecond stamps. Each wheel-force sample at t_n advances the
exact state-space stepper from t_{n-1} to t_n under the inputs held since t_{n-1}, reports the state
at t_n, then holds the new inputs (contract §1's sampling convention). Speed, road height, actuator
force and ambient temperature are held at their latest value and take effect at the next force
sample. The tire model (started cold-soaked at the first ambient temperature) advances with every
force sample; with ``warmup`` on, its c1, k1 are handed to the stepper every
``coefficient_update_period`` seconds of stamp time (0: every sample) and its flat spot is added to
the road height; with ``warmup`` off the stepper keeps the parameters' c1, k1 and the tire model
only reports temperature and pressure. The answer depends only on stamps and values, never on
wall time.

Bad input never raises and never reaches the state; what happened is counted in ``counters``:

- ``non_finite``: a NaN or Inf value on any input (the sample is dropped);
- ``stamp_repeated``: a force stamp equal to the previous one (dropped);
- ``stamp_late``: a force stamp before the previous one by at most ``max_input_gap``: a sample
  reordered in transport or by a logger (seen: 2.5 samples late in a rosbags-written bag). It is
  dropped; the state, the tire's warm-up and the run go on from the later sample;
- ``stamp_backwards``: a force stamp before the previous one by more than ``max_input_gap``, as
  when a bag restarts in a loop: everything is reset to the initial state and the sample starts a
  new run (a loop shorter than ``max_input_gap`` is taken for late samples);
- ``gap``: a force stamp more than ``max_input_gap`` after the previous one (a dropout while
  driving): the state is advanced across the gap under the held inputs (exact for the zero-order
  hold), the tire with the held speed, and the gap is counted;
- ``stamp_jump``: a force stamp more than the tire's parked cooling time constant τ_parked (about
  1 h) after the previous one, as when a logger's clock jumps or a new drive starts in the same
  stream. The car stood in between: body and wheel start again at rest with the held force,
  road height and actuator force cleared, and the tire has cooled towards the ambient air over
  the jump (:meth:`TireWarmup.park`; after a few τ it is at ambient, the flat spot set again).
  A jump of any size is handled; the node never stops on it;
- ``stamp_glitch``: the sample right after a ``stamp_jump`` is stamped back between the last
  sample before the jump and the jump (one glitched stamp, as a clock read wrongly once: found
  from outside, ``sec: 2147483647`` in a 200 Hz stream): the jump is undone, the state, the tire
  and the held inputs as they were before it, and the sample goes on from there (until session 25
  a ``stamp_backwards`` reset the state a second time). The jumped sample's output, at rest, was
  published already;
- ``temperature_out_of_range``: ambient outside -60..+60 °C (a kelvin value, say): dropped;
- ``speed_out_of_range``: speed below 0 or above 100 m/s: dropped;
- ``value_out_of_range``: a force above 10 MN or a road height above 10 m in magnitude, which no
  car produces (a unit or encoding error): dropped;
- ``stamp_out_of_range``: a force stamp before 1970 (negative seconds) or from 2038 on, which no
  output can carry (a header's int32 seconds, a bag's unsigned log time): dropped, the state
  untouched (found from outside: a stamp of -5 s reset the model and cold-soaked the tire, and
  the node recorded outputs that ``replay`` of its own bag then refused);
- ``no_temperature``: with ``warmup`` on, force samples integrated before any ambient temperature
  arrived (they use the parameters' tire_stiffness and tire_damping, as with ``warmup`` off).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from tire_start_ros.config.settings import RealtimeSettings, scaled_warmup, settings_from_values
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.state_space import strut_force, tire_force
from tire_start_ros.model.stepper import StateSpaceStepper
from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.schedule import coefficients_due
from tire_start_ros.tire.warmup import MAX_DT_S, TireWarmup

COUNTERS = ("non_finite", "stamp_repeated", "stamp_late", "stamp_backwards", "gap", "stamp_jump",
            "stamp_glitch", "stamp_out_of_range", "temperature_out_of_range", "speed_out_of_range",
            "value_out_of_range", "no_temperature")
AMBIENT_RANGE_C = (-60.0, 60.0)
MAX_SPEED_MPS = 100.0
MAX_FORCE_N = 1e7
MAX_ROAD_HEIGHT_M = 10.0
# A stamp an output can carry: a header's int32 seconds and an MCAP log time (unsigned ns from 1970).
STAMP_END_NS = 2**31 * 1_000_000_000


@dataclass(frozen=True)
class SampleOutput:
    """What the node publishes for one wheel-force sample (SI units, gauge pressure)."""

    stamp_ns: int
    x1: float  # wheel displacement, m
    x2: float  # body displacement, m
    v1: float  # wheel velocity, m/s
    v2: float  # body velocity, m/s
    tire_force: float  # dynamic road force on the wheel, c1 (zr - x1) - k1 x1', N (up +)
    strut_force: float  # spring + damper force on the body, c2 (x1 - x2) + k2 (x1' - x2'), N
    tire_temperature_c: float
    tire_pressure_pa: float
    tire_stiffness: float
    tire_damping: float
    road_height: float  # zr actually applied, including the flat spot, m


_new, _set = object.__new__, object.__setattr__


def _sample_output(values: dict[str, Any]) -> SampleOutput:
    """``SampleOutput(**values)`` in a third of the time (once per sample): the frozen dataclass's
    generated ``__init__`` sets each of the 12 fields with ``object.__setattr__``; this sets the
    instance dict at once. ``values`` must name every field (tests/test_node_fastpath.py)."""
    out = _new(SampleOutput)
    _set(out, "__dict__", values)
    return out


def _finite(value: float) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


class RealtimeSuspension:
    """Event-driven quarter car with tire warm-up; see the module docstring for the policy.

    Takes the typed settings (validated once, by :func:`~tire_start_ros.config.settings.settings_from_values`
    or the dataclasses' constructors); :meth:`from_values` builds them from a flat parameter dict.
    Omitted settings take the table's defaults.
    """

    def __init__(self, params: QuarterCarParams | None = None, warmup: WarmupParams | None = None,
                 settings: RealtimeSettings | None = None) -> None:
        if params is None or warmup is None:
            defaults = settings_from_values()
            params = defaults.params if params is None else params
            warmup = defaults.warmup if warmup is None else warmup
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self.last_problem = ""
        self.configure(params, warmup, settings or RealtimeSettings(), reset=True)

    @classmethod
    def from_values(cls, values: Mapping[str, Any] | None = None) -> RealtimeSuspension:
        """The model of a flat parameter dict (schema names; missing ones take the defaults; names
        outside the table ignored). Raises ParameterError naming the parameter."""
        return cls(*settings_from_values(values).model)

    # --- configuration ----------------------------------------------------------------------

    def configure(self, params: QuarterCarParams, warmup: WarmupParams, settings: RealtimeSettings,
                  reset: bool = False) -> None:
        """Apply new settings. The dynamic state, the held inputs and the tire temperature are kept
        unless ``reset``. ``warmup`` is scaled through c1 and k1 (a no-op when it already is, as
        from settings_from_values); if that refuses it, ParameterError and nothing changes."""
        # With warm-up on, tire_stiffness and tire_damping are c1, k1 at tire_reference_state: the
        # laws are scaled through them (README, parameter table), so a set value always matters.
        warm_params = scaled_warmup(warmup, params, bool(settings.warmup))
        self.base = params
        self.warm_params = warm_params
        self.settings = settings
        self.use_warmup = bool(settings.warmup)
        self.update_period_ns = int(round(float(settings.coefficient_update_period) * 1e9))
        self.max_gap_ns = int(round(float(settings.max_input_gap) * 1e9))
        # a longer forward jump: the car stood (stamp_jump)
        self.max_jump_ns = int(min(warm_params.parked_time_constant, MAX_DT_S) * 1e9)
        if reset or not hasattr(self, "stepper"):
            self.reset()
            return
        if self.tire is not None:
            state = self.tire.state
            amplitude = warm_params.flat_spot_amplitude
            fraction = min(1.0, state.flat_spot_amplitude / amplitude) if amplitude > 0 else 0.0
            self.tire = TireWarmup(warm_params, temperature_c=state.temperature_c,
                                   flat_spot_fraction=fraction)
        self._tire_state = self.tire.state if self.tire is not None else None
        self._apply_coefficients()

    def reset(self) -> None:
        """Back to the start: body and wheel at rest, inputs zero, no tire state yet."""
        self.stepper = StateSpaceStepper(self.base)
        self.tire: TireWarmup | None = None
        self.ambient_c: float | None = None
        self.speed = 0.0
        self.road_height = 0.0
        self.actuator_force = 0.0
        self.last_stamp_ns: int | None = None
        self._last_update_ns: int | None = None
        self._tire_state = None
        self._before_jump: tuple[dict[str, Any], int] | None = None  # (state, stamp) before a jump

    # --- inputs -------------------------------------------------------------------------------

    def _reject(self, counter: str, message: str) -> bool:
        self.counters[counter] += 1
        self.last_problem = message
        return False

    def on_ambient_temperature(self, celsius: float) -> bool:
        if not _finite(celsius):
            return self._reject("non_finite", f"ambient temperature is not finite ({celsius})")
        if not AMBIENT_RANGE_C[0] <= celsius <= AMBIENT_RANGE_C[1]:
            hint = " (kelvin? the topic is in degC)" if 213.0 <= celsius <= 333.0 else ""
            return self._reject("temperature_out_of_range",
                                f"ambient temperature {celsius:g} degC outside -60..60{hint}")
        self.ambient_c = float(celsius)
        if self.tire is None:
            self.tire = TireWarmup.cold_start(self.ambient_c, self.settings.soak_hours, self.warm_params)
            self._tire_state = self.tire.state
            self._apply_coefficients()
        return True

    def on_speed(self, speed_mps: float) -> bool:
        if not _finite(speed_mps):
            return self._reject("non_finite", f"speed is not finite ({speed_mps})")
        if not 0.0 <= speed_mps <= MAX_SPEED_MPS:
            return self._reject("speed_out_of_range", f"speed {speed_mps:g} m/s outside 0..100")
        self.speed = float(speed_mps)
        return True

    def on_road_height(self, height_m: float) -> bool:
        if not _finite(height_m):
            return self._reject("non_finite", f"road height is not finite ({height_m})")
        if abs(height_m) > MAX_ROAD_HEIGHT_M:
            return self._reject("value_out_of_range", f"road height {height_m:g} m is not plausible")
        self.road_height = float(height_m)
        return True

    def on_actuator_force(self, force_n: float) -> bool:
        if not _finite(force_n):
            return self._reject("non_finite", f"actuator force is not finite ({force_n})")
        if abs(force_n) > MAX_FORCE_N:
            return self._reject("value_out_of_range", f"actuator force {force_n:g} N is not plausible")
        self.actuator_force = float(force_n)
        return True

    def on_force(self, stamp_ns: int, force_n: float) -> SampleOutput | None:
        """Advance to this wheel-force sample and return the state at its stamp (None: dropped)."""
        # One comparison chain for the usual case (a float in range; NaN fails every comparison).
        if not (type(force_n) is float and -MAX_FORCE_N <= force_n <= MAX_FORCE_N):
            if not _finite(force_n):
                self._reject("non_finite", f"wheel force is not finite ({force_n})")
                return None
            if abs(force_n) > MAX_FORCE_N:
                self._reject("value_out_of_range", f"wheel force {force_n:g} N is not plausible")
                return None
        stamp_ns = int(stamp_ns)
        if not 0 <= stamp_ns < STAMP_END_NS:
            self._reject("stamp_out_of_range", f"wheel force stamp {stamp_ns / 1e9:.9f} s is outside 1970 "
                         "to 2038, which no output can carry: dropped")
            return None
        last = self.last_stamp_ns
        if last is not None and stamp_ns == last:
            self._reject("stamp_repeated", f"wheel force stamp {stamp_ns} ns repeats the previous one")
            return None
        if last is not None and last - stamp_ns <= self.max_gap_ns and stamp_ns < last:
            self._reject("stamp_late", f"wheel force stamp {(last - stamp_ns) / 1e6:.3f} ms before the "
                         "previous one (a late, reordered sample): dropped")
            return None
        before = self._before_jump
        if before is not None and stamp_ns < last and stamp_ns > before[1]:
            self._undo_jump(stamp_ns, last)
            last = self.last_stamp_ns
        elif last is not None and stamp_ns < last:
            self._reject("stamp_backwards",
                         f"wheel force stamp went back by {(last - stamp_ns) / 1e9:.3f} s: state reset")
            ambient, speed = self.ambient_c, self.speed
            self.reset()
            self.speed = speed
            if ambient is not None:
                self.on_ambient_temperature(ambient)
            last = None
        elif before is not None:  # the jump was confirmed by a sample after it
            self._before_jump = None
        if last is not None and stamp_ns - last > self.max_jump_ns:
            saved = self._saved_state()
            self._restart_after_jump(stamp_ns - last)
            self._before_jump = (saved, last)
            last = None
        if last is not None:
            gap = stamp_ns - last
            if gap > self.max_gap_ns:
                self._reject("gap", f"wheel force gap of {gap / 1e9:.3f} s")
            self._advance(stamp_ns, gap * 1e-9)
        else:
            self._last_update_ns = stamp_ns
        if self.ambient_c is None and self.use_warmup:
            self.counters["no_temperature"] += 1
        self.last_stamp_ns = stamp_ns
        out = self._output(stamp_ns)
        self.stepper.set_inputs(float(force_n), out.road_height, self.actuator_force)
        return out

    # --- internals ----------------------------------------------------------------------------

    # what reset() sets: the state a glitched jump returns to
    _STATE = ("stepper", "tire", "ambient_c", "speed", "road_height", "actuator_force", "last_stamp_ns",
              "_last_update_ns", "_tire_state")

    def _saved_state(self) -> dict[str, Any]:
        """A copy of everything :meth:`reset` sets, to return to when a jump was a glitch."""
        return {name: copy.deepcopy(getattr(self, name)) for name in self._STATE}

    def _undo_jump(self, stamp_ns: int, jumped_ns: int) -> None:
        """The sample after a jump came back before it: the jump was one glitched stamp."""
        saved, before_ns = self._before_jump
        self._before_jump = None
        for name, value in saved.items():  # the stepper's c1, k1 with it, as last scheduled
            setattr(self, name, value)
        self._reject("stamp_glitch", f"wheel force stamp {stamp_ns / 1e9:.9f} s came back from a jump to "
                     f"{jumped_ns / 1e9:.9f} s (the sample before it {before_ns / 1e9:.9f} s): that jump "
                     "was one glitched stamp, undone; the state as before it")

    def _restart_after_jump(self, jump_ns: int) -> None:
        """A forward jump past τ_parked: a new run from rest; the tire cooled over the jump."""
        jump_s = jump_ns * 1e-9
        ambient, speed, tire = self.ambient_c, self.speed, self.tire
        self.reset()
        self.speed = speed
        text = f"wheel force stamp jumped forward by {jump_s:.6g} s: state restarted at rest"
        if tire is not None and ambient is not None:
            tire.park(ambient, jump_s)
            self.ambient_c, self.tire, self._tire_state = ambient, tire, tire.state
            self._apply_coefficients()
            text += (f", tire cooled towards {ambient:g} degC (now {tire.temperature_c:.1f} degC; "
                     f"cooling time constant {tire.parked_time_constant / 3600:.2g} h)")
        elif ambient is not None:
            self.on_ambient_temperature(ambient)
        self._reject("stamp_jump", text)

    def _advance(self, stamp_ns: int, dt: float) -> None:
        self.stepper.advance(dt)
        if self.tire is not None:
            self._tire_state = self.tire.step(self.ambient_c, self.speed, dt)
            if coefficients_due(stamp_ns, self._last_update_ns, self.update_period_ns):
                self._apply_coefficients()
                self._last_update_ns = stamp_ns

    def _apply_coefficients(self) -> None:
        """Hand the tire's current c1, k1 to the integrator (the parameters' with warm-up off)."""
        state = self._tire_state
        if state is None or not self.use_warmup:
            self.stepper.set_params(self.base)
        else:
            self.stepper.set_params(self.base.with_tire(state.tire_stiffness, state.tire_damping))

    def _output(self, stamp_ns: int) -> SampleOutput:
        x1, v1, x2, v2 = self.stepper.physical
        p: QuarterCarParams = self.stepper.params
        state = self._tire_state
        if state is None:  # no ambient temperature yet: the tire as set, no flat spot
            temperature, pressure, flat = self.warm_params.set_temperature, self.warm_params.set_pressure, 0.0
        else:
            temperature, pressure = state.temperature_c, state.pressure_pa
            flat = state.flat_spot_height if self.use_warmup else 0.0
        zr = self.road_height + flat
        return _sample_output({
            "stamp_ns": stamp_ns, "x1": x1, "x2": x2, "v1": v1, "v2": v2,
            "tire_force": tire_force(p, x1, v1, zr), "strut_force": strut_force(p, x1, v1, x2, v2),
            "tire_temperature_c": temperature, "tire_pressure_pa": pressure,
            "tire_stiffness": p.c1, "tire_damping": p.k1, "road_height": zr,
        })
