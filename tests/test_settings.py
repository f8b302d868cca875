"""Typed settings: each value checked once, the node validates then applies, no throw-away model."""

from __future__ import annotations

from collections import Counter

import pytest

from tire_start_ros.config.settings import NodeSettings, RealtimeSettings, settings_from_values
from tire_start_ros.core.errors import ParameterError
from tire_start_ros.core.specs import ParamSpec
from tire_start_ros.runtime.realtime import RealtimeSuspension


@pytest.fixture
def checks(monkeypatch) -> Counter:
    """Every (parameter, value) that ParamSpec.check sees, counted (the real check still runs)."""
    seen: Counter = Counter()
    real = ParamSpec.check

    def counting(self, value):
        seen[(self.name, repr(value))] += 1
        return real(self, value)

    monkeypatch.setattr(ParamSpec, "check", counting)
    return seen


def test_each_value_is_checked_once(checks):
    s = settings_from_values({"tire_stiffness": 1.6e6, "tire_damping": 12.0, "output_depth": 20})
    assert checks[("tire_stiffness", "1600000.0")] == 1
    assert max(checks.values()) == 1, [k for k, n in checks.items() if n > 1]
    # the warm-up laws are scaled through the given c1, k1 once, there (the model does not again)
    assert s.warmup.normal_tire_stiffness == 1.6e6 and s.warmup.normal_tire_damping == 12.0
    checks.clear()
    model = RealtimeSuspension(*s.model)
    assert not checks and model.warm_params is s.warmup


def test_each_part_gets_its_own_typed_settings():
    s = settings_from_values({"input_qos": "best_effort", "soak_hours": 3, "frame_id": "w"})
    assert s.node == NodeSettings(input_qos="best_effort", frame_id="w")
    assert s.realtime == RealtimeSettings(soak_hours=3.0)
    params, warmup, realtime = s.model  # what the model is given: no QoS, no executor, no bag
    model = RealtimeSuspension(params, warmup, realtime)
    assert model.settings.soak_hours == 3.0 and not hasattr(model, "values")
    with pytest.raises(ParameterError, match="input_qos"):
        settings_from_values({"input_qos": "fast"})
    with pytest.raises(ParameterError, match="output_decimation"):
        RealtimeSettings.from_values({"output_decimation": 0})


def test_the_node_validates_once_then_applies_without_a_throwaway_model(monkeypatch):
    pytest.importorskip("rclpy")
    from node_helpers import Harness
    from rclpy.parameter import Parameter

    import tire_start_ros.node.parameters as node_parameters

    models, builds = [], []
    real_init = RealtimeSuspension.__init__

    def counting_init(self, *args, **kwargs):
        models.append(self)
        real_init(self, *args, **kwargs)

    real_build = node_parameters.settings_from_values

    def counting_build(values):
        builds.append(values)
        return real_build(values)

    monkeypatch.setattr(RealtimeSuspension, "__init__", counting_init)
    monkeypatch.setattr(node_parameters, "settings_from_values", counting_build)
    import rclpy

    owned = not rclpy.ok()
    if owned:
        rclpy.init()
    h = Harness({})
    try:
        assert len(models) == 1 and len(builds) == 1  # start: one validation, the node's own model
        models.clear(), builds.clear()
        assert h.node.set_parameters([Parameter("tire_stiffness", value=1.6e6)])[0].successful
        assert models == [] and len(builds) == 1  # validated once in the on-set callback, then applied
        assert h.node.model.base.tire_stiffness == 1.6e6 and h.node.settings.params.tire_stiffness == 1.6e6
        refused = h.node.set_parameters([Parameter("soak_hours", value=-1.0)])[0]
        assert not refused.successful and "soak_hours" in refused.reason
        assert h.node.model.settings.soak_hours == 10.0
    finally:
        h.close()
        if owned:
            rclpy.try_shutdown()


def test_tire_size_and_a_zero_tire_damping_are_judged_when_set():
    """Found from outside: a bad tire_size passed every check and failed when the first tire was
    built; tire_damping 0 was refused in the name of normal_tire_damping, even with warm-up off."""
    from tire_start_ros.config.params_file import load_params_file

    values = load_params_file("normal")
    for size in ("garbage", "", "0/0R0"):
        with pytest.raises(ParameterError, match="^tire_size: expected a metric radial size"):
            settings_from_values({**values, "tire_size": size})
    assert settings_from_values({**values, "tire_size": "205/55R16"}).warmup.tire_size == "205/55R16"
    with pytest.raises(ParameterError, match="^tire_damping: 0 N\\*s/m cannot set the level"):
        settings_from_values({**values, "tire_damping": 0.0})
    off = settings_from_values({**values, "tire_damping": 0.0, "warmup": False})  # the seed's model, k1 = 0
    assert off.params.k1 == 0.0 and off.warmup.normal_tire_damping > 0.0  # the unused law unscaled
    model = RealtimeSuspension(*off.model)
    model.on_ambient_temperature(-30.0)
    assert [model.on_force(10**9 + k * 10**6, 1000.0).tire_damping for k in range(3)] == [0.0] * 3
