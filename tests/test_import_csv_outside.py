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
from tire_start_ros.cli.csv_table import DotInDecimalCommaError, parse_number  # noqa: E402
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
    # the decimal mark found from the cells: a comma when some number has one (a German export),
    # else a point (a LabVIEW tab file), so neither needs --decimal
    got, out = imported(tmp_path, "d.csv", text, *MAPS)
    assert got == WANT
    if delim != ",":
        assert "separated by" in out
    assert ("numbers with a decimal comma" in out) == (decimal == ",")


def test_forced_delimiter_and_decimal(tmp_path):
    text = "t;zr;Fa\n0;0,001;-1,5\n0,005;0,0025;2,25\n0,01;-0,003;1e-3\n"
    got, _ = imported(tmp_path, "f.csv", text, *MAPS, "--delimiter", ";", "--decimal", ",")
    assert got == WANT
    err = refused(tmp_path, text, *MAPS, "--decimal", ".")
    assert "row 2, column 2 ('zr'): not a number ('0,001')" in err
    assert "see --delimiter" in refused(tmp_path, text, *MAPS, "--delimiter", ",")
    assert "needs a delimiter other than" in refused(tmp_path, COMMA, *MAPS, "--decimal", ",")
    got, _ = imported(tmp_path, "tab.csv", COMMA.replace(",", "\t"), *MAPS, "--delimiter", "tab",
                      "--decimal", ".")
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


# --- session 27: thousands separators, ambiguous columns, row indexes, epoch ms -----------------
@pytest.mark.parametrize("cell,want", [
    ("1.000", 1000.0), ("-1.000", -1000.0), ("1.000,5", 1000.5), ("12.345.678,25", 12345678.25),
    ("1,5", 1.5), ("1e-3", 1e-3), ("1,5E+03", 1500.0)])
def test_parse_number_with_a_decimal_comma(cell, want):
    assert parse_number(cell, ",") == want


@pytest.mark.parametrize("cell", ["2.5", "0.001", "1.0000", "1.00", "3.632E-05", "1.000e3"])
def test_a_dot_that_is_not_thousands_grouping_is_refused(tmp_path, cell):
    with pytest.raises(DotInDecimalCommaError):
        parse_number(cell, ",")
    err = refused(tmp_path, f"t;x\n0;1,5\n0,005;{cell}\n", "--map", "x=vehicle/speed")
    assert (f"r.csv: row 3, column 'x': a '.' in a number of a decimal-comma file ({cell!r}): "
            "give --decimal . if '.' is the decimal point") in err
    got, _ = imported(tmp_path, "p.csv", f"t;x\n0;1.5\n0.005;{cell}\n", "--map", "x=vehicle/speed",
                      "--decimal", ".")
    assert got == {"/vehicle/speed": [(E, 1.5), (E + 5_000_000, float(cell))]}


def test_german_thousands_separators(tmp_path):
    """Excel in Germany writes 1.000 for a thousand: it was read as 1.0, and 1.000,5 was refused."""
    text = "t;force\n0;999,5\n0,005;1.000\n0,010;1.500,25\n0,015;-2.000\n"
    want = {"/wheel/force": [(E, 999.5), (E + 5_000_000, 1000.0), (E + 10_000_000, 1500.25),
                             (E + 15_000_000, -2000.0)]}
    got, out = imported(tmp_path, "de.csv", text, "--map", "force=wheel/force")
    assert got == want
    assert "'.' read as a thousands separator in 3 cells (row 3, column 'force': '1.000' is 1000)" in out
    got, _ = imported(tmp_path, "de.tsv", text.replace(";", "\t"), "--map", "force=wheel/force",
                      "--decimal", ",")
    assert got == want
    got, out = imported(tmp_path, "plain.csv", "t;force\n0;999,5\n0,005;1000\n", "--map", "force=wheel/force")
    assert "thousands separator" not in out  # the note only when a '.' was removed
    # a decimal point file keeps refusing a thousands comma
    assert "not a number ('1,000')" in refused(tmp_path, 't,x\n0,1\n1,"1,000"\n', "--map", "x=vehicle/speed")


DUP = "Time,Value,Time,Value\n0,1,0,10\n0.005,2,0.005,20\n0.01,3,0.01,30\n"


@pytest.mark.parametrize("args,numbers", [
    (["--map", "Value=measured/x1"], "2 or 4"),
    (["--map", "2=measured/x1", "--time-column", "Time"], "1 or 3"),
    (["--map", "2=measured/x1", "--scale", "Value=2"], "2 or 4")])
def test_a_repeated_header_is_ambiguous(tmp_path, args, numbers):
    err = refused(tmp_path, DUP, *args)
    assert "is ambiguous" in err and f"give the column by number: {numbers}" in err
    got, _ = imported(tmp_path, "dup.csv", DUP, "--map", "4=measured/x1", "--time-column", "3")
    assert got == {"/measured/x1": [(E, 10.0), (E + 5_000_000, 20.0), (E + 10_000_000, 30.0)]}


