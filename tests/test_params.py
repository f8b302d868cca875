"""Presets load exactly as the contract states; bad values are refused naming the parameter."""

from __future__ import annotations

import pytest

from tire_start_ros.config.params_file import load_model_params, load_params_file, preset_dir
from tire_start_ros.core.errors import ParameterError
from tire_start_ros.model.params import QuarterCarParams

CONTRACT = {
    "adverse": (25, 700, 1.7e6, 2.2e4, 12, 2.0e3),
    "normal": (25, 700, 1.5e6, 2.2e4, 10, 2.0e3),
    "quanser_rig": (1.0, 2.45, 2500, 900, 5, 7.5),
}


@pytest.mark.parametrize("name", sorted(CONTRACT))
def test_presets_are_the_contract_values(name):
    p = load_model_params(name)
    assert (p.m1, p.m2, p.c1, p.c2, p.k1, p.k2) == CONTRACT[name]
    assert load_model_params(preset_dir() / f"{name}.yaml") == p


def write(tmp_path, body: str):
    path = tmp_path / "p.yaml"
    path.write_text(body)
    return path


@pytest.mark.parametrize(
    ("line", "name", "reason"),
    [
        ("wheel_mass: 0.0", "wheel_mass", "> 0"),
        ("body_mass: -700.0", "body_mass", "> 0"),
        ("tire_stiffness: -1.0e6", "tire_stiffness", "> 0"),
        ("suspension_stiffness: 0", "suspension_stiffness", "> 0"),
        ("tire_damping: -1.0", "tire_damping", ">= 0"),
        ("suspension_damping: -2.0e3", "suspension_damping", ">= 0"),
        ("tire_stiffness: .nan", "tire_stiffness", "finite"),
        ("tire_stiffness: .inf", "tire_stiffness", "finite"),
        ("wheel_mass: heavy", "wheel_mass", "number"),
        ("wheel_mass: true", "wheel_mass", "number"),
        ("tyre_stiffness: 1.0e6", "tyre_stiffness", "unknown"),
    ],
)
def test_bad_values_are_refused_naming_the_parameter(tmp_path, line, name, reason):
    path = write(tmp_path, f"suspension_node:\n  ros__parameters:\n    {line}\n")
    with pytest.raises(ParameterError) as exc:
        load_params_file(path)
    assert name in str(exc.value) and reason in str(exc.value)


def test_ros_style_exponents_are_doubles(tmp_path):
    path = write(tmp_path, "suspension_node:\n  ros__parameters:\n    tire_stiffness: 1.6e6\n")
    assert load_model_params(path).tire_stiffness == 1.6e6


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        ("", "mapping"),
        ("other_node:\n  ros__parameters: {}\n",
         "no section of the file applies to node /suspension_node \\(its sections: other_node"),
        ("suspension_node: 3\n", "ros__parameters"),
        ("suspension_node: [\n", "not valid YAML"),
    ],
)
def test_malformed_files_are_refused(tmp_path, body, reason):
    with pytest.raises(ParameterError, match=reason):
        load_params_file(write(tmp_path, body))


def test_wildcard_node_section_is_accepted(tmp_path):
    path = write(tmp_path, "/**:\n  ros__parameters:\n    wheel_mass: 30.0\n")
    assert load_model_params(path).wheel_mass == 30.0


def test_missing_file_names_the_presets():
    with pytest.raises(ParameterError, match="adverse, normal, quanser_rig"):
        load_params_file("no_such_file.yaml")


def test_dataclass_validates_directly():
    with pytest.raises(ParameterError, match="wheel_mass"):
        QuarterCarParams(0.0, 1.0, 1.0, 1.0, 0.0, 0.0)
