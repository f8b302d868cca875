"""The command line as a user meets it: subprocesses, JSON on stdout, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def tire_start(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tire_start_ros.cli.main", *args],
                          capture_output=True, text=True, cwd=cwd)


def test_help_lists_the_subcommands():
    out = tire_start("--help")
    assert out.returncode == 0
    for cmd in ("simulate", "reproduce", "warmup"):
        assert cmd in out.stdout


def test_simulate_step_writes_csv(tmp_path):
    out_csv = tmp_path / "x.csv"
    res = tire_start("simulate", "--params", "adverse", "--duration", "2", "--dt", "1e-3",
                     "--out", str(out_csv))
    assert res.returncode == 0, res.stderr
    data = np.genfromtxt(out_csv, delimiter=",", names=True)
    assert data.dtype.names[:3] == ("t", "x1", "x2")
    assert len(data) == 2001
    assert data["x1"][0] == 0.0
    assert data["x1"][-1] == pytest.approx(1 / 1.7e6, rel=0.02)


@pytest.mark.parametrize("method", ["state-space", "convolution", "toeplitz"])
def test_simulate_json_is_one_document(method):
    res = tire_start("simulate", "--params", "normal", "--duration", "0.5", "--method", method, "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["method"] == method and doc["samples"] == 501
    assert doc["x1"]["peak"] > doc["x1"]["final"] > 0


def test_simulate_csv_input(tmp_path):
    src = tmp_path / "in.csv"
    t = np.arange(0, 1, 1e-3)
    np.savetxt(src, np.column_stack([t, 500 * np.sin(20 * t), 0.001 * (t > 0.5)]), delimiter=",",
               header="t,force,road_height", comments="")
    res = tire_start("simulate", "--params", "adverse", "--input", str(src), "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["samples"] == len(t)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,force\n0,1\n0.001,abc\n", "row 3, column 'force'"),
        ("t,force\n0,1\n0,2\n", "row 3, column 't'"),
        ("time,force\n0,1\n", "no 't' column"),
        ("t,speed\n0,1\n0.001,1\n", "no input column"),
        ("t,force\n0,1\n0.001\n", "row 3, column 'force'"),
    ],
)
def test_bad_csv_gets_one_line_naming_row_and_column(tmp_path, content, message):
    src = tmp_path / "bad.csv"
    src.write_text(content)
    res = tire_start("simulate", "--params", "adverse", "--input", str(src))
    assert res.returncode == 2
    assert message in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_bad_params_file_is_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("suspension_node:\n  ros__parameters:\n    wheel_mass: -1.0\n")
    res = tire_start("simulate", "--params", str(bad))
    assert res.returncode == 2 and "wheel_mass" in res.stderr and "Traceback" not in res.stderr


def test_toeplitz_refuses_a_size_that_would_not_fit():
    res = tire_start("simulate", "--params", "adverse", "--duration", "100", "--dt", "1e-4",
                     "--method", "toeplitz", "--json")
    assert res.returncode == 2
    assert "GiB" in res.stderr and "convolution" in res.stderr


def test_reproduce_writes_figures_and_table(tmp_path):
    res = tire_start("reproduce", "--out", str(tmp_path), "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    for n in (3, 4, 5, 6):
        png = tmp_path / f"figure{n}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = {r["quantity"]: r for r in doc["table"]}
    # the paper's claims, checked with these presets (see README)
    assert abs(rows["body mode period"]["difference_percent"]) < 1.0
    assert 10.0 < -rows["x1 settled"]["difference_percent"] < 15.0
    assert rows["x1 settled"]["normal"] == pytest.approx(1 / 1.5e6, rel=2e-3)
    assert doc["toeplitz_check"]["max_relative_difference"] < 1e-10


def test_a_reader_that_stops_early_is_not_an_error():
    """`tire-start simulate ... | head -2`: quiet, and the status of a process SIGPIPE ended (141)."""
    import os

    cmd = [sys.executable, "-m", "tire_start_ros.cli.main", "simulate", "--params", "normal",
           "--duration", "100", "--dt", "0.001"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    assert proc.stdout.readline() == b"t,x1,x2\r\n"
    proc.stdout.close()  # the reader goes away with 10^5 rows unread
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and err == ""
