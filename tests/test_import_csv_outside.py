"""import-csv on the files real loggers write (an outside tester's findings, session 26):
times in ms, no header, sparse columns, ';' or tab with decimal commas, '#' comments, cp1252
headers, and a relative-time file beside an absolute-time one. Every bag is read twice: with the
package's reader and with rosbags (independent), and the two must agree."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("mcap")
pytest.importorskip("rosbags")

from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from test_bags_csv import run_cli  # noqa: E402

from tire_start_ros.bags import BagReader  # noqa: E402
from tire_start_ros.bags.topics import message_value, stamp_ns  # noqa: E402
from tire_start_ros.cli.import_csv import DEFAULT_EPOCH_S  # noqa: E402

E = DEFAULT_EPOCH_S * 10**9
Samples = dict[str, list[tuple[int, float]]]


def read_both(bag: Path) -> Samples:
    """topic → [(log time ns, value)] by BagReader, checked equal to what rosbags reads; the
    header stamp, where the type has one, equals the log time."""
    ours: Samples = {}
    for m in BagReader(bag).messages():
        s = stamp_ns(m.message)
        assert s is None or s == m.log_time_ns
        ours.setdefault(m.topic, []).append((m.log_time_ns, message_value(m.topic, m.message)))
    theirs: Samples = {}
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as r:
        for conn, log, raw in r.messages():
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            if hasattr(msg, "header"):
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == log
            theirs.setdefault(conn.topic, []).append((log, message_value(conn.topic, msg)))
    assert ours == theirs
    return ours


def imported(tmp_path: Path, name: str, content: str | bytes, *args: str) -> tuple[Samples, str]:
    """Write ``content`` to ``name``, import it with ``args``: (the bag's samples, stdout)."""
    f = tmp_path / name
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    out = tmp_path / (name + ".bag")
    code, stdout, err = run_cli("import-csv", str(f), *args, "--out", str(out))
    assert code == 0, err
    return read_both(out), stdout


def refused(tmp_path: Path, content: str, *args: str) -> str:
    f = tmp_path / "r.csv"
    f.write_text(content)
    code, out, err = run_cli("import-csv", str(f), *args, "--out", str(tmp_path / "never"))
    assert code == 2 and out == "" and err.count("\n") == 1, (code, out, err)
    assert not (tmp_path / "never").exists()
    return err


MS_RIGHT = [(E, 1.0), (E + 5_000_000, 2.0), (E + 10_000_000, 3.0)]


# --- 1. the time column's unit ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["t_ms", "time [ms]", "t (ms)"])
def test_a_time_header_in_ms_is_not_read_as_seconds(tmp_path, name):
    text = f'"{name}",x\n0,1\n5,2\n10,3\n'
    err = refused(tmp_path, text, "--map", "x=vehicle/speed")
    assert "--time-unit ms" in err and repr(name) in err
    got, _ = imported(tmp_path, "ms.csv", text, "--map", "x=vehicle/speed", "--time-unit", "ms")
    assert got == {"/vehicle/speed": MS_RIGHT}


def test_scale_on_the_time_column(tmp_path):
    text = "t_ms,x\n0,1\n5,2\n10,3\n"
    for col in ("t_ms", "1"):
        got, _ = imported(tmp_path, f"s{col}.csv", text, "--map", "x=vehicle/speed",
                          "--scale", f"{col}=0.001")
        assert got == {"/vehicle/speed": MS_RIGHT}
    # the user says seconds: then it is seconds
    got, _ = imported(tmp_path, "s.csv", text, "--map", "x=vehicle/speed", "--time-unit", "s")
    assert [n for n, _ in got["/vehicle/speed"]] == [E, E + 5 * 10**9, E + 10 * 10**9]
    got, _ = imported(tmp_path, "us.csv", "t,x\n0,1\n5,2\n", "--map", "x=vehicle/speed", "--time-unit", "us")
    assert got == {"/vehicle/speed": [(E, 1.0), (E + 5000, 2.0)]}
    err = refused(tmp_path, text, "--map", "x=vehicle/speed", "--time-unit", "ms", "--scale", "t_ms=0.001")
    assert "not both" in err


def test_absolute_times_in_ms(tmp_path):
    got, _ = imported(tmp_path, "e.csv", "stamp_ms,x\n1718000000000,1\n1718000000250,2\n",
                      "--map", "x=vehicle/speed", "--time-unit", "ms")
    assert got == {"/vehicle/speed": [(1718000000 * 10**9, 1.0), (1718000000250 * 10**6, 2.0)]}


# --- 2. no header -----------------------------------------------------------------------------
def test_a_file_without_header_keeps_its_first_row(tmp_path):
    got, out = imported(tmp_path, "nh.csv", "0,1,-30\n0.5,2,-29\n1,3,-28\n",
                        "--map", "2=vehicle/speed", "--map", "3=ambient/temperature")
    assert got == {"/vehicle/speed": [(E, 1.0), (E + 5 * 10**8, 2.0), (E + 10**9, 3.0)],
                   "/ambient/temperature": [(E, -30.0), (E + 5 * 10**8, -29.0), (E + 10**9, -28.0)]}
    assert "no header" in out
    err = refused(tmp_path, "0,1\n1,2\n", "--map", "x=vehicle/speed")
    assert "no header" in err and "by number" in err
    got, _ = imported(tmp_path, "h.csv", "t,x\n0,1\n1,2\n", "--map", "x=vehicle/speed")  # a header stays one
    assert got == {"/vehicle/speed": [(E, 1.0), (E + 10**9, 2.0)]}


# --- 3. empty cells and NaN -------------------------------------------------------------------
def test_empty_and_nan_cells_are_no_sample(tmp_path):
    text = "t,x,temp\n0,1,-30\n0.005,2,\n0.01,3,NaN\n0.015,,nan\n0.02,5,-29\n"
    args = ("--map", "x=vehicle/speed", "--map", "temp=ambient/temperature")
    got, out = imported(tmp_path, "sp.csv", text, *args)
    ms = 1_000_000
    assert got == {"/vehicle/speed": [(E, 1.0), (E + 5 * ms, 2.0), (E + 10 * ms, 3.0), (E + 20 * ms, 5.0)],
                   "/ambient/temperature": [(E, -30.0), (E + 20 * ms, -29.0)]}
    assert "/ambient/temperature: 2 messages (3 empty or NaN cells" in out
    assert "/vehicle/speed: 4 messages (1 empty or NaN cells" in out
    f = tmp_path / "sp.csv"
    code, out, err = run_cli("import-csv", str(f), *args, "--out", str(tmp_path / "j"), "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["topics"] == {"/vehicle/speed": 4, "/ambient/temperature": 2}
    assert doc["empty_cells"] == {"/vehicle/speed": 1, "/ambient/temperature": 3}


@pytest.mark.parametrize("text,needle", [
    ("t,x\n0,1\n1,abc\n", "row 3, column 'x': not a number ('abc')"),
    ("t,x\n0,1\n1,-inf\n", "row 3, column 'x': not finite"),
    ("t,x\n0,1\n,2\n", "row 3, column 1 ('t'): no time"),
    ("t,x\n0,1\nnan,2\n", "row 3, column 1 ('t'): no time"),
    ("t,x\n0,\n1,nan\n", "column 'x' (vehicle/speed): every cell is empty or NaN"),
])
def test_other_bad_cells_still_name_row_and_column(tmp_path, text, needle):
    assert needle in refused(tmp_path, text, "--map", "x=vehicle/speed")


# --- 4. delimiters, decimal commas, comments --------------------------------------------------
COMMA = "t,zr,Fa\n0.0,0.001,-1.5\n0.005,0.0025,2.25\n0.01,-0.003,1e-3\n"
WANT = {"/road/height": [(E, 0.001), (E + 5_000_000, 0.0025), (E + 10_000_000, -0.003)],
        "/suspension/actuator_force": [(E, -1.5), (E + 5_000_000, 2.25), (E + 10_000_000, 1e-3)]}
MAPS = ("--map", "2=road/height", "--map", "Fa=suspension/actuator_force")


@pytest.mark.parametrize("delim,decimal,comments", [
    (",", ".", False), (",", ".", True), (";", ".", False), (";", ",", True), ("\t", ".", True),
    ("\t", ",", False)])
def test_delimiters_decimal_commas_and_comments(tmp_path, delim, decimal, comments):
    text = COMMA.replace(",", delim).replace(".", decimal)
    if comments:
        text = "# logger v2.1, 2024-06-10\n# rate; 200 Hz\n" + text
    got, out = imported(tmp_path, "d.csv", text, *MAPS)
    assert got == WANT
    if delim != ",":
        assert "separated by" in out


def test_forced_delimiter_and_decimal(tmp_path):
    text = "t;zr;Fa\n0;0,001;-1,5\n0,005;0,0025;2,25\n0,01;-0,003;1e-3\n"
    got, _ = imported(tmp_path, "f.csv", text, *MAPS, "--delimiter", ";", "--decimal", ",")
    assert got == WANT
    err = refused(tmp_path, text, *MAPS, "--decimal", ".")
    assert "row 2, column 2 ('zr'): not a number ('0,001')" in err
    assert "see --delimiter" in refused(tmp_path, text, *MAPS, "--delimiter", ",")
    assert "needs a delimiter other than" in refused(tmp_path, COMMA, *MAPS, "--decimal", ",")
    got, _ = imported(tmp_path, "tab.csv", COMMA.replace(",", "\t"), *MAPS, "--delimiter", "tab")
    assert got == WANT


def test_quoted_commas_and_row_numbers_after_comments(tmp_path):
    got, _ = imported(tmp_path, "q.csv", 't,"Amplitude, top (m)"\n0,1\n1,2\n', "--map", "2=road/height")
    assert got == {"/road/height": [(E, 1.0), (E + 10**9, 2.0)]}
    err = refused(tmp_path, "# a\n# b\nt;x\n0;1\n1;y\n", "--map", "x=vehicle/speed")
    assert "row 5, column 'x': not a number ('y')" in err


# --- 5. text that is not UTF-8 ----------------------------------------------------------------
def test_cp1252_and_utf16_headers(tmp_path):
    text = "t,Temp (°C)\n0,-30\n1,-29\n"
    want = {"/ambient/temperature": [(E, -30.0), (E + 10**9, -29.0)]}
    got, out = imported(tmp_path, "l1.csv", text.encode("cp1252"), "--map", "Temp (°C)=ambient/temperature")
    assert got == want and "cp1252" in out
    excel = text.replace(",", "\t").encode("utf-16")  # Excel's "Unicode text": UTF-16 with a BOM, tabs
    got, _ = imported(tmp_path, "u16.csv", excel, "--map", "Temp (°C)=ambient/temperature")
    assert got == want


# --- 6. one relative and one absolute file ----------------------------------------------------
REL = "t,T\n0,-30\n1,-29\n"
ABS = "t,v\n1718000000.0,10\n1718000001.0,11\n"
ABS_WANT = [(1718000000 * 10**9, 10.0), (1718000001 * 10**9, 11.0)]


@pytest.mark.parametrize("abs_first", [False, True])
def test_each_file_has_its_own_kind_of_time(tmp_path, abs_first):
    (tmp_path / "rel.csv").write_text(REL)
    (tmp_path / "abs.csv").write_text(ABS)
    rel = [str(tmp_path / "rel.csv"), "--map", "2=ambient/temperature"]
    ab = [str(tmp_path / "abs.csv"), "--map", "2=vehicle/speed"]
    first, second = (ab, rel) if abs_first else (rel, ab)
    for epoch, rel_ns in ((None, E), ("1718000000", 1718000000 * 10**9)):
        out = tmp_path / f"b{epoch}"
        extra = ["--epoch", epoch] if epoch else []
        code, stdout, err = run_cli("import-csv", *first, "--csv", *second, *extra, "--out", str(out))
        assert code == 0, err
        assert read_both(out) == {"/vehicle/speed": ABS_WANT,
                                  "/ambient/temperature": [(rel_ns, -30.0), (rel_ns + 10**9, -29.0)]}
    assert "relative times" in stdout


def test_epoch_does_not_move_absolute_times(tmp_path):
    got, out = imported(tmp_path, "a.csv", ABS, "--map", "2=vehicle/speed", "--epoch", "100")
    assert got == {"/vehicle/speed": ABS_WANT}
    assert "--epoch is not used" in out
