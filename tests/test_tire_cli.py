"""``tire-start warmup``: JSON document, CSV and plot outputs, and one-line errors (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import tire_start_ros.cli.main as cli_main

ROOT = Path(__file__).resolve().parents[1]


def run_cli(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    """In-process run with only the warm-up subcommand loaded (isolated from the others)."""
    monkeypatch.setattr(cli_main, "SUBCOMMANDS", ("warmup",))
    code = cli_main.main(["warmup", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_json_document_has_the_issue_fields(monkeypatch, capsys) -> None:
    code, out, err = run_cli(monkeypatch, capsys, "--ambient", "-30", "--speed", "25", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)  # the whole of stdout is one JSON document
    soak = doc["cold_soak"]
    for key in ("pressure_pa", "drop_percent", "gas_law_fixed_volume_pa", "measured_drop_percent"):
        assert isinstance(soak[key], float), key
    assert soak["measured_drop_percent"] == 20.0
    assert abs(soak["drop_percent"] - 20.0) < 0.1
    drive = doc["drive"]
    assert drive["speed_mps"] == 25.0
    assert set(drive["time_to_90_percent_s"]) >= {"temperature", "pressure"}
    assert 15 * 60 < drive["time_to_90_percent_s"]["temperature"] < 30 * 60
    for block in ("start", "settled"):
        assert set(drive[block]) >= {"temperature_c", "pressure_pa", "tire_stiffness", "tire_damping"}
    assert drive["start"]["tire_stiffness"] == pytest.approx(1.7e6, rel=1e-4)
    assert drive["settled"]["pressure_pa"] > drive["start"]["pressure_pa"]


def test_table_output_and_files(monkeypatch, capsys, tmp_path: Path) -> None:
    csv_path, png_path = tmp_path / "w.csv", tmp_path / "w.png"
    code, out, _ = run_cli(monkeypatch, capsys, "--duration", "600", "--out", str(csv_path),
                           "--plot", str(png_path))
    assert code == 0
    assert "gas law, fixed volume" in out and "settled" in out
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("t,speed,temperature_c,pressure_pa,tire_stiffness,tire_damping")
    assert len(lines) == 1 + 601
    assert png_path.stat().st_size > 10_000


def test_speed_profile(monkeypatch, capsys, tmp_path: Path) -> None:
    profile = tmp_path / "p.csv"
    profile.write_text("t,speed\n0,5\n300,25\n900,0\n")
    code, out, _ = run_cli(monkeypatch, capsys, "--speed-profile", str(profile), "--json")
    assert code == 0
    drive = json.loads(out)["drive"]
    assert drive["duration_s"] == 900.0 and drive["speed_mps"] is None
    assert drive["final_speed_mps"] == 25.0  # the last row starts at the end: not yet applied
    code, out, _ = run_cli(monkeypatch, capsys, "--speed-profile", str(profile), "--duration",
                           "1200", "--json")
    drive = json.loads(out)["drive"]
    assert code == 0 and drive["final_speed_mps"] == 0.0  # held after the profile's last row
    assert drive["settled"]["temperature_c"] == pytest.approx(-30.0)  # parked: back to ambient


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--ambient", "61"], "--ambient"),
        (["--ambient", "-61"], "--ambient"),
        (["--ambient", "nan"], "--ambient"),
        (["--speed", "-1"], "--speed"),
        (["--speed", "inf"], "--speed"),
        (["--duration", "0"], "--duration"),
        (["--set-pressure", "-5"], "set_pressure"),
        (["--soak-hours", "-2"], "--soak-hours"),
    ],
)
def test_bad_values_one_line_exit_2(monkeypatch, capsys, args: list[str], expected: str) -> None:
    code, out, err = run_cli(monkeypatch, capsys, *args, "--json")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and expected in err


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("t,speed\n0,5\n10,fast\n", "row 3, column speed"),
        ("t,speed\n0,5\nx,5\n", "row 3, column t"),
        ("0,5\n10,-3\n", "row 2, column speed"),
        ("t,speed\n0,5\n0,6\n", "row 3, column t"),
        ("t,speed\n0\n", "row 2"),
        ("t,speed\n", "no data rows"),
    ],
)
def test_bad_profile_names_row_and_column(monkeypatch, capsys, tmp_path: Path, content: str,
                                          expected: str) -> None:
    profile = tmp_path / "bad.csv"
    profile.write_text(content)
    code, _, err = run_cli(monkeypatch, capsys, "--speed-profile", str(profile))
    assert code == 2 and len(err.strip().splitlines()) == 1 and expected in err


def test_module_entry_point_json_and_error() -> None:
    """``python -m tire_start_ros.cli.main`` (main.py as __main__): same JSON, one-line error."""
    ok = subprocess.run([sys.executable, "-m", "tire_start_ros.cli.main", "warmup", "--duration",
                         "60", "--json"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["drive"]["duration_s"] == 60.0
    bad = subprocess.run([sys.executable, "-m", "tire_start_ros.cli.main", "warmup", "--ambient",
                          "99"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stdout == ""
    assert len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr
