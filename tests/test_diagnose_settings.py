"""The parameter file's warm-up settings reach the diagnosis (issue 12): `tire-start diagnose` loads
the whole file, the loaded Datasets carry the warm-up settings and the soak, and the tire_warmup
candidate is fitted with them, as the node would warm the tire."""

from __future__ import annotations

import argparse
import json

import pytest
import yaml

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.cli.diagnose import load_data
from tire_start_ros.cli.main import main
from tire_start_ros.config.params_file import load_params_file
from tire_start_ros.testing import synth
from tire_start_ros.testing.input_bags import write_bag
from tire_start_ros.tire.parameters import WarmupParams


def _params_file(path, **changes):
    """The normal preset with some values changed, as a ROS 2 parameter file."""
    values = {**load_params_file("normal"), **changes}
    path.write_text(yaml.safe_dump({"suspension_node": {"ros__parameters": values}}))
    return path


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """20 s of the generator's tire warm-up without TPMS (100 Hz: the rate does not matter to the
    warm-up laws, and halves the two diagnoses): the effect models the tire's temperature."""
    data = synth.generate("tire_warmup", 1.0, 21, 20.0, 100.0).data
    return write_bag(data, tmp_path_factory.mktemp("warm") / "bag")


def _args(bag, params) -> argparse.Namespace:
    return argparse.Namespace(bag=bag, validate=bag, params=str(params), namespace=None)


def test_the_loaded_data_carry_the_files_warmup_settings(bag, tmp_path):
    default = WarmupParams.from_values()
    path = _params_file(tmp_path / "p.yaml", tire_heat_capacity=3 * default.tire_heat_capacity,
                        soak_hours=0.5, tire_stiffness=1.8e6)
    params, fit, validate = load_data(_args(bag, path))
    for d in (fit, validate):
        assert isinstance(d, Dataset) and d.n > 0
        assert d.warmup.tire_heat_capacity == pytest.approx(3 * default.tire_heat_capacity)
        assert d.soak_hours == 0.5
        # the laws scaled through the file's c1, as the node does
        assert d.warmup == WarmupParams.from_values(load_params_file(path)).scaled_to(1.8e6, params.k1)
    assert fit.slice(10, 300).warmup is fit.warmup and fit.slice(10, 300).soak_hours == 0.5
    _, plain, _ = load_data(_args(bag, "normal"))
    assert plain.soak_hours == 10.0 and plain.warmup == default.scaled_to(1.5e6, 10.0)


def _candidates(bag, params, capsys) -> dict[str, dict]:
    assert main(["diagnose", str(bag), "--params", str(params), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    return {c["effect"]: c for c in doc["candidates"]}


def test_a_changed_warmup_setting_changes_the_tire_warmup_fit_and_nothing_else(bag, tmp_path, capsys):
    """Three times the heat loss per speed (a tire cooled harder when driving) warms the modelled
    tire less and otherwise with speed: the fitted scale of the laws and the heat-capacity factor
    move to match the same measurements (with the effects reading the default settings, as before
    issue 12, they came out the same). Effects that do not model the tire give the same numbers."""
    loss = WarmupParams.from_values().tire_heat_loss_per_speed
    base = _candidates(bag, "normal", capsys)
    cooled_file = _params_file(tmp_path / "cooled.yaml", tire_heat_loss_per_speed=3 * loss)
    cooled = _candidates(bag, cooled_file, capsys)
    warm_a, warm_b = base["tire_warmup"]["params"], cooled["tire_warmup"]["params"]
    print(warm_a, warm_b)
    assert abs(warm_b["scale"] / warm_a["scale"] - 1.0) > 0.2, (warm_a, warm_b)
    assert abs(warm_b["heat_capacity_factor"] / warm_a["heat_capacity_factor"] - 1.0) > 0.2, (warm_a, warm_b)
    for effect in ("sensor_delay", "progressive_stiffness", "damper_friction"):
        assert cooled[effect]["criterion"] == pytest.approx(base[effect]["criterion"], rel=1e-12), effect
