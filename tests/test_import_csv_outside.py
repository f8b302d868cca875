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


# --- units rows, comments inside the data, date-times, repeated and decreasing times ---------
# (all four used to be refused: "not a number ('s')", "not a number ('# pause')", "not a
# number ('2026-12-25T10:00:00.123456')", "time does not increase")
FIVE_MS = [(E, 10.0), (E + 5_000_000, 11.0)]


@pytest.mark.parametrize("units,times", [
    ("s,N,m", "0,0.005"), ("[s],[N],[m]", "0,0.005"), ("(s),(N),(m)", "0,0.005"), ("sec,N,-", "0,0.005"),
    ("ms,N,m", "0,5"), ("[ms],[N],[m]", "0,5"), ("µs,N,m", "0,5000"), ("us,,m", "0,5000"),
    ("ns,N,m", "0,5000000"), (" s , N , m ", "0,0.005")])
def test_a_units_row_is_skipped_and_gives_the_time_unit(tmp_path, units, times):
    t0, t1 = times.split(",")
    text = f"time,force,x1\n{units}\n{t0},10,0.001\n{t1},11,0.002\n"
    got, out = imported(tmp_path, "u.csv", text, "--map", "force=wheel/force", "--map", "x1=measured/x1")
    assert got == {"/wheel/force": FIVE_MS,
                   "/measured/x1": [(E, 0.001), (E + 5_000_000, 0.002)]}
    assert "u.csv: row 2 holds units (" in out
    cell = units.split(",")[0].strip(" []()")  # as the file writes it, brackets off
    unit = cell.replace("µ", "u").replace("sec", "s")
    if unit != "s":
        assert f"the time column 1 ('time') is in {unit}, as its units row (row 2) says" in out
    # a --time-unit that says the same is fine; one that says otherwise is refused
    got, _ = imported(tmp_path, "same.csv", text, "--map", "force=wheel/force", "--time-unit", unit)
    assert got == {"/wheel/force": FIVE_MS}
    other = "ms" if unit == "s" else "s"
    err = refused(tmp_path, text, "--map", "force=wheel/force", "--time-unit", other)
    assert (f"r.csv: row 2: the units row gives {cell!r} for the time column 1 "
            f"('time'), but --time-unit is {other}") in err


def test_a_units_row_in_a_decimal_comma_file_and_json(tmp_path):
    text = "Zeit;Kraft;Temp (°C)\n[ms];[N];[°C]\n0;999,5;-30,5\n5;1.000;-30\n"
    f = tmp_path / "de.csv"
    f.write_bytes(text.encode("cp1252"))
    code, out, err = run_cli("import-csv", str(f), "--map", "Kraft=wheel/force", "--map",
                             "3=ambient/temperature", "--out", str(tmp_path / "de"), "--json")
    assert code == 0, err
    assert read_both(tmp_path / "de") == {"/wheel/force": [(E, 999.5), (E + 5_000_000, 1000.0)],
                                          "/ambient/temperature": [(E, -30.5), (E + 5_000_000, -30.0)]}
    (info,) = json.loads(out)["files"]
    assert info["units_row"] == 2 and info["time"] == "ms" and info["rows"] == 2


def test_a_header_unit_and_a_units_row(tmp_path):
    got, _ = imported(tmp_path, "h.csv", "t_ms,x\nms,m/s\n0,10\n5,11\n", "--map", "x=vehicle/speed")
    assert got == {"/vehicle/speed": FIVE_MS}  # both say ms: no --time-unit needed
    err = refused(tmp_path, "t_ms,x\ns,m/s\n0,10\n5,11\n", "--map", "x=vehicle/speed")
    assert "looks like milliseconds, its units row (row 2) says 's': give --time-unit" in err


@pytest.mark.parametrize("cell,needle", [
    ("min", "not a unit of time (s, ms, us, ns): add --scale 1=60 to read it in seconds"),
    ("h", "add --scale 1=3600"),
    ("N", "not a unit of time (s, ms, us, ns): give --time-unit if it is the time, or --time-column"),
])
def test_a_units_row_that_names_no_time_unit(tmp_path, cell, needle):
    text = f"t,x\n{cell},m/s\n0,10\n1,11\n"
    err = refused(tmp_path, text, "--map", "x=vehicle/speed")
    assert f"r.csv: row 2: the units row gives {cell!r} for the time column 1 ('t')" in err and needle in err
    if cell == "min":  # as the error says
        got, _ = imported(tmp_path, "m.csv", text, "--map", "x=vehicle/speed", "--scale", "1=60")
        assert got == {"/vehicle/speed": [(E, 10.0), (E + 60 * 10**9, 11.0)]}


