"""suspension_node on bad input (real rclpy, in process): each case rejected or handled as the
README states, counted, shown in /diagnostics; the node stays up and its outputs stay finite."""

from __future__ import annotations

import math

import pytest

rclpy = pytest.importorskip("rclpy")

from node_helpers import Harness, diag_values  # noqa: E402

from tire_start_ros.config.params_file import load_params_file  # noqa: E402

MS = 1_000_000
T0 = 10_000_000_000


pytestmark = pytest.mark.usefixtures("ros_context")


@pytest.fixture
def h():
    harness = Harness({**load_params_file("adverse"), "stale_timeout": 0.3, "max_input_gap": 0.5})
    yield harness
    harness.close()


def _counters(h) -> dict[str, int]:
    return dict(h.node.model.counters)


def test_stale_inputs_reported_before_anything_arrives_and_when_force_stops(h):
    status, values = diag_values(h.next_diagnostics(), ": inputs")
    assert status.level == b"\x01"  # WARN
    assert "no wheel/force yet" in status.message and "no ambient/temperature yet" in status.message
    h.temperature(-5.0)
    h.forces([(T0 + k * MS, 500.0) for k in range(20)])
    h.wait(lambda: h.node.accepted == 20, what="20 samples")
    # force stops: after stale_timeout (0.3 s) the inputs status says so
    h.wait(lambda: h.got["diagnostics"] and "wheel/force stopped" in
           diag_values(h.got["diagnostics"][-1], ": inputs")[0].message, timeout=5.0, what="stale force")
    status, values = diag_values(h.got["diagnostics"][-1], ": inputs")
    assert status.level == b"\x01"
    assert "wheel/force stopped" in values["stale"]
    assert values["wheel/force received"] == "20"


def test_nan_inf_repeated_gap_and_backwards_stamps(h):
    h.temperature(-10.0)
    h.wait(lambda: h.node.model.ambient_c == -10.0, what="temperature")
    h.forces([(T0 + k * MS, 1000.0) for k in range(50)])
    h.wait(lambda: h.node.accepted == 50, what="50 samples")
    x1_before = h.node.last_output.x1
    assert x1_before > 1e-4

    h.forces([(T0 + 50 * MS, math.nan), (T0 + 51 * MS, math.inf), (T0 + 52 * MS, -math.inf)])
    assert _counters(h)["non_finite"] == 3
    assert h.node.accepted == 50  # dropped, the state untouched
    assert math.isfinite(h.node.model.stepper.physical[0])

    if "value_out_of_range" in h.node.model.counters:  # a force no car produces (unit error)
        h.forces([(T0 + 53 * MS, 1e9)])
        assert _counters(h)["value_out_of_range"] == 1
        assert h.node.accepted == 50

    h.forces([(T0 + 49 * MS, 1000.0)])  # repeats the last accepted stamp
    assert _counters(h)["stamp_repeated"] == 1
    assert h.node.accepted == 50

    h.forces([(T0 + 47 * MS, 1000.0)])  # 2 ms late (reordered): dropped, no reset
    assert _counters(h)["stamp_late"] == 1 and _counters(h)["stamp_backwards"] == 0
    assert h.node.accepted == 50 and h.node.last_output.stamp_ns == T0 + 49 * MS

    h.forces([(T0 + 2000 * MS, 1000.0)])  # 1.95 s gap > max_input_gap 0.5 s: advanced, counted
    assert _counters(h)["gap"] == 1
    assert h.node.accepted == 51
    assert h.node.last_output.stamp_ns == T0 + 2000 * MS

    # a bag restarting in a loop: stamps jump back; the state resets cleanly to rest
    h.forces([(T0, 1000.0)])
    assert _counters(h)["stamp_backwards"] == 1
    out = h.node.last_output
    assert out.stamp_ns == T0 and out.x1 == 0.0 and out.x2 == 0.0
    assert h.node.model.ambient_c == -10.0  # the held ambient survives the reset
    h.forces([(T0 + k * MS, 1000.0) for k in range(1, 20)])
    h.wait(lambda: h.node.accepted == 71, what="new run")
    h.settle_outputs(71, "tire/damping")
    x1 = [m.data for m in h.got["suspension/x1"]]
    assert x1[51] == 0.0 and all(math.isfinite(v) for v in x1)
    assert all(math.isfinite(m.wrench.force.z) for m in h.got["suspension/tire_wrench"])
    # /diagnostics shows the counts and the last problem
    status, values = diag_values(h.next_diagnostics(), ": samples")
    assert values["non_finite"] == "3" and values["stamp_repeated"] == "1"
    assert values["stamp_backwards"] == "1" and values["gap"] == "1" and values["stamp_late"] == "1"
    assert "went back" in values["last problem"]