def test_the_time_column_is_not_also_a_topic(tmp_path):
    text = "x1,time_s\n0.001,0\n0.002,0.005\n0.003,0.01\n"
    err = refused(tmp_path, text, "--map", "1=measured/x1")
    assert "column 1 ('x1') is the time column (the first column, by default)" in err
    assert "--time-column" in err
    err = refused(tmp_path, text, "--map", "x1=measured/x1", "--map", "time_s=measured/x2",
                  "--time-column", "time_s")
    assert "column 'time_s' is the time column (--time-column time_s)" in err
    got, _ = imported(tmp_path, "tl.csv", text, "--map", "x1=measured/x1", "--time-column", "time_s")
    assert got == {"/measured/x1": [(E, 0.001), (E + 5_000_000, 0.002), (E + 10_000_000, 0.003)]}


def test_a_pandas_row_index_is_not_the_time(tmp_path):
    text = ",t,x\n0,0,1\n1,0.005,2\n2,0.01,3\n"
    err = refused(tmp_path, text, "--map", "x=vehicle/speed")
    assert ("column 1 has no header and counts 0, 1, 2, ...: a row index (pandas to_csv writes one)? "
            "give --time-column") in err
    got, _ = imported(tmp_path, "pd.csv", text, "--map", "x=vehicle/speed", "--time-column", "t")
    assert got == {"/vehicle/speed": [(E, 1.0), (E + 5_000_000, 2.0), (E + 10_000_000, 3.0)]}
    got, _ = imported(tmp_path, "pd1.csv", text, "--map", "x=vehicle/speed", "--time-column", "1")
    assert got == {"/vehicle/speed": [(E, 1.0), (E + 10**9, 2.0), (E + 2 * 10**9, 3.0)]}  # as told


@pytest.mark.parametrize("text,unit", [
    ("timestamp,x\n1718000000000,1\n1718000000250,2\n", "ms"),
    ("timestamp,x\n1718000000000000,1\n1718000000250000,2\n", "us"),
    ("timestamp,x\n1718000000000000000,1\n1718000000250000000,2\n", "ns")])
def test_epoch_ms_without_time_unit_names_file_column_and_unit(tmp_path, text, unit):
    err = refused(tmp_path, text, "--map", "x=vehicle/speed")
    assert "r.csv: column 1 ('timestamp'): times out of range for a bag" in err
    assert f"as {unit} they are Unix times from 2024-06-10 06:13:20 UTC: add --time-unit {unit}" in err
    got, _ = imported(tmp_path, "e.csv", text, "--map", "x=vehicle/speed", "--time-unit", unit)
    (t0, v0), (t1, v1) = got["/vehicle/speed"]
    assert (t0, v0, v1) == (1718000000 * 10**9, 1.0, 2.0)
    assert abs(t1 - 1718000000250 * 10**6) <= (1000 if unit == "ns" else 0)  # a float of ns: 256 ns steps
    err = refused(tmp_path, text, "--map", "x=vehicle/speed", "--scale", "timestamp=1")
    assert "out of range" in err and "--time-unit" not in err  # the user chose the unit


def test_stamped_topics_end_in_2038(tmp_path):
    """header.stamp.sec is an int32: a time after 2038 was a struct.error traceback."""
    err = refused(tmp_path, "t,F\n2200000000,1\n", "--map", "F=wheel/force")
    assert "times after 2038-01-19, beyond the header stamp of wheel/force" in err
    got, _ = imported(tmp_path, "late.csv", "t,x\n2200000000,1\n", "--map", "x=vehicle/speed")
    assert got == {"/vehicle/speed": [(2200000000 * 10**9, 1.0)]}  # Float64 has no header


def test_the_epoch_hint_only_without_epoch(tmp_path):
    (tmp_path / "rel.csv").write_text(REL)
    (tmp_path / "abs.csv").write_text(ABS)
    files = [str(tmp_path / "rel.csv"), "--map", "2=ambient/temperature",
             "--csv", str(tmp_path / "abs.csv"), "--map", "2=vehicle/speed"]
    code, out, err = run_cli("import-csv", *files, "--out", str(tmp_path / "a"))
    assert code == 0, err
    assert "keep their Unix times; give --epoch to line them up" in out
    code, out, err = run_cli("import-csv", *files, "--epoch", "1718000000", "--out", str(tmp_path / "b"))
    assert code == 0, err
    assert "relative times" in out and "give --epoch" not in out


def test_a_corners_csv_goes_under_its_namespace(tmp_path):
    """Found from outside (session 26): a corner's bag could not be made from CSV (/fl/measured/x1
    is no contract topic). --namespace puts the mapped topics under it; one mapped with a leading
    '/' (the car's ambient temperature) stays at the root, as a ROS name does."""
    text = "t,x1,amb\n0,0.001,-30\n0.005,0.002,-30\n"
    got, out = imported(tmp_path, "fl.csv", text, "--map", "x1=measured/x1", "--map",
                        "amb=/ambient/temperature", "--namespace", "/front_left")
    assert got == {"/front_left/measured/x1": [(E, 0.001), (E + 5_000_000, 0.002)],
                   "/ambient/temperature": [(E, -30.0), (E + 5_000_000, -30.0)]}
    assert "/front_left/measured/x1: 2 messages" in out
    assert "not a ROS namespace" in refused(tmp_path, text, "--map", "x1=measured/x1", "--namespace", "f l")
