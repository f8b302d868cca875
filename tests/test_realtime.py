"""The node's model code path without ROS: equivalence, warm-up, and the bad-input policy."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tire_start_ros.config.params_file import load_params_file, model_params
from tire_start_ros.config.settings import RealtimeSettings, settings_from_values
from tire_start_ros.core.errors import ParameterError
from tire_start_ros.model.simulate import input_matrix, simulate
from tire_start_ros.runtime.realtime import RealtimeSuspension
from tire_start_ros.tire.parameters import WarmupParams

MS = 1_000_000  # ns


def run(rt: RealtimeSuspension, forces, dt_ns=MS, t0=0):
    return [rt.on_force(t0 + k * dt_ns, f) for k, f in enumerate(forces)]


def test_constant_coefficients_equal_the_offline_state_space():
    values = load_params_file("adverse") | {"warmup": False}
    rng = np.random.default_rng(4)
    force = rng.normal(0, 800, 3000)
    road = np.repeat(rng.normal(0, 0.01, 300), 10)
    rt = RealtimeSuspension.from_values(values)
    out = []
    for k in range(len(force)):
        rt.on_road_height(float(road[k]))
        out.append(rt.on_force(k * MS, float(force[k])))
    x = np.array([[o.x1, o.x2] for o in out])
    y = simulate(model_params(values), 1e-3, input_matrix(len(force), force=force, road_height=road))
    assert np.max(np.abs(x - y)) < 1e-9 * np.max(np.abs(y))


def test_cold_start_moves_from_the_adverse_towards_the_normal_tire():
    rt = RealtimeSuspension.from_values({"warmup": True})
    assert rt.on_ambient_temperature(-30.0)
    assert rt.on_speed(25.0)
    first = rt.on_force(0, 0.0)
    assert first.tire_stiffness == pytest.approx(1.7e6, rel=1e-5)
    assert first.tire_damping == pytest.approx(12.0, rel=1e-5)
    assert first.tire_temperature_c == pytest.approx(-30.0, abs=0.01)
    last = None
    for k in range(1, 601):  # ten minutes at 1 Hz force samples
        last = rt.on_force(k * 1_000_000_000, 0.0)
    assert 1.5e6 < last.tire_stiffness < 1.68e6
    assert 10.0 < last.tire_damping < 11.8
    assert last.tire_temperature_c > -20.0
    assert last.tire_pressure_pa > first.tire_pressure_pa + 10e3


def test_warmup_off_keeps_the_parameters_coefficients_but_reports_the_tire():
    rt = RealtimeSuspension.from_values(load_params_file("normal") | {"warmup": False})
    rt.on_ambient_temperature(-30.0)
    rt.on_speed(20.0)
    outs = run(rt, [0.0] * 2000)
    assert {o.tire_stiffness for o in outs} == {1.5e6}
    assert outs[-1].tire_temperature_c > outs[0].tire_temperature_c
    assert all(o.road_height == 0.0 for o in outs)  # no flat spot in the seed's model


def test_flat_spot_is_a_once_per_revolution_road_input_that_fades():
    rt = RealtimeSuspension.from_values({"warmup": True})
    rt.on_ambient_temperature(-30.0)
    rt.on_speed(15.0)
    zr = np.array([o.road_height for o in run(rt, [0.0] * 2000)])  # 2 s at 1 kHz
    assert zr.min() < -1e-4  # the dip of the flattened tire
    dips = np.flatnonzero((zr[1:] < -1e-5) & (zr[:-1] >= -1e-5))
    period = np.median(np.diff(dips)) * 1e-3
    assert period == pytest.approx(2 * math.pi * 0.3774 / 15.0, rel=0.02)


def test_non_finite_values_are_dropped_and_counted():
    rt = RealtimeSuspension.from_values({"warmup": False})
    run(rt, [100.0] * 10)
    before = rt.stepper.physical
    assert rt.on_force(10 * MS, math.nan) is None
    assert rt.on_force(10 * MS, math.inf) is None
    assert not rt.on_road_height(math.nan)
    assert not rt.on_speed(-math.inf)
    assert not rt.on_actuator_force(math.nan)
    assert not rt.on_ambient_temperature(math.nan)
    assert rt.counters["non_finite"] == 6
    assert rt.stepper.physical == before
    out = rt.on_force(10 * MS, 100.0)
    assert all(math.isfinite(v) for v in (out.x1, out.x2, out.tire_force, out.strut_force))


def test_repeated_stamp_is_dropped():
    rt = RealtimeSuspension.from_values({"warmup": False})
    run(rt, [100.0] * 5)
    assert rt.on_force(4 * MS, 100.0) is None
    assert rt.counters["stamp_repeated"] == 1
    assert "repeats" in rt.last_problem


def test_stamp_going_back_resets_cleanly_as_a_looping_bag():
    rt = RealtimeSuspension.from_values({"warmup": False, "max_input_gap": 0.1})
    first = run(rt, [500.0] * 200)
    again = run(rt, [500.0] * 200)  # the same stamps again: a 0.2 s bag restarting
    assert rt.counters["stamp_backwards"] == 1 and rt.counters["stamp_late"] == 0
    assert [o.x1 for o in again] == [o.x1 for o in first]


def test_a_late_sample_is_dropped_and_the_run_goes_on_warm():
    """One sample two periods late (reordered by a logger): dropped and counted, the state and the
    tire's warm-up continue; the outputs equal a run that never had that sample."""
    values = load_params_file("normal") | {"warmup": True}
    rng = np.random.default_rng(3)
    force = rng.normal(0, 500, 3000)
    stamps = [k * 5 * MS for k in range(3000)]
    order = list(range(3000))
    order.remove(1500)
    order.insert(1502, 1500)  # sample 1500 logged after 1502: 10 ms behind it
    late, clean = RealtimeSuspension.from_values(values), RealtimeSuspension.from_values(values)
    for rt in (late, clean):
        rt.on_ambient_temperature(-30.0)
        rt.on_speed(20.0)
    got = [late.on_force(stamps[k], force[k]) for k in order]
    want = [clean.on_force(stamps[k], force[k]) for k in range(3000) if k != 1500]
    assert got[1502] is None and late.counters["stamp_late"] == 1 and late.counters["stamp_backwards"] == 0
    assert "10.000 ms before the previous one" in late.last_problem
    assert [o for o in got if o is not None] == want
    assert want[-1].tire_temperature_c > want[1499].tire_temperature_c > -30.0  # warming on, not reset