def test_bad_temperature_speed_and_held_inputs(h):
    h.temperature(293.15)  # kelvin on a degC topic
    h.wait(lambda: _counters(h)["temperature_out_of_range"] == 1, what="kelvin rejection")
    assert h.node.model.ambient_c is None
    assert "kelvin" in h.node.model.last_problem
    h.temperature(math.nan)
    h.value("vehicle/speed", 250.0)
    h.value("vehicle/speed", math.inf)
    h.value("road/height", math.nan)
    h.value("suspension/actuator_force", math.inf)
    h.wait(lambda: _counters(h)["non_finite"] == 4 and _counters(h)["speed_out_of_range"] == 1,
           what="rejections")
    m = h.node.model
    assert (m.speed, m.road_height, m.actuator_force) == (0.0, 0.0, 0.0)
    # forces before any valid temperature: integrated with the parameters' c1, counted
    h.forces([(T0 + k * MS, 1000.0) for k in range(10)])
    h.wait(lambda: h.node.accepted == 10, what="samples")
    assert _counters(h)["no_temperature"] == 10
    h.settle_outputs(10, "tire/damping")
    assert {x.data for x in h.got["tire/stiffness"]} == {1.7e6}
    status, values = diag_values(h.next_diagnostics(), ": samples")
    assert values["temperature_out_of_range"] == "1" and values["speed_out_of_range"] == "1"
    assert values["no_temperature"] == "10"
    inputs, _ = diag_values(h.got["diagnostics"][-1], ": inputs")
    assert "no ambient/temperature yet" in inputs.message
    # a valid temperature afterwards starts the warm-up model
    h.temperature(-30.0)
    h.wait(lambda: m.ambient_c == -30.0, what="valid temperature")
    h.forces([(T0 + k * MS, 1000.0) for k in range(10, 20)])
    h.settle_outputs(20, "tire/damping")
    assert all(math.isfinite(x.data) for x in h.got["suspension/x1"])


@pytest.mark.parametrize("offset_s", [-100, 3600])
def test_stamps_far_from_the_node_clock_are_another_clock_not_overload(h, offset_s):
    """A bag played without --clock: every stamp 100 s old. More than the input queue could ever
    hold, so it is a clock offset (WARN saying so), not "falling behind" overload. Stamps an hour
    ahead too (found from outside: stamps of sec 2147483646 left the timing OK with "lag
    -349358747221.924 ms"; only stamps behind the clock were called another clock)."""
    import time

    h.temperature(-5.0)
    first = time.time_ns() + offset_s * 10**9
    side = "behind" if offset_s < 0 else "ahead of"
    messages = []
    for k in range(6):  # a batch in each diagnostics period
        h.forces([(first + (40 * k + j) * 5 * MS, 500.0) for j in range(40)])
        status, values = diag_values(h.next_diagnostics(), ": timing")
        messages.append(status.message)
        if f"{side} the node's clock" in status.message:
            break
    assert status.level == b"\x01" and values["overloaded"] == "no", messages
    assert not any("falling behind" in m for m in messages)
    if offset_s < 0:
        assert "behind the node's clock, more than its input queue holds" in status.message, messages
        assert "another clock, not overload" in status.message
    else:
        assert "s ahead of the node's clock: another clock" in status.message, messages
        assert float(values["max lag in period (ms)"]) < -3.5e6, values


def test_a_batch_split_across_periods_is_still_a_clock_offset():
    """The queue's length is judged at the stamps' rate, not at what one period happened to catch:
    a period that saw 5 samples of a 200 Hz stream (2.5 Hz over its 2 s) could 'hold' 2000 s of
    lag at depth 5000, so 100 s old stamps used to read as "falling behind" (CI, loaded machine)."""
    import time

    from tire_start_ros.config.settings import settings_from_values
    from tire_start_ros.node.diagnostics import NodeStatistics
    from tire_start_ros.runtime.realtime import RealtimeSuspension

    settings = settings_from_values(load_params_file("adverse"))
    model = RealtimeSuspension(*settings.model)
    model.on_ambient_temperature(-5.0)
    stats = NodeStatistics(("wheel/force", "ambient/temperature"))
    lag = 100 * 10**9
    stamp = T0

    def period(n: int, seconds: float):
        nonlocal stamp
        stats.last_report = time.monotonic() - seconds
        for _ in range(n):
            stats.message("wheel/force")
            assert model.on_force(stamp, 500.0) is not None
            stats.sample(lag)
            stamp += 5 * MS
        return diag_values(stats.build("/suspension_node", model, None, decimation=1, stale_timeout=1.0,
                                       max_lag_ns=100 * MS, sim_time=False, input_depth=5000), ": timing")

    period(40, 0.2)
    status, values = period(5, 2.0)  # 2.5 Hz arriving, 200 Hz in stamp time
    assert "another clock, not overload" in status.message and "at 200 Hz" in status.message, status.message
    assert values["overloaded"] == "no"
