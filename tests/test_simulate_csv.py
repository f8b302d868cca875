"""``tire-start simulate``'s CSV (issue 15): fast, and still exact and unchanged.

The command's CSV is built with numpy (:func:`format_csv_rows`) and its input read with
``np.loadtxt`` when the file is plain. These tests hold it to what the per-cell code did: every
value reads back to the same double, the text is ``'%.17g' % v`` per cell with header
``t,x1,x2`` and CRLF lines, and the input reader returns what the row-by-row reader returns.
No speed is asserted here (see bench/bench_cli.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tire_start_ros.cli import simulate as cli_simulate
from tire_start_ros.cli.simulate import (
    CSV_CHUNK_ROWS,
    _read_cells_checked,
    _read_plain_numbers,
    format_csv_rows,
    read_input_csv,
)
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.simulate import METHODS, simulate

REPO = Path(__file__).resolve().parents[1]


def tire_start(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tire_start_ros.cli.main", *args],
                          capture_output=True, text=True, cwd=REPO)


def percent_17g(columns: list[np.ndarray]) -> bytes:
    """The reference text: what the command wrote per cell before (csv.writer, f'{v:.17g}')."""
    rows = np.column_stack(columns).tolist()
    return "".join(",".join(f"{v:.17g}" for v in row) + "\r\n" for row in rows).encode()


def test_csv_reads_back_equal_to_the_simulated_arrays(tmp_path):
    """A random input through the command: the CSV holds exactly the arrays simulate() returns."""
    rng = np.random.default_rng(20261215)
    n = CSV_CHUNK_ROWS + 1234  # more than one formatting chunk
    dt = 2.5e-4
    t = np.arange(n) * dt
    force = 800.0 * rng.standard_normal(n)
    road = 0.01 * rng.standard_normal(n)
    src = tmp_path / "in.csv"
    with src.open("w") as fh:
        fh.write("t,force,road_height\n")
        fh.writelines(f"{a!r},{b!r},{c!r}\n" for a, b, c in zip(t.tolist(), force.tolist(),
                                                                   road.tolist(), strict=True))
    out = tmp_path / "out.csv"
    res = tire_start("simulate", "--params", "adverse", "--input", str(src), "--out", str(out))
    assert res.returncode == 0, res.stderr

    t_in, u = read_input_csv(src)
    y = simulate(load_model_params("adverse"), float(np.mean(np.diff(t_in))), u)
    raw = out.read_bytes()
    lines = raw.split(b"\r\n")
    assert lines[0] == b"t,x1,x2"  # header unchanged
    assert lines[-1] == b"" and b"\n" not in raw.replace(b"\r\n", b"")  # CRLF lines, as before
    back = np.array([[float(v) for v in line.split(b",")] for line in lines[1:-1]])
    assert back.shape == (n, 3)
    assert np.array_equal(back[:, 0], t_in)
    assert np.array_equal(back[:, 1:], y)
    assert np.array_equal(t_in, t) and np.array_equal(u[:, 0], force) and np.array_equal(u[:, 1], road)
    assert raw == b"t,x1,x2\r\n" + percent_17g([t_in, y[:, 0], y[:, 1]])


def test_stdout_csv_is_the_same_as_the_file(tmp_path, capsysbinary):
    from tire_start_ros.cli.main import main

    out = tmp_path / "out.csv"
    args = ["simulate", "--params", "normal", "--duration", "0.3", "--dt", "1e-3"]
    assert main([*args, "--out", str(out)]) == 0
    assert main(args) == 0
    stdout = capsysbinary.readouterr().out
    assert stdout == out.read_bytes()
    assert stdout.startswith(b"t,x1,x2\r\n0,0,0\r\n0.001,")


def _awkward_values(rng: np.random.Generator) -> np.ndarray:
    """Doubles over the whole range, and the places where decimal formatting goes wrong."""
    bits = rng.integers(0, 2**64, 60_000, dtype=np.uint64).view(np.float64)
    tens = np.array([float(f"1e{e}") for e in range(-323, 309)])
    twos = np.ldexp(1.0, np.arange(-1074, 1024))
    ties = np.array([3 * 2.0**-25, 2.0**-25, 0.5**60, 5e-324, 2.2250738585072014e-308])
    return np.concatenate([
        bits[np.isfinite(bits)],
        tens, np.nextafter(tens, 0), np.nextafter(tens, np.inf), -tens,  # 9.99…e(k-1) vs 1e(k)
        twos, np.nextafter(twos, 0), ties,
        rng.integers(-10**17, 10**17, 5_000).astype(float),  # integers around the %g switch
        np.round(rng.standard_normal(5_000), 4),  # short decimals: trailing zeros dropped
        rng.standard_normal(5_000) * 10.0 ** rng.integers(-6, 18, 5_000),
        [0.0, -0.0, 1.0, 0.1, 1e16, 1e17, 9999999999999998.0, 1e-4, 1e-5, 1.7976931348623157e308],
    ])


def test_format_is_percent_17g_and_reads_back_exactly():
    values = _awkward_values(np.random.default_rng(7))
    text = format_csv_rows([values], line_end=b"\n")
    cells = text.decode().split("\n")[:-1]
    assert cells == [f"{v:.17g}" for v in values.tolist()]
    back = np.array([float(c) for c in cells])
    assert np.array_equal(back.view(np.uint64), values.view(np.uint64))  # -0.0 stays -0.0


def test_format_several_columns_and_non_finite_rows():
    rng = np.random.default_rng(3)
    cols = [rng.standard_normal(1000) * 1e-5, np.arange(1000) * 1e-4, -rng.random(1000) * 1e3]
    assert format_csv_rows(cols) == percent_17g(cols)
    cols[1][10] = np.nan
    cols[2][20] = -np.inf
    assert format_csv_rows(cols) == percent_17g(cols)  # those rows: %-formatting ("nan", "-inf")
    assert format_csv_rows([np.zeros(0), np.zeros(0)]) == b""


def _write(path: Path, text: str) -> Path:
    path.write_bytes(text.encode())
    return path


def test_plain_reader_returns_what_the_row_by_row_reader_returns(tmp_path):
    rng = np.random.default_rng(11)
    n = 2000
    vals = np.column_stack([np.arange(n) * 1e-3, 1e3 * rng.standard_normal(n),
                            rng.standard_normal(n), 1e-3 * rng.standard_normal(n)])
    body = "".join(f"{a!r},{b:.6e},{c:.17g},{d}\n" for a, b, c, d in vals.tolist())
    cols = {"t": 0, "force": 1, "actuator_force": 3}
    for name, text in (("lf", "t,force,other,actuator_force\n" + body),
                       ("crlf", ("t,force,other,actuator_force\n" + body).replace("\n", "\r\n")),
                       ("no final newline", "t,force,other,actuator_force\n" + body.rstrip("\n"))):
        path = _write(tmp_path / f"{name}.csv", text)
        fast = _read_plain_numbers(path, list(cols.values()))
        assert fast is not None, name
        assert np.array_equal(fast, _read_cells_checked(path, cols)), name


def test_arrow_and_loadtxt_read_every_plain_number_as_float_does(tmp_path):
    """Both fast readers (pyarrow's where installed, np.loadtxt) give float()'s double for every
    plain spelling: 17 digits, exponents either case, signs, a bare point, subnormals, -0."""
    pytest.importorskip("pyarrow", reason="pyarrow (the fleet extra) is not installed")
    from tire_start_ros.cli.simulate import _read_plain_with_arrow

    rng = np.random.default_rng(12)
    spellings = ["1.", ".5", "+3", "-0", "1E5", "2e+07", "-4.5e-3", "5e-324", "2.2250738585072014e-308",
                 "1.7976931348623157e308", "9007199254740993", "0.1000000000000000055511151231257827"]
    cells = spellings + [repr(v) for v in (10.0 ** rng.uniform(-300, 300, 4000)
                                           * rng.choice([-1, 1], 4000)).tolist()]
    text = "t,force\n" + "".join(f"{k},{c}\n" for k, c in enumerate(cells))
    path = _write(tmp_path / "spellings.csv", text)
    careful = _read_cells_checked(path, {"t": 0, "force": 1})
    assert np.array_equal(careful[:, 1], [float(c) for c in cells])
    arrow = _read_plain_with_arrow(path.read_bytes(), [0, 1])
    assert arrow is not None and np.array_equal(arrow, careful)
    assert np.array_equal(np.signbit(arrow[:, 1]), np.signbit(careful[:, 1]))  # -0 stays -0
    assert np.array_equal(_read_plain_numbers(path, [0, 1]), careful)
    # a row arrow cannot read is not guessed at: None, and the careful reader names it
    assert _read_plain_with_arrow(b"t,force\n0,1\n0.001,\n", [0, 1]) is None
    assert _read_plain_with_arrow(b"t,force\n0,1\n0.001\n", [0, 1]) is None


@pytest.mark.parametrize(
    "text",
    [
        't,force\n0,1\n"0.001",2\n',  # quoted cell
        "t,force\n0,1\n\n0.002,2\n",  # blank line
        "t,force,note\n0,1,a\n0.001,2,b\n",  # text in another column
        "t,force\n0,1\n0.001,nan\n",  # not finite
        "t,force\n0,1\n0.001\n",  # short row
        "t,force\r0,1\r0.001,2\r",  # bare CR line ends
        "t,force\n0,1_0\n0.001,2\n",  # float() reads it, np.loadtxt does not
    ],
)
def test_anything_not_plain_goes_to_the_row_by_row_reader(tmp_path, text):
    """None from the fast reader; the careful reader then decides (value or row/column error)."""
    path = _write(tmp_path / "in.csv", text)
    assert _read_plain_numbers(path, [0, 1]) is None


def test_methods_offered_are_the_models():
    assert cli_simulate.METHODS == METHODS


def test_simulate_help_imports_no_numerics():
    """Building only the simulate parser: no numpy, scipy, matplotlib, yaml or rclpy."""
    code = (
        "import sys\n"
        "from tire_start_ros.cli.main import main\n"
        "try:\n    main(['simulate', '--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = ('numpy', 'scipy', 'matplotlib', 'yaml', 'rclpy')\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & set(heavy)))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 0, res.stderr
    assert "--method" in res.stdout
    assert res.stdout.strip().splitlines()[-1] == "[]"


def test_top_level_help_still_lists_every_subcommand(capsys):
    """With no subcommand named (or a misspelt one), every module is registered as before."""
    from tire_start_ros.cli.main import SUBCOMMANDS, main

    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    listing = capsys.readouterr().out
    for name in SUBCOMMANDS:
        assert name.replace("_", "-") in listing
    with pytest.raises(SystemExit) as done:
        main(["simulat"])
    err = capsys.readouterr().err
    assert done.value.code == 2 and "invalid choice" in err and "import-csv" in err


def test_a_coarse_dt_for_the_midpoint_methods_is_warned_about(capsys):
    """Found from outside: the seed's midpoint sum at dt = 10 ms settled x1 34 % off without a word.
    The warning's estimate (|s| dt)^2/24 is checked against the real error here."""
    from tire_start_ros.cli.main import main
    from tire_start_ros.config.params_file import load_model_params
    from tire_start_ros.model.simulate import input_matrix, simulate

    assert main(["simulate", "--params", "adverse", "--method", "convolution", "--dt", "0.005",
                 "--duration", "1", "--json"]) == 0
    out = capsys.readouterr()
    doc = json.loads(out.out)
    assert len(doc["warnings"]) == 1 and "coarse for the midpoint rule" in doc["warnings"][0]
    assert "warning: dt = 0.005 s is coarse" in out.err
    estimate = float(doc["warnings"][0].split("error of the order of ")[1].split(" %")[0]) / 100
    p = load_model_params("adverse")
    u = input_matrix(201, force=1000.0)
    a, b = simulate(p, 0.005, u, "convolution"), simulate(p, 0.005, u, "state-space")
    real = np.max(np.abs(a[:, 0] - b[:, 0])) / np.max(np.abs(b[:, 0]))
    assert 0.5 * real <= estimate <= 1.5 * real, (estimate, real)
    for argv in (["--method", "state-space", "--dt", "0.01"], ["--method", "convolution", "--dt", "1e-4"]):
        assert main(["simulate", "--params", "adverse", *argv, "--duration", "0.5", "--json"]) == 0
        out = capsys.readouterr()
        assert json.loads(out.out)["warnings"] == [] and "warning" not in out.err