def test_a_step_back_longer_than_max_input_gap_is_a_loop():
    rt = RealtimeSuspension.from_values({"warmup": False, "max_input_gap": 0.5})
    run(rt, [500.0] * 700)  # 0.7 s
    assert rt.on_force(100 * MS, 500.0) is not None  # 0.6 s back: a restart
    assert rt.counters["stamp_backwards"] == 1 and rt.counters["stamp_late"] == 0
    assert rt.on_force(50 * MS, 500.0) is None  # then 50 ms back: late
    assert rt.counters["stamp_late"] == 1


def test_a_gap_is_counted_and_bridged_exactly():
    rt = RealtimeSuspension.from_values({"warmup": False, "max_input_gap": 0.1})
    run(rt, [1000.0] * 10)
    out = rt.on_force(10 * MS + 5_000_000_000, 1000.0)  # 5 s later
    assert rt.counters["gap"] == 1
    assert out.x1 == pytest.approx(1000.0 / 1.5e6, rel=1e-3)  # settled under the held force


@pytest.mark.parametrize(("value", "hint"), [(243.15, "kelvin"), (-80.0, "outside"), (75.0, "outside")])
def test_temperature_out_of_range_is_dropped(value, hint):
    rt = RealtimeSuspension.from_values({"warmup": True})
    assert not rt.on_ambient_temperature(value)
    assert rt.counters["temperature_out_of_range"] == 1
    assert hint in rt.last_problem
    assert rt.tire is None


