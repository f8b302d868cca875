"""suspension_node in process (real rclpy): the same numbers as the offline model, to 1e-9.

The node and a test node spin in one executor; inputs go out over DDS with reliable QoS.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from node_helpers import Harness, diag_values, stamp_of  # noqa: E402

from tire_start_ros.config.params_file import load_model_params, load_params_file  # noqa: E402
from tire_start_ros.model.simulate import simulate  # noqa: E402
from tire_start_ros.runtime.realtime import RealtimeSuspension  # noqa: E402

MS = 1_000_000
T0 = 5_000_000_000  # first stamp, 5 s of sim time


pytestmark = pytest.mark.usefixtures("ros_context")


def _forces(n: int, start: int = 0) -> list[float]:
    return [0.0 if k < 5 else 1000.0 + 300.0 * math.sin(0.05 * k) for k in range(start, start + n)]


def test_step_force_matches_offline_simulate_state_space():
    """warmup false: a 1 kN step, x1/x2 against simulate(method='state-space') on the same grid."""
    values = {**load_params_file("adverse"), "warmup": False}
    h = Harness(values)
    try:
        n = 300
        u = np.zeros(n)
        u[10:] = 1000.0
        h.forces([(T0 + k * MS, u[k]) for k in range(n)])
        h.settle_outputs(n, "tire/damping")
        x1 = np.array([m.data for m in h.got["suspension/x1"]])
        x2 = np.array([m.data for m in h.got["suspension/x2"]])
        ref = simulate(load_model_params("adverse"), 1e-3, u, method="state-space")
        assert len(x1) == n
        assert np.max(np.abs(x1 - ref[:, 0])) <= 1e-9
        assert np.max(np.abs(x2 - ref[:, 1])) <= 1e-9
        assert np.max(np.abs(ref[:, 0])) > 1e-4  # the step moved the wheel
        assert {m.data for m in h.got["tire/stiffness"]} == {1.7e6}
        # without warm-up the ambient temperature is not needed: not counted, not a warning (found
        # from outside: every sample counted as no_temperature and /diagnostics WARN)
        assert h.node.model.counters["no_temperature"] == 0
        inputs, _ = diag_values(h.next_diagnostics(), ": inputs")
        assert "ambient" not in inputs.message, inputs.message
    finally:
        h.close()


def test_sim_time_run_matches_realtime_suspension_offline():
    """use_sim_time with /clock, warm-up on, held speed, road height and actuator force:
    every published x1, x2 (and c1, k1, tire temperature) equals RealtimeSuspension fed the same."""
    values = {**load_params_file("adverse"), "coefficient_update_period": 0.0}
    h = Harness(values, sim_time=True)
    offline = RealtimeSuspension.from_values(values)
    stamps: list[int] = []
    forces: list[float] = []
    try:
        h.clock(T0 - MS)
        h.temperature(-30.0, T0 - MS)
        h.wait(lambda: h.node.model.ambient_c == -30.0, what="ambient temperature")
        offline.on_ambient_temperature(-30.0)
        # phase 1: forces only; dt varies (1 ms and 2 ms)
        f1 = _forces(150)
        s1 = [T0 + k * MS + (k // 50) * k * MS for k in range(150)]
        for s in s1:
            h.clock(s)
        h.forces(list(zip(s1, f1, strict=True)))
        stamps += s1
        forces += f1
        expected = [offline.on_force(s, f) for s, f in zip(s1, f1, strict=True)]
        # held inputs change between force samples
        h.value("vehicle/speed", 20.0)
        h.value("road/height", 0.01)
        h.value("suspension/actuator_force", -50.0)
        m = h.node.model
        h.wait(lambda: (m.speed, m.road_height, m.actuator_force) == (20.0, 0.01, -50.0), what="held inputs")
        offline.on_speed(20.0)
        offline.on_road_height(0.01)
        offline.on_actuator_force(-50.0)
        f2 = _forces(150, 150)
        s2 = [s1[-1] + (k + 1) * MS for k in range(150)]
        h.forces(list(zip(s2, f2, strict=True)))
        stamps += s2
        forces += f2
        expected += [offline.on_force(s, f) for s, f in zip(s2, f2, strict=True)]
        n = len(stamps)
        h.settle_outputs(n, "tire/damping")
        got = {t: [getattr(mm, "data", None) for mm in h.got[t]] for t in
               ("suspension/x1", "suspension/x2", "tire/stiffness", "tire/damping")}
        assert len(got["suspension/x1"]) == n
        for k, e in enumerate(expected):
            assert abs(got["suspension/x1"][k] - e.x1) <= 1e-9
            assert abs(got["suspension/x2"][k] - e.x2) <= 1e-9
            assert got["tire/stiffness"][k] == pytest.approx(e.tire_stiffness, rel=1e-12)
            assert got["tire/damping"][k] == pytest.approx(e.tire_damping, rel=1e-12)
        temps = [mm.temperature for mm in h.got["tire/temperature"]]
        assert temps == pytest.approx([e.tire_temperature_c for e in expected], abs=1e-9)
        wrench_stamps = [mm.header.stamp.sec * 10**9 + mm.header.stamp.nanosec
                         for mm in h.got["suspension/tire_wrench"]]
        assert wrench_stamps == stamps  # outputs carry the sample stamp
        strut = [mm.wrench.force.z for mm in h.got["suspension/strut_wrench"]]
        assert strut == pytest.approx([e.strut_force for e in expected], abs=1e-6)
        pressure = [mm.fluid_pressure for mm in h.got["tire/pressure"]]
        assert pressure == pytest.approx([e.tire_pressure_pa for e in expected], abs=1e-6)
        assert max(abs(v) for v in got["suspension/x1"]) > 1e-4
        # the real-time lag follows the sim clock, the clock is reported as sim
        _, timing = diag_values(h.next_diagnostics(), ": timing")
        assert timing["clock"] == "sim (/clock)"
    finally:
        h.close()


def test_cold_start_stiffness_moves_from_adverse_towards_normal():
    """-30 degC, 10 h soak, 30 m/s: tire/stiffness starts at the adverse 1.7e6 and falls towards 1.5e6
    while tire/temperature rises."""
    values = {**load_params_file("adverse"), "coefficient_update_period": 0.0, "max_input_gap": 10.0,
              "soak_hours": 10.0}
    h = Harness(values)
    try:
        h.temperature(-30.0)
        h.value("vehicle/speed", 30.0)
        h.wait(lambda: h.node.model.ambient_c == -30.0 and h.node.model.speed == 30.0, what="inputs")
        n = 301
        h.forces([(T0 + k * 1_000_000_000, 1000.0) for k in range(n)])  # 300 s of stamp time
        h.settle_outputs(n, "tire/damping")
        c1 = [m.data for m in h.got["tire/stiffness"]]
        k1 = [m.data for m in h.got["tire/damping"]]
        temp = [m.temperature for m in h.got["tire/temperature"]]
        assert c1[0] == pytest.approx(1.7e6, rel=1e-3)
        assert k1[0] == pytest.approx(12.0, rel=1e-3)
        assert temp[0] == pytest.approx(-30.0, abs=0.1)
        assert all(b <= a for a, b in zip(c1[:-1], c1[1:], strict=True))  # monotonic towards normal
        assert 1.5e6 < c1[-1] < 1.7e6 - 5e4
        assert k1[-1] < k1[0]
        assert temp[-1] > temp[0] + 10.0
        # A diagnostics message published while the last samples were still being processed can
        # arrive after them (seen under load: c1 of a few samples before the last): the next ones
        # report the settled state.
        for _ in range(3):
            _, tire = diag_values(h.next_diagnostics(), ": tire")
            if float(tire["c1 tire_stiffness (N/m)"]) == pytest.approx(c1[-1], rel=1e-5):
                break
        assert tire["warmup"] == "on"
        assert float(tire["c1 tire_stiffness (N/m)"]) == pytest.approx(c1[-1], rel=1e-5)
    finally:
        h.close()


def test_output_decimation_and_warmup_switch():
    """output_decimation 5 publishes every 5th sample; warmup false keeps c1 at tire_stiffness."""
    h = Harness({**load_params_file("adverse"), "output_decimation": 5, "warmup": False})
    try:
        h.temperature(-30.0)
        h.wait(lambda: h.node.model.ambient_c == -30.0, what="temperature")
        h.forces([(T0 + k * MS, 100.0) for k in range(50)])
        h.wait(lambda: h.node.accepted == 50, what="50 samples")
        h.settle_outputs(10, "tire/damping")
        offline = RealtimeSuspension.from_values({**load_params_file("adverse"), "warmup": False})
        offline.on_ambient_temperature(-30.0)
        expected = [offline.on_force(T0 + k * MS, 100.0) for k in range(50)][::5]
        stamps = [stamp_of(m) for m in h.got["suspension/tire_wrench"]]
        assert stamps == [e.stamp_ns for e in expected]
        assert [m.data for m in h.got["suspension/x1"]] == pytest.approx([e.x1 for e in expected], abs=1e-12)
        assert {m.data for m in h.got["tire/stiffness"]} == {1.7e6}
        # at run time: every sample again
        from rclpy.parameter import Parameter

        result = h.node.set_parameters([Parameter("output_decimation", value=1)])[0]
        assert result.successful
        h.forces([(T0 + (50 + k) * MS, 100.0) for k in range(10)])
        h.settle_outputs(20)
        assert len(h.got["suspension/x1"]) == 20
    finally:
        h.close()


def test_local_parameter_refusals_name_the_parameter():
    from rclpy.parameter import Parameter

    h = Harness({})
    try:
        cases = {"tire_stiffness": -1.0, "wheel_mass": 0.0, "soak_hours": "ten", "input_qos": "fast",
                 "record": "/tmp/x", "output_decimation": 0}
        for name, value in cases.items():
            r = h.node.set_parameters([Parameter(name, value=value)])[0]
            assert not r.successful, name
            assert name in r.reason, (name, r.reason)
        assert h.node.get_parameter("tire_stiffness").value == 1.5e6
        # an integer for a double is accepted (ParamSpec.check converts it)
        r = h.node.set_parameters([Parameter("soak_hours", value=12)])[0]
        assert r.successful, r.reason
        assert h.node.model.settings.soak_hours == 12.0
    finally:
        h.close()


def test_stamp_jumps_forwards_and_backwards_never_stop_the_node():
    """Issue 11 A1: ambient, then wheel/force stamped now, {sec: 1000}, now again: the node goes
    on, counts the backwards reset and the forward jump, says so on /diagnostics, and the tire has
    cooled to the air over the jump."""
    import time

    h = Harness({**load_params_file("normal")})
    try:
        h.temperature(-30.0)
        h.wait(lambda: h.node.model.ambient_c == -30.0, what="ambient temperature")
        now = time.time_ns()
        h.forces([(now, 800.0)])
        h.forces([(1000 * 1_000_000_000, 800.0)])
        h.forces([(now + MS, 800.0), (now + 2 * MS, 800.0)])
        h.settle_outputs(4)
        counters = h.node.model.counters
        assert counters["stamp_backwards"] == 1 and counters["stamp_jump"] == 1
        _, samples = diag_values(h.next_diagnostics(), ": samples")
        assert samples["stamp_jump"] == "1" and samples["stamp_backwards"] == "1"
        assert "jumped forward" in samples["last problem"]
        stamps = [stamp_of(m) for m in h.got["suspension/tire_wrench"]]
        assert stamps == [now, 1000 * 1_000_000_000, now + MS, now + 2 * MS]
        assert all(math.isfinite(m.data) for m in h.got["suspension/x1"])
        assert h.got["tire/temperature"][-1].temperature == pytest.approx(-30.0, abs=0.01)
    finally:
        h.close()


def test_state_topic_and_tire_state_at_its_own_rate():
    """suspension/state (JointState) per sample, stamped, equal to x1/x2; tire/* at 20 Hz of stamps."""
    h = Harness({**load_params_file("adverse"), "tire_state_rate": 20.0})
    try:
        h.temperature(-30.0)
        h.wait(lambda: h.node.model.ambient_c == -30.0, what="ambient temperature")
        n = 200  # 0.2 s at 1 kHz
        h.forces([(T0 + k * MS, 1000.0 * (k > 3)) for k in range(n)])
        h.settle_outputs(n, "suspension/state")
        states = h.got["suspension/state"]
        assert [stamp_of(s) for s in states] == [T0 + k * MS for k in range(n)]
        assert all(list(s.name) == ["wheel", "body"] for s in states)
        assert [s.position[0] for s in states] == [m.data for m in h.got["suspension/x1"]]
        assert [s.position[1] for s in states] == [m.data for m in h.got["suspension/x2"]]
        assert [s.effort[1] for s in states] == [m.wrench.force.z for m in h.got["suspension/strut_wrench"]]
        h.settle_outputs(4, "tire/damping")
        assert [stamp_of(m) for m in h.got["tire/temperature"]] == [T0 + k * 50 * MS for k in range(4)]
        assert len(h.got["tire/stiffness"]) == 4
    finally:
        h.close()


def test_a_set_tire_stiffness_takes_effect_with_warmup_on():
    """Issue 11 A9: tire_stiffness 3e6 (normal reference) publishes 2x the law, not the law's 1.7e6;
    set at run time it changes the published c1 at once."""
    from rclpy.parameter import Parameter

    h = Harness({**load_params_file("normal"), "tire_stiffness": 3e6, "coefficient_update_period": 0.0})
    try:
        h.temperature(-30.0)
        h.wait(lambda: h.node.model.ambient_c == -30.0, what="ambient temperature")
        h.forces([(T0 + k * MS, 0.0) for k in range(5)])
        h.settle_outputs(5, "tire/stiffness")
        assert h.got["tire/stiffness"][-1].data == pytest.approx(3.4e6, rel=1e-3)
        assert h.node.set_parameters([Parameter("tire_stiffness", value=1.5e6)])[0].successful
        h.forces([(T0 + (5 + k) * MS, 0.0) for k in range(5)])
        h.settle_outputs(10, "tire/stiffness")
        assert h.got["tire/stiffness"][-1].data == pytest.approx(1.7e6, rel=1e-3)
    finally:
        h.close()


def test_diagnostics_carry_the_fully_qualified_node_name():
    """Issue 11 A5: nodes in /a and /b publish distinguishable status names and hardware ids."""
    from tire_start_ros.node.suspension_node import SuspensionNode

    nodes = [SuspensionNode(namespace=ns) for ns in ("/a", "/b")]
    try:
        names = [{(s.name, s.hardware_id) for s in node.diagnostics().status} for node in nodes]
        assert ("/a/suspension_node: inputs", "/a/suspension_node") in names[0]
        assert ("/b/suspension_node: timing", "/b/suspension_node") in names[1]
        assert not {n for n, _ in names[0]} & {n for n, _ in names[1]}
    finally:
        for node in nodes:
            node.close()
            node.destroy_node()


def test_a_callback_whose_context_shuts_down_midway_ends_quietly():
    """rclpy's signal handler shuts the context down from its own thread: a wheel-force callback that
    found the context ok can fail to publish a moment later. Registered callbacks are guarded: that
    RCLError ends the callback quietly (it was fatal under the EventsExecutor), any other propagates."""
    from rclpy._rclpy_pybind11 import RCLError

    from tire_start_ros.bags import cdr
    from tire_start_ros.node.suspension_node import SuspensionNode

    context = rclpy.Context()
    rclpy.init(context=context)
    node = SuspensionNode(context=context, namespace="/shutdown_midway")
    try:
        on_force = node._guarded(node._on_force)  # noqa: SLF001 - the wrapper the subscriptions get
        on_force(cdr.wrench_stamped(T0, 500.0))
        on_force(cdr.wrench_stamped(T0 + MS, 500.0))
        assert node.stats.published == 2
        context.shutdown()
        node._context_ok = lambda: True  # the callback's own check passed just before the shutdown
        with pytest.raises(RCLError):
            node._on_force(cdr.wrench_stamped(T0 + 2 * MS, 500.0))  # unguarded: what used to escape
        assert on_force(cdr.wrench_stamped(T0 + 3 * MS, 500.0)) is None  # guarded: quiet
    finally:
        node.close()
        node.destroy_node()
        context.try_shutdown()


def test_an_exception_in_a_callback_is_logged_counted_and_the_node_goes_on():
    """An input no check foresaw (found from outside: a tire_size the node accepted and could not
    parse at the next temperature) must not kill the node: the guarded callback logs and counts it,
    /diagnostics shows it as an ERROR of the samples status, and the next messages are processed."""
    h = Harness({**load_params_file("adverse")})
    try:
        model = h.node.model
        real = model.on_ambient_temperature

        def broken(value: float) -> bool:
            raise ValueError("a value no check foresaw")

        model.on_ambient_temperature = broken  # the node's callback calls this for every temperature
        h.temperature(-30.0)
        h.wait(lambda: h.node.stats.callback_errors == 1, what="the failed callback to be counted")
        status, values = diag_values(h.next_diagnostics(), ": samples")
        assert status.level == b"\x02" and "callbacks failed" in status.message, status.message
        assert "a value no check foresaw" in status.message and values["callback errors"] == "1"
        model.on_ambient_temperature = real
        h.temperature(-30.0)
        h.wait(lambda: model.ambient_c == -30.0, what="the next temperature")
        h.forces([(T0 + k * MS, 500.0) for k in range(20)])
        h.settle_outputs(20)
        assert h.node.stats.callback_errors == 1
    finally:
        h.close()


def test_unstamped_samples_under_a_stopped_sim_clock_say_why_they_are_dropped():
    """use_sim_time, /clock not advancing, header.stamp 0 (found from outside): each sample takes the
    same node time, so all but the first are stamp_repeated; the reason names the clock."""
    h = Harness({**load_params_file("adverse")}, sim_time=True)
    try:
        h.clock(T0)
        h.temperature(-30.0, T0)
        h.wait(lambda: h.node.model.ambient_c == -30.0 and h.node._now_ns() == T0,  # noqa: SLF001
               what="the sim clock")
        h.forces([(0, 500.0) for _ in range(5)])
        assert h.node.stats.unstamped == 5 and h.node.model.counters["stamp_repeated"] == 4
        assert "took the node clock, which has not advanced" in h.node.model.last_problem
        assert "/clock is slower than the samples or stopped" in h.node.model.last_problem
    finally:
        h.close()


def test_an_unknown_parameter_is_refused_in_the_nodes_own_name():
    """Found from outside: a corner named /front_left/corner_fl was told "suspension_node has no
    parameter 'preset'"; the reason now carries the node's fully qualified name."""
    from rclpy.exceptions import ParameterNotDeclaredException
    from rclpy.parameter import Parameter

    from tire_start_ros.node.suspension_node import SuspensionNode

    node = SuspensionNode(namespace="/front_left")
    try:
        with pytest.raises(ParameterNotDeclaredException,
                           match="^/front_left/suspension_node has no parameter 'preset'"):
            node.set_parameters([Parameter("preset", value="normal")])
    finally:
        node.close()
        node.destroy_node()


def test_a_start_up_value_the_node_does_not_have_is_named_not_dropped_silently():
    """Found from outside: `tire_dampning: 12.0` in a parameter file left k1 at its default of 10
    without a word (rclpy ignores undeclared overrides). The node lists what it ignored and keeps
    the values it does have."""
    from rclpy.parameter import Parameter

    from tire_start_ros.node.suspension_node import SuspensionNode

    node = SuspensionNode(namespace="/typo", parameter_overrides=[
        Parameter("tire_dampning", value=12.0), Parameter("tire_stiffness", value=1.6e6),
        Parameter("use_sim_time", value=False)])
    try:
        assert node.ignored_parameters == ["tire_dampning"]  # use_sim_time is rclpy's own: declared
        assert node.model.base.c1 == 1.6e6
    finally:
        node.close()
        node.destroy_node()
    plain = SuspensionNode(namespace="/no_typo")
    try:
        assert plain.ignored_parameters == []
    finally:
        plain.close()
        plain.destroy_node()