@pytest.mark.parametrize("unit,col,topic,want,k", [
    ("mm", "x1", "measured/x1", "m", "0.001"), ("kN", "F", "wheel/force", "N", "1000"),
    ("km/h", "v", "vehicle/speed", "m/s", "0.2777777778"),
    ("bar", "p", "measured/tire_pressure", "Pa", "100000"),
    ("kPa", "p", "measured/tire_pressure", "Pa", "1000")])
def test_a_column_in_another_unit_than_its_topic_needs_scale(tmp_path, unit, col, topic, want, k):
    """A units row says what a column is in: mm written as m would be 1000 times off without a word."""
    text = f"t,{col}\ns,{unit}\n0,2\n1,3\n"
    err = refused(tmp_path, text, "--map", f"{col}={topic}")
    assert (f"r.csv: row 2: column {col!r} ({topic}) is in {unit!r} by the units row, the topic is in "
            f"{want}: add --scale {col}={k}") in err
    got, _ = imported(tmp_path, "k.csv", text, "--map", f"{col}={topic}", "--scale", f"{col}={k}")
    assert got == {f"/{topic}": [(E, 2 * float(k)), (E + 10**9, 3 * float(k))]}


def test_units_that_match_or_are_unknown(tmp_path):
    text = "t,T,p,v,x\n[s],[K],[Pa],[m/s],[V]\n0,250,2e5,10,0.5\n"
    err = refused(tmp_path, text, "--map", "T=ambient/temperature")
    assert "is in 'K' by the units row, the topic is in °C: convert the column to °C first" in err
    got, out = imported(tmp_path, "ok.csv", text, "--map", "p=measured/tire_pressure", "--map",
                        "v=vehicle/speed", "--map", "x=road/height")
    assert got == {"/measured/tire_pressure": [(E, 2e5)], "/vehicle/speed": [(E, 10.0)],
                   "/road/height": [(E, 0.5)]}
    assert "units not checked against the topics' (written as they are): 'x' 'V' (road/height, in m)" in out


def test_not_a_units_row(tmp_path):
    """A second row with a number in it is data, however wordy its other cells."""
    assert "row 2, column 'x': not a number ('abc')" in refused(tmp_path, "t,x\n0,abc\n", "--map",
                                                               "x=vehicle/speed")
    err = refused(tmp_path, "t,x\ns,m/s\n", "--map", "x=vehicle/speed")
    assert "no data rows after the header and its units row (row 2)" in err


def test_comment_lines_inside_the_data_are_skipped_and_counted(tmp_path):
    text = "# logger v3\nt,x\n0,1\n# pause pressed\n0.005,2\n   # resumed\n\n0.01,3\n#N/A-free line\n"
    got, out = imported(tmp_path, "c.csv", text, "--map", "x=vehicle/speed")
    assert got == {"/vehicle/speed": [(E, 1.0), (E + 5_000_000, 2.0), (E + 10_000_000, 3.0)]}
    assert "c.csv: 3 '#' comment line(s) inside the data skipped (rows 4, 6, 9)" in out
    f = tmp_path / "c.csv"
    code, out, err = run_cli("import-csv", str(f), "--map", "x=vehicle/speed", "--out", str(tmp_path / "j"),
                             "--json")
    assert code == 0, err
    assert json.loads(out)["files"][0]["comment_lines"] == 3
    # row numbers stay the file's line numbers after comments inside the data
    err = refused(tmp_path, "t,x\n0,1\n# a\n# b\n1,y\n", "--map", "x=vehicle/speed")
    assert "row 5, column 'x': not a number ('y')" in err
    # an Excel error value starting a line is a bad cell, not a comment
    err = refused(tmp_path, "x,t\n1,0\n#N/A,1\n", "--map", "x=vehicle/speed", "--time-column", "t")
    assert "row 3, column 'x': not a number ('#N/A')" in err


def _unix_ns(text: str) -> int:
    """Independent of the importer: datetime's own ISO parser, naive = UTC, in integer µs."""
    import datetime as dt

    d = dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    if d.tzinfo is None:
        d = d.replace(tzinfo=dt.timezone.utc)
    return (d - dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)) // dt.timedelta(microseconds=1) * 1000