def test_speed_out_of_range_is_dropped():
    rt = RealtimeSuspension()
    assert not rt.on_speed(-1.0)
    assert not rt.on_speed(150.0)
    assert rt.counters["speed_out_of_range"] == 2
    assert rt.speed == 0.0


def test_samples_before_any_temperature_are_counted_and_use_the_parameters():
    rt = RealtimeSuspension.from_values(load_params_file("adverse"))
    outs = run(rt, [0.0] * 3)
    assert rt.counters["no_temperature"] == 3
    assert outs[-1].tire_stiffness == 1.7e6


def test_parameter_change_keeps_the_motion():
    rt = RealtimeSuspension.from_values(load_params_file("adverse") | {"warmup": False})
    outs = run(rt, [1000.0] * 50)
    x_before = rt.stepper.physical
    rt.configure(*settings_from_values(load_params_file("normal") | {"warmup": False}).model)
    assert rt.stepper.physical == x_before
    nxt = rt.on_force(50 * MS, 1000.0)
    assert nxt.tire_stiffness == 1.5e6
    assert abs(nxt.x1 - outs[-1].x1) < 0.2 * abs(outs[-1].x1)


def test_invalid_parameters_are_refused_and_change_nothing():
    rt = RealtimeSuspension.from_values(load_params_file("adverse"))
    with pytest.raises(ParameterError, match="wheel_mass"):
        settings_from_values({"wheel_mass": -1.0})
    # Typed objects that are each valid, but whose warm-up laws cannot pass through k1 = 0:
    # configure refuses them (naming tire_damping) before it changes anything.
    zero_damping = replace(rt.base, tire_damping=0.0, wheel_mass=30.0)
    with pytest.raises(ParameterError, match="^tire_damping: 0 N"):
        rt.configure(zero_damping, WarmupParams.from_values(), RealtimeSettings(warmup=True))
    assert rt.base.wheel_mass == 25.0 and rt.use_warmup
    # with warm-up off no law runs: k1 = 0 is the seed's constant model, accepted
    rt.configure(zero_damping, WarmupParams.from_values(), RealtimeSettings(warmup=False))
    assert rt.base.tire_damping == 0.0 and not rt.use_warmup


def test_same_inputs_give_identical_outputs():
    def one():
        rt = RealtimeSuspension.from_values({"warmup": True})
        rt.on_ambient_temperature(-30.0)
        rt.on_speed(12.0)
        rng = np.random.default_rng(9)
        return [rt.on_force(k * MS, float(f)) for k, f in enumerate(rng.normal(0, 300, 1500))]

    assert one() == one()


events = st.lists(
    st.tuples(
        st.sampled_from(["force", "temp", "speed", "road", "act"]),
        st.integers(min_value=-5, max_value=50),
        st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e4, 1e4)),  # any float
    ),
    max_size=80,
)


@settings(max_examples=150, deadline=None)
@given(events)
def test_no_input_sequence_crashes_or_poisons_the_state(seq):
    rt = RealtimeSuspension.from_values({"warmup": True, "max_input_gap": 0.01})
    stamp = 0
    for kind, step, value in seq:
        if kind == "force":
            stamp += step * MS
            rt.on_force(stamp, value)
        elif kind == "temp":
            rt.on_ambient_temperature(value)
        elif kind == "speed":
            rt.on_speed(value)
        elif kind == "road":
            rt.on_road_height(value)
        else:
            rt.on_actuator_force(value)
    assert all(math.isfinite(v) for v in rt.stepper.physical)
    if rt.last_stamp_ns is not None:
        out = rt._output(rt.last_stamp_ns)
        assert all(math.isfinite(v) for v in (out.x1, out.x2, out.tire_force, out.strut_force))


def test_implausible_magnitudes_are_dropped():
    rt = RealtimeSuspension.from_values({"warmup": False})
    assert rt.on_force(0, 1e12) is None
    assert not rt.on_road_height(1e300)
    assert not rt.on_actuator_force(-1e9)
    assert rt.counters["value_out_of_range"] == 3


# --- stamp jumps of any size (issue 11 A1) -------------------------------------------------------

