"""import-csv: the Quanser rig data into a bag, and every bad CSV answered with row and column."""

from __future__ import annotations

import csv
import io
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("mcap")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from tire_start_ros.bags import BagReader  # noqa: E402
from tire_start_ros.bags.topics import message_value  # noqa: E402
from tire_start_ros.cli.import_csv import DEFAULT_EPOCH_S  # noqa: E402
from tire_start_ros.cli.main import main  # noqa: E402

RIG = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "quanser_rig"


def run_cli(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse usage errors
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


@pytest.mark.skipif(not (RIG / "run1_plates.csv").is_file(), reason="rig dataset not present")
def test_rig_import(tmp_path):
    plates, act = RIG / "run1_plates.csv", RIG / "run1_actuator.csv"
    out = tmp_path / "rig"
    code, stdout, err = run_cli(
        "import-csv", str(plates), "--map", "2=road/height", "--map", "4=measured/x1", "--time-column", "1",
        "--map", "Amplitude - Top Plate, Vechile Body (m)=measured/x2",
        "--csv", str(act), "--map", "Amplitude - Fc (N)=suspension/actuator_force", "--out", str(out))
    assert code == 0, err
    r = BagReader(out)
    topics = r.topics()
    assert {t: n for t, (_, n) in topics.items()} == {
        "/road/height": 14951, "/measured/x1": 14951, "/measured/x2": 14951,
        "/suspension/actuator_force": 14951}
    assert all(ty == "std_msgs/msg/Float64" for ty, _ in topics.values())
    with plates.open(newline="") as fh:
        rows = list(csv.reader(fh))[1:]
    with act.open(newline="") as fh:
        arows = list(csv.reader(fh))[1:]
    want = {
        "/road/height": [(float(r[0]), float(r[1])) for r in rows],
        "/measured/x1": [(float(r[0]), float(r[3])) for r in rows],
        "/measured/x2": [(float(r[0]), float(r[5])) for r in rows],
        "/suspension/actuator_force": [(float(r[0]), float(r[1])) for r in arows],
    }
    got: dict[str, list[tuple[float, float]]] = {}
    for topic, _, log, msg in r.messages():
        got.setdefault(topic, []).append((log, message_value(topic, msg)))
    for topic, samples in want.items():
        g = got[topic]
        assert [v for _, v in g] == [v for _, v in samples]
        assert [log for log, _ in g] == [DEFAULT_EPOCH_S * 10**9 + round(t * 1e9) for t, _ in samples]


def _csv(tmp_path: Path, text: str, name: str = "in.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_stamped_types_and_scale(tmp_path):
    f = _csv(tmp_path, "t,force,temp,p\n0.0,10,-30,2.0\n0.001,20,-29.5,2.1\n")
    out = tmp_path / "b"
    code, _, err = run_cli("import-csv", str(f), "--map", "force=wheel/force",
                           "--map", "temp=ambient/temperature",
                           "--map", "p=/measured/tire_pressure", "--scale", "p=1e5", "--epoch", "100",
                           "--out", str(out), "--json")
    assert code == 0, err
    msgs = list(BagReader(out).messages())
    assert [(m.topic, m.log_time_ns) for m in msgs[:3]] == [
        ("/wheel/force", 100 * 10**9), ("/ambient/temperature", 100 * 10**9),
        ("/measured/tire_pressure", 100 * 10**9)]
    assert msgs[3].message.wrench.force.z == 20.0
    assert msgs[3].message.header.stamp.sec == 100 and msgs[3].message.header.stamp.nanosec == 1_000_000
    assert msgs[4].message.temperature == -29.5
    assert msgs[5].message.fluid_pressure == pytest.approx(2.1e5)


@pytest.mark.parametrize("text,args,needle", [
    ("t,a\n0,1\n1,2\n", ["--map", "b=road/height"], "row 1: no column 'b'"),
    ("t,a\n0,1\n1,2\n", ["--map", "3=road/height"], "row 1: no column 3"),
    ("t,a\n0,1\n1,x\n", ["--map", "a=road/height"], "row 3, column 'a': not a number ('x')"),
    # NaN (like an empty cell) is no sample now (tests/test_import_csv_outside.py); inf stays an error
    ("t,a\n0,1\n1,inf\n", ["--map", "a=road/height"], "row 3, column 'a': not finite"),
    ("t,a\n0,1\n2,2\n1,3\n", ["--map", "a=road/height"], "row 4, column 1 ('t'): time does not increase"),
    ("t,a\n0,1\n1\n", ["--map", "a=road/height"], "row 3, column 'a': missing"),
    ("t,a\n0,1\n", ["--map", "a=road/hight"], "not a topic of the contract"),
    ("t,a\n0,1\n", ["--map", "a"], "COLUMN=TOPIC"),
    ("", ["--map", "a=road/height"], "empty file"),
    ("t,a\n", ["--map", "a=road/height"], "no data rows"),
    ("t,a\n0,1\n", ["--map", "a=road/height", "--map", "2=road/height"], "mapped twice"),
    ("t,a\n0,1\n", ["--map", "a=road/height", "--scale", "a=k"], "not a number"),
    # found by the fuzz below: finite seconds whose nanoseconds are not (was an OverflowError)
    ("t,a\n1.797693134862316e+299,1\n", ["--map", "a=road/height"], "times out of range for a bag"),
    ("t,a\n1e10,1\n", ["--map", "a=road/height"], "times out of range for a bag"),
    ("t,a\n0,1\n", ["--map", "a=road/height", "--epoch", "1e300"], "times out of range for a bag"),
])
def test_bad_csv_names_row_and_column(tmp_path, text, args, needle):
    f = _csv(tmp_path, text)
    code, out, err = run_cli("import-csv", str(f), *args, "--out", str(tmp_path / "o"))
    assert code == 2
    assert needle in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert out == ""


def test_missing_file(tmp_path):
    code, _, err = run_cli("import-csv", str(tmp_path / "nope.csv"), "--map", "a=road/height",
                           "--out", str(tmp_path / "o"))
    assert code == 2 and "cannot read" in err


cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=6),
                  st.integers(-5, 5).map(str), st.just(""))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=st.lists(st.text(max_size=5), min_size=0, max_size=4),
       rows=st.lists(st.lists(cells, max_size=4), max_size=6),
       raw=st.binary(max_size=40), use_raw=st.booleans(),
       col=st.sampled_from(["1", "2", "3", "a", "t"]))
def test_fuzz_never_a_traceback(tmp_path_factory, header, rows, raw, use_raw, col):
    d = tmp_path_factory.mktemp("fz")
    f = d / "f.csv"
    if use_raw:
        f.write_bytes(raw)
    else:
        buf = io.StringIO()
        csv.writer(buf).writerows([header, *rows])
        f.write_text(buf.getvalue())
    code, out, err = run_cli("import-csv", str(f), "--map", f"{col}=vehicle/speed", "--out", str(d / "o"))
    assert code in (0, 2)
    if code == 2:
        assert err.startswith("tire-start import-csv: error: ") and err.count("\n") == 1
    else:
        assert BagReader(d / "o").topics()["/vehicle/speed"][1] >= 1
