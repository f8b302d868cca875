"""Contract §6: after `pip install`, ament_index finds the package and lib/ holds the executables.

This performs the lookup `ros2 run` does (ros2cli has no PyPI wheel): get_package_prefix under
AMENT_PREFIX_PATH, then an executable file in <prefix>/lib/tire_start_ros/, started as a process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LOOKUP = (
    "import json, os, sys\n"
    "from ament_index_python.packages import get_package_prefix, get_package_share_directory\n"
    "prefix = get_package_prefix('tire_start_ros')\n"
    "share = get_package_share_directory('tire_start_ros')\n"
    "lib = os.path.join(prefix, 'lib', 'tire_start_ros')\n"
    "exe = sorted(f for f in os.listdir(lib) if os.access(os.path.join(lib, f), os.X_OK))\n"
    "print(json.dumps({'prefix': prefix, 'share': share, 'executables': exe}))\n"
)


def ros2_run_lookup(prefix: Path, env: dict[str, str]) -> dict:
    env = {**env, "AMENT_PREFIX_PATH": str(prefix)}
    out = subprocess.run([sys.executable, "-c", LOOKUP], env=env, capture_output=True, text=True,
                         check=True, cwd="/")
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def prefix_install(tmp_path_factory) -> Path:
    prefix = tmp_path_factory.mktemp("prefix")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--ignore-installed",  # never touch the copy installed in this venv
         "--prefix", str(prefix), str(REPO)],
        check=True, capture_output=True, cwd=prefix,
    )
    return prefix


def test_pip_install_gives_the_ament_layout(prefix_install):
    found = ros2_run_lookup(prefix_install, dict(os.environ))
    assert Path(found["prefix"]) == prefix_install
    share = Path(found["share"])
    assert (share / "package.xml").read_text().count("<name>tire_start_ros</name>") == 1
    for preset in ("adverse", "normal", "quanser_rig", "vehicle"):
        assert (share / "msg_config" / f"{preset}.yaml").is_file()
    # contract §6: share/tire_start_ros/launch/*.launch.py, the same file as in the source tree
    launch = share / "launch" / "vehicle.launch.py"
    assert launch.read_bytes() == (REPO / "launch" / "vehicle.launch.py").read_bytes()
    assert (prefix_install / "share/ament_index/resource_index/packages/tire_start_ros").is_file()
    assert "tire-start" in found["executables"]


def test_executable_found_by_the_lookup_runs(prefix_install):
    purelib = sysconfig.get_path("purelib", vars={"base": str(prefix_install)})
    env = {**os.environ, "PYTHONPATH": purelib,
           "PATH": f"{Path(sys.executable).parent}:{os.environ.get('PATH', '')}"}
    exe = prefix_install / "lib" / "tire_start_ros" / "tire-start"
    out = subprocess.run([str(exe), "simulate", "--params", "adverse", "--duration", "0.5", "--json"],
                         env=env, capture_output=True, text=True, cwd="/", check=True)
    doc = json.loads(out.stdout)
    assert doc["samples"] == 501
    # the installed copy was used, and it found the installed presets
    check = subprocess.run([sys.executable, "-c", "import tire_start_ros; print(tire_start_ros.__file__)"],
                           env=env, capture_output=True, text=True, cwd="/", check=True)
    assert check.stdout.startswith(purelib)


def test_the_project_venv_has_the_layout_too():
    """`make` installs the package for real (not editable) so the venv itself is an ament prefix."""
    venv = REPO / ".venv"
    if Path(sys.prefix).resolve() != venv.resolve():
        pytest.skip("not running inside the project's .venv")
    found = ros2_run_lookup(venv, dict(os.environ))
    assert Path(found["prefix"]).resolve() == venv.resolve()
    assert "tire-start" in found["executables"]


def test_the_installed_node_answers_help_without_starting(prefix_install):
    """``ros2 run tire_start_ros suspension_node --help`` ran the node on (rclpy ignores the flag;
    found from outside); now the usage with every parameter of the table, exit 0, no DDS."""
    from tire_start_ros.config.schema import all_specs

    purelib = sysconfig.get_path("purelib", vars={"base": str(prefix_install)})
    env = {**os.environ, "PYTHONPATH": purelib}
    exe = prefix_install / "lib" / "tire_start_ros" / "suspension_node"
    for flag in ("--help", "-h"):
        out = subprocess.run([str(exe), flag], env=env, capture_output=True, text=True, cwd="/", timeout=60)
        assert out.returncode == 0 and out.stdout.startswith("usage: ros2 run tire_start_ros suspension_node")
        assert all(f"  {name} (" in out.stdout for name in all_specs()), out.stdout