EPOCH_NS = 1_765_000_000_000_000_000  # a wall-clock stamp, as `ros2 topic pub` with `now` gives


def test_a_forward_jump_of_any_size_never_raises_and_restarts_the_tire_sensibly():
    """now, then sec=1000 (backwards: reset), then now again (forwards by ~1.8e9 s): the jump is
    counted, the car stood in between, so the tire has cooled to the air and the motion is at rest."""
    rt = RealtimeSuspension.from_values(load_params_file("normal"))
    rt.on_ambient_temperature(-30.0)
    rt.on_speed(25.0)
    warm = run(rt, [1000.0] * 50, dt_ns=10**9 // 5, t0=EPOCH_NS)[-1]  # 10 s of driving
    back = rt.on_force(1000 * 10**9, 1000.0)
    assert back is not None and rt.counters["stamp_backwards"] == 1
    for k in range(1, 600):  # warm the tire up again for 10 minutes after the reset
        rt.on_force(1000 * 10**9 + k * 10**9, 1000.0)
    hot = rt.on_force(1600 * 10**9, 1000.0).tire_temperature_c
    assert hot > -25.0
    jumped = rt.on_force(EPOCH_NS + 11 * 10**9, 1000.0)
    assert jumped is not None
    assert rt.counters["stamp_jump"] == 1
    assert "jumped forward" in rt.last_problem and "cooled" in rt.last_problem
    assert jumped.tire_temperature_c == pytest.approx(-30.0, abs=0.01)  # years later: at ambient
    assert (jumped.x1, jumped.x2, jumped.v1, jumped.v2) == (0.0, 0.0, 0.0, 0.0)
    nxt = rt.on_force(EPOCH_NS + 11 * 10**9 + MS, 1000.0)
    assert math.isfinite(nxt.x1) and nxt.x1 != 0.0  # integrating again
    assert warm.tire_temperature_c < hot


def test_one_glitched_stamp_far_ahead_is_undone_by_the_next_sample():
    """Found from outside (session 25): one sample stamped sec 2147483647 in a 200 Hz stream was a
    stamp_jump (state at rest) and the next a stamp_backwards (reset again). Now the next sample,
    back between the two, undoes the jump: every later output equals a run without that sample."""

    def drive(glitch: bool) -> tuple[RealtimeSuspension, dict[int, object]]:
        rt = RealtimeSuspension.from_values(load_params_file("normal"))
        rt.on_ambient_temperature(-20.0)
        rt.on_speed(15.0)
        forces = np.random.default_rng(1).normal(0.0, 500.0, 1200)
        outs = {}
        for k, force in enumerate(forces):
            if k == 600:
                if glitch:
                    assert rt.on_force((2**31 - 1) * 10**9, 100.0) is not None
                continue
            outs[k] = rt.on_force(EPOCH_NS + k * 5 * MS, float(force))
        return rt, outs

    clean, expected = drive(False)
    rt, got = drive(True)
    assert rt.counters["stamp_jump"] == 1 and rt.counters["stamp_glitch"] == 1
    assert rt.counters["stamp_backwards"] == 0, rt.counters
    assert "glitched stamp, undone" in rt.last_problem
    assert all(got[k] == expected[k] for k in expected)  # the state, the tire and every output exact
    # a real jump (a new drive in the same stream) stays one: the sample after it confirms it
    later = EPOCH_NS + 3 * 3600 * 10**9
    rt.on_force(later, 100.0)
    rt.on_force(later + 5 * MS, 100.0)
    assert rt.counters["stamp_jump"] == 2 and rt.counters["stamp_glitch"] == 1
    back = rt.on_force(later - 3600 * 10**9, 100.0)  # long after, back before it: a reset as before
    assert back is not None and rt.counters["stamp_backwards"] == 1


@pytest.mark.parametrize("jump_s", [0.6, 30.0, 1800.0, 3 * 3600.0, 1e7, 1e9, 2.1e9])
def test_forward_jumps_from_seconds_to_centuries_are_handled(jump_s):
    """Shorter than tau_parked (1 h): a gap, bridged exactly, the tire still warm; longer: a jump."""
    rt = RealtimeSuspension.from_values(load_params_file("normal") | {"max_input_gap": 0.5})
    rt.on_ambient_temperature(-10.0)
    rt.on_speed(20.0)
    run(rt, [500.0] * 20, dt_ns=MS)
    out = rt.on_force(19 * MS + int(jump_s * 1e9), 500.0)
    assert out is not None and all(math.isfinite(v) for v in (out.x1, out.x2, out.tire_stiffness))
    if jump_s < 3600.0:
        assert rt.counters["gap"] == 1 and rt.counters["stamp_jump"] == 0
    else:
        assert rt.counters["stamp_jump"] == 1 and rt.counters["gap"] == 0
        assert out.tire_temperature_c == pytest.approx(-10.0, abs=0.5)


@pytest.mark.parametrize("stamp_s", [-5.0, -1e-9, 2.0**31, 1e12])
def test_a_stamp_no_output_can_carry_is_dropped_and_the_state_goes_on(stamp_s):
    """Before 1970 or from 2038 on (a header's int32 seconds, a bag's unsigned log time)."""
    rt = RealtimeSuspension.from_values(load_params_file("normal"))
    rt.on_ambient_temperature(-10.0)
    run(rt, [500.0] * 20, dt_ns=MS)
    before = (np.array(rt.stepper.state), rt.last_stamp_ns, rt.tire.temperature_c)
    assert rt.on_force(int(stamp_s * 1e9), 500.0) is None
    assert rt.counters["stamp_out_of_range"] == 1 and "outside 1970 to 2038" in rt.last_problem
    assert rt.counters["stamp_backwards"] == 0 and rt.counters["stamp_jump"] == 0
    np.testing.assert_array_equal(rt.stepper.state, before[0])
    assert (rt.last_stamp_ns, rt.tire.temperature_c) == before[1:]
    assert rt.on_force(20 * MS, 500.0) is not None


# --- what tire_stiffness and tire_damping mean while warm-up runs (issue 11 A9) ------------------


def test_with_warmup_on_the_set_tire_constants_scale_the_law():
    """normal reference: c1 = tire_stiffness at +20 degC / 0.24 MPa; the cold start is scaled too."""
    base = RealtimeSuspension.from_values(load_params_file("normal"))
    normal = load_params_file("normal")
    stiff = RealtimeSuspension.from_values(normal | {"tire_stiffness": 3e6, "tire_damping": 20.0})
    for rt in (base, stiff):
        rt.on_ambient_temperature(-30.0)
    a, b = base.on_force(0, 0.0), stiff.on_force(0, 0.0)
    assert a.tire_stiffness == pytest.approx(1.7e6, rel=1e-4)  # the seed's cold tire
    assert b.tire_stiffness == pytest.approx(1.7e6 * 2.0, rel=1e-4)  # the same law, twice the level
    assert b.tire_damping == pytest.approx(a.tire_damping * 2.0, rel=1e-9)
    # at the reference state itself the law gives the set value exactly
    warm = RealtimeSuspension.from_values(normal | {"tire_stiffness": 3e6, "soak_hours": 0.0})
    warm.on_ambient_temperature(20.0)
    assert warm.on_force(0, 0.0).tire_stiffness == pytest.approx(3e6, rel=1e-9)


def test_the_adverse_preset_states_its_constants_at_the_cold_state():
    """adverse.yaml: tire_reference_state adverse, so its 1.7e6 N/m is the cold start's c1."""
    values = load_params_file("adverse")
    assert values["tire_reference_state"] == "adverse"
    rt = RealtimeSuspension.from_values(values)
    rt.on_ambient_temperature(-30.0)
    assert rt.on_force(0, 0.0).tire_stiffness == pytest.approx(1.7e6, rel=1e-4)
    changed = RealtimeSuspension.from_values(values | {"tire_stiffness": 1.9e6})
    changed.on_ambient_temperature(-30.0)
    assert changed.on_force(0, 0.0).tire_stiffness == pytest.approx(1.9e6, rel=1e-4)
