"""Per-corner parameter files (issue 11, item 10): the project's reader picks the sections rclpy picks,
``msg_config/vehicle.yaml`` reads the same under YAML 1.1 (``ros2 param load``), and the launch
description refuses a file that has nothing for a corner."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

from tire_start_ros.config.params_file import (
    load_model_params,
    load_params_file,
    matching_sections,
    split_node_selector,
)
from tire_start_ros.core.errors import ParameterError
from tire_start_ros.node.vehicle import CORNERS, SHARED_REMAPS, corner_nodes

REPO = Path(__file__).resolve().parents[1]
VEHICLE = REPO / "msg_config" / "vehicle.yaml"

# Sections in an order where file order matters: a later match overrides an earlier one.
LAYERED = """\
/front_left/suspension_node:
  ros__parameters:
    wheel_mass: 31.0
/**:
  ros__parameters:
    wheel_mass: 20.0
    body_mass: 600.0
    tire_damping: 11.0
suspension_node:
  ros__parameters:
    body_mass: 650.0
/*/suspension_node:
  ros__parameters:
    tire_damping: 13.0
/**/suspension_node:
  ros__parameters:
    frame_id: deep
/front_left/*:
  ros__parameters:
    frame_id: front_left_any
"""
NODES = ("/suspension_node", "/front_left/suspension_node", "/rear_right/suspension_node",
         "/car/front_left/suspension_node")
NAMES = ("wheel_mass", "body_mass", "tire_damping", "frame_id")


def _rclpy_overrides(path: Path, fqn: str) -> dict:
    """What rclpy (Jazzy) itself gives a node of this name from the file."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.node import Node

    ns, name = fqn.rsplit("/", 1)
    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(path), "-r", f"__ns:={ns or '/'}"], context=context)
    try:
        node = Node(name, context=context, automatically_declare_parameters_from_overrides=True)
        try:
            assert node.get_fully_qualified_name() == fqn
            return {n: node.get_parameter(n).value for n in NAMES if node.has_parameter(n)}
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.parametrize("fqn", NODES)
def test_the_reader_applies_the_sections_rclpy_applies(tmp_path, fqn):
    path = tmp_path / "layered.yaml"
    path.write_text(LAYERED, encoding="utf-8")
    ours = load_params_file(path, node=fqn)
    assert ours == _rclpy_overrides(path, fqn)


@pytest.mark.parametrize("corner", CORNERS)
def test_vehicle_yaml_gives_each_corner_what_rclpy_gives_it(corner):
    fqn = f"/{corner}/suspension_node"
    ours = load_params_file(f"{VEHICLE}:{fqn}")
    assert ours["frame_id"] == f"{corner}_wheel"
    assert ours["tire_stiffness"] == 1.7e6 and ours["wheel_mass"] == 25.0  # the shared /** values
    theirs = _rclpy_overrides(VEHICLE, fqn)
    assert {k: ours[k] for k in theirs} == theirs
    # every corner's tire is the adverse preset's (found from outside: without the reference state
    # a cold start gave c1 1.927e6 N/m instead of Table 2's 1.7e6)
    adverse = load_params_file("adverse")
    assert {k: v for k, v in ours.items() if k in adverse} == adverse


def test_the_layered_rule_by_hand(tmp_path):
    """The rule itself, without rclpy: file order, later wins; `*` one token, `**` any."""
    path = tmp_path / "layered.yaml"
    path.write_text(LAYERED, encoding="utf-8")
    doc = yaml.safe_load(LAYERED)
    assert matching_sections(doc, "/suspension_node") == ["/**", "suspension_node", "/**/suspension_node"]
    assert matching_sections(doc, "/front_left/suspension_node") == [
        "/front_left/suspension_node", "/**", "/*/suspension_node", "/**/suspension_node", "/front_left/*"]
    fl = load_params_file(path, node="/front_left/suspension_node")
    assert fl == {"wheel_mass": 20.0, "body_mass": 600.0, "tire_damping": 13.0, "frame_id": "front_left_any"}