@pytest.mark.parametrize("stamps", [
    ["2026-12-25T10:00:00.123456", "2026-12-25T10:00:00.124457", "2026-12-25T10:00:01.000001"],
    ["2026-12-25 10:00:00.123", "2026-12-25 10:00:00.124", "2026-12-25 10:00:00.125"],
    ["2026-12-25T10:00:00.123456Z", "2026-12-25T10:00:00.123457Z", "2026-12-25T10:00:00.999999Z"],
    ["2026-12-25T11:00:00.5+01:00", "2026-12-25T05:00:00.75-05:00", "2026-12-25T10:00:01+00:00"],
    ["1999-12-31T23:59:59.999999", "2000-01-01T00:00:00", "2000-01-01T00:00:00.000001"],
])
def test_date_time_text_in_the_time_column(tmp_path, stamps):
    text = "time,F,v\n" + "".join(f"{s},{i},{i + 10}\n" for i, s in enumerate(stamps))
    got, out = imported(tmp_path, "d.csv", text, "--map", "F=wheel/force", "--map", "v=vehicle/speed")
    want = [_unix_ns(s) for s in stamps]
    assert got == {"/wheel/force": [(n, float(i)) for i, n in enumerate(want)],
                   "/vehicle/speed": [(n, float(i + 10)) for i, n in enumerate(want)]}
    assert "d.csv: column 1 ('time'): date-time text, read as absolute time" in out
    naive = sum(not s.endswith("Z") and "+" not in s[10:] and "-" not in s[10:] for s in stamps)
    assert (f"{naive} of 3 without a zone, taken as UTC" in out) == bool(naive)
    # absolute: --epoch does not move them (1999 is below 1e9 s and still absolute)
    got, _ = imported(tmp_path, "e.csv", text, "--map", "v=vehicle/speed", "--epoch", "100")
    assert [n for n, _ in got["/vehicle/speed"]] == want


def test_date_times_exact_to_the_microsecond_at_1_khz(tmp_path):
    """At Unix times a float of seconds is 238 ns coarse: each stamp must be the text's exactly."""
    import datetime as dt

    t0 = dt.datetime(2026, 12, 25, 10, 0, 0)
    jitter = [dt.timedelta(microseconds=1000 * i + (i * 37) % 200) for i in range(2000)]
    stamps = [(t0 + d).isoformat(sep=" ", timespec="microseconds") for d in jitter]
    text = "t;x\n" + "".join(f"{s};{i},5\n" for i, s in enumerate(stamps))  # ';' and decimal commas
    got, _ = imported(tmp_path, "k.csv", text, "--map", "x=measured/x1")
    assert got == {"/measured/x1": [(_unix_ns(s), i + 0.5) for i, s in enumerate(stamps)]}
    comma = "t;x\n2026-12-25 10:00:00,000001;1\n2026-12-25 10:00:00,000002;2\n"  # ISO allows ','
    got, _ = imported(tmp_path, "c.csv", comma, "--map", "x=measured/x1")
    assert [n for n, _ in got["/measured/x1"]] == [_unix_ns("2026-12-25 10:00:00.000001"),
                                                   _unix_ns("2026-12-25 10:00:00.000002")]
    got, out = imported(tmp_path, "nh.csv", "2026-12-25T10:00:00Z,1\n2026-12-25T10:00:01Z,2\n",
                        "--map", "2=measured/x1")  # no header: a first row of a date and a number is data
    assert len(got["/measured/x1"]) == 2 and "no header" in out


@pytest.mark.parametrize("unit", ["yyyy-mm-dd hh:mm:ss.ffffff", "[YYYY-MM-DD hh:mm:ss]", "UTC", "-", ""])
def test_a_units_row_above_date_times(tmp_path, unit):
    """The units row's cell of a date-time column is its format or zone: not used, not refused."""
    text = f"time,v\n{unit},km/h\n2026-12-25 10:00:00.000001,36\n2026-12-25 10:00:00.000002,72\n"
    got, out = imported(tmp_path, "f.csv", text, "--map", "v=vehicle/speed", "--scale", "v=0.25")
    assert got == {"/vehicle/speed": [(_unix_ns("2026-12-25 10:00:00.000001"), 9.0),
                                      (_unix_ns("2026-12-25 10:00:00.000002"), 18.0)]}
    assert "f.csv: row 2 holds units (" in out


@pytest.mark.parametrize("text,args,needle", [
    ("t,x\n2026-12-25T10:00:00,1\n2026-12-25T10:00:01,2\n", ["--time-unit", "ms"],
     "row 2, column 1 ('t'): date-time text ('2026-12-25T10:00:00'): --time-unit does not apply"),
    ("t,x\n2026-12-25T10:00:00,1\n12.5,2\n", [],
     "row 3, column 1 ('t'): not a date-time like row 2's ('12.5')"),
    ("t,x\n2026-12-25T10:00:00,1\n2026-12-25T25:00:00,2\n", [], "row 3, column 1 ('t'): not a date-time"),
    ("t,x\n2026-12-25T10:00:00,1\n,2\n", [], "row 3, column 1 ('t'): no time ('')"),
    ("t,x\n25.12.2026 10:00:00,1\n", [], "a date in a form not read ('25.12.2026 10:00:00'): the time "
                                         "column takes ISO 8601"),
    ("t,x\n10:00:00.5,1\n", [], "a time of day without a date ('10:00:00.5')"),
    ("t,x\n1969-12-31T23:59:59,1\n", [], "times out of range for a bag (before 1970 or after 2262)"),
])
def test_date_times_that_are_refused(tmp_path, text, args, needle):
    assert needle in refused(tmp_path, text, "--map", "x=vehicle/speed", *args)


def test_repeated_time_stamps_are_kept_and_counted(tmp_path):
    """A logger with 1 ms resolution at 1 kHz with jitter writes the same stamp twice: both rows
    are samples, and a bag may hold messages with equal stamps."""
    text = "t_ms,F\n0,1\n1,2\n1,3\n2,4\n4,5\n4,6\n"
    got, out = imported(tmp_path, "j.csv", text, "--map", "F=wheel/force", "--time-unit", "ms")
    ms = 1_000_000
    assert got == {"/wheel/force": [(E, 1.0), (E + ms, 2.0), (E + ms, 3.0), (E + 2 * ms, 4.0),
                                    (E + 4 * ms, 5.0), (E + 4 * ms, 6.0)]}
    assert ("j.csv: 2 row(s) repeat the time of the row before (first row 4, at 0.001 s): every row kept, "
            "as messages with equal stamps") in out
    f = tmp_path / "j.csv"
    code, out, err = run_cli("import-csv", str(f), "--map", "F=wheel/force", "--time-unit", "ms",
                             "--out", str(tmp_path / "jj"), "--json")
    assert code == 0, err
    info = json.loads(out)["files"][0]
    assert (info["repeated_times"], info["sorted_rows"], info["rows"]) == (2, 0, 6)


def test_decreasing_times_are_refused_unless_sort(tmp_path):
    text = "t,x\n0,1\n0.002,2\n0.001,3\n0.003,4\n0.003,5\n0.0025,6\n"
    err = refused(tmp_path, text, "--map", "x=vehicle/speed")
    assert ("r.csv: row 4, column 1 ('t'): time does not increase (0.001 s after 0.002 s in row 3): "
            "give --sort to sort the rows by time") in err
    got, out = imported(tmp_path, "s.csv", text, "--map", "x=vehicle/speed", "--sort")
    ms = 1_000_000
    assert got == {"/vehicle/speed": [(E, 1.0), (E + ms, 3.0), (E + 2 * ms, 2.0), (E + 2_500_000, 6.0),
                                      (E + 3 * ms, 4.0), (E + 3 * ms, 5.0)]}  # stable: 4 before 5
    assert ("s.csv: --sort: 2 row(s) were below a time before them (first row 4: 0.001 s after 0.002 s in "
            "row 3): the rows are sorted by time, equal times in the file's order") in out
    assert "1 row(s) repeat the time of the row before" in out
    # date-times too, and across two files each sorted on its own
    (tmp_path / "a.csv").write_text("t,x\n2026-12-25T10:00:02Z,2\n2026-12-25T10:00:01Z,1\n")
    (tmp_path / "b.csv").write_text("t,T\n1,-29\n0,-30\n")
    code, out, err = run_cli("import-csv", str(tmp_path / "a.csv"), "--map", "x=vehicle/speed", "--csv",
                             str(tmp_path / "b.csv"), "--map", "T=ambient/temperature", "--sort",
                             "--out", str(tmp_path / "two"), "--json")
    assert code == 0, err
    a0 = _unix_ns("2026-12-25T10:00:01Z")
    assert read_both(tmp_path / "two") == {"/vehicle/speed": [(a0, 1.0), (a0 + 10**9, 2.0)],
                                           "/ambient/temperature": [(E, -30.0), (E + 10**9, -29.0)]}
    assert [f["sorted_rows"] for f in json.loads(out)["files"]] == [1, 1]
    err = refused(tmp_path, (tmp_path / "a.csv").read_text(), "--map", "x=vehicle/speed")
    assert "time does not increase ('2026-12-25T10:00:01Z' after '2026-12-25T10:00:02Z' in row 2)" in err