def test_vehicle_yaml_reads_the_same_in_yaml_1_1():
    """`ros2 param load` reads with PyYAML (YAML 1.1): every number must be a float there too."""
    doc = yaml.safe_load(VEHICLE.read_text(encoding="utf-8"))
    shared = doc["/**"]["ros__parameters"]
    assert all(isinstance(v, float) for k, v in shared.items() if k != "tire_reference_state"), shared
    assert load_params_file(VEHICLE) == shared  # the root node gets the shared section only
    assert load_model_params("vehicle").tire_stiffness == 1.7e6


def test_node_selector_syntax(tmp_path):
    fl = "/front_left/suspension_node"
    assert split_node_selector(f"vehicle:{fl}") == ("vehicle", fl)
    assert split_node_selector("adverse") == ("adverse", None)
    odd = tmp_path / "dir:" / "p.yaml"  # an existing file whose path looks like a selector is that file
    odd.parent.mkdir()
    odd.write_text("/**:\n  ros__parameters:\n    wheel_mass: 30.0\n", encoding="utf-8")
    assert split_node_selector(str(odd)) == (str(odd), None)
    assert load_params_file(str(odd)) == {"wheel_mass": 30.0}
    with pytest.raises(ParameterError, match=f"no section of the file applies to node {fl} ") as err:
        load_params_file(f"adverse:{fl}")
    assert "'suspension_node', is the root namespace's /suspension_node only" in str(err.value)
    with pytest.raises(ParameterError, match="fully qualified"):
        load_params_file(VEHICLE, node="front_left/suspension_node")


def test_the_cli_reads_one_corner(capsys):
    from tire_start_ros.cli.main import main

    assert main(["simulate", "--params", f"{VEHICLE}:/rear_left/suspension_node", "--duration", "0.01",
                 "--json"]) == 0
    code = main(["simulate", "--params", "adverse:/rear_left/suspension_node", "--duration", "0.01"])
    err = capsys.readouterr().err
    assert code == 2 and "no section of the file applies to node /rear_left/suspension_node" in err
    assert "Traceback" not in err


def test_corner_nodes_describe_four_namespaced_nodes_with_shared_remaps(tmp_path):
    nodes = corner_nodes(VEHICLE, record_dir=tmp_path, use_sim_time="true")
    assert [n.namespace for n in nodes] == [f"/{c}" for c in CORNERS]
    assert {n.fully_qualified_name for n in nodes} == {f"/{c}/suspension_node" for c in CORNERS}
    for n in nodes:
        assert n.remappings == SHARED_REMAPS == (("ambient/temperature", "/ambient/temperature"),
                                                 ("vehicle/speed", "/vehicle/speed"))
        assert n.parameters() == [str(VEHICLE), {"record": str(tmp_path / n.corner), "use_sim_time": True}]
        assert "-p" in n.ros_arguments() and "use_sim_time:=true" in n.ros_arguments()
    assert corner_nodes(VEHICLE, corners="rear_left, rear_right")[1].namespace == "/rear_right"
    assert corner_nodes(VEHICLE)[0].parameters() == [str(VEHICLE)]  # no record_dir: no record parameter


def test_corner_nodes_refuse_what_would_leave_a_corner_at_the_defaults():
    # a plain preset's `suspension_node:` section is the root node's: rcl would apply nothing, silently
    with pytest.raises(ParameterError, match="/front_left/suspension_node"):
        corner_nodes(REPO / "msg_config" / "adverse.yaml")
    with pytest.raises(ValueError, match="unknown middle"):
        corner_nodes(VEHICLE, corners="front_left,middle")
    with pytest.raises(ValueError, match="use_sim_time"):
        corner_nodes(VEHICLE, use_sim_time="sometimes")


def test_the_launch_file_needs_no_launch_package_to_describe_itself():
    """The source launch file loads without launch/launch_ros and describes the same four nodes."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("vehicle_launch_src", REPO / "launch" / "vehicle.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert callable(module.generate_launch_description)
    assert module.describe(params_file=str(VEHICLE)) == corner_nodes(VEHICLE)
    assert [a[0] for a in module.LAUNCH_ARGUMENTS] == ["params_file", "record_dir", "use_sim_time", "corners"]
    assert os.path.basename(module.__file__) == "vehicle.launch.py"
