"""``tire-start import-csv``: turn CSV logs into a bag of the contract's topics (§2)."""

from __future__ import annotations

import argparse
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from tire_start_ros.cli.common import UserError, print_json
from tire_start_ros.cli.csv_table import (
    DELIMITERS,
    DotInDecimalCommaError,
    Table,
    parse_datetime_ns,
    parse_number,
    read_table,
)

# Relative CSV times (below 1e9 s) are placed after this epoch: 2000-01-01T00:00:00Z.
DEFAULT_EPOCH_S = 946_684_800
_ABSOLUTE_S = 1e9
# A bag stamps in signed 64-bit nanoseconds: times (s) beyond this cannot be stored (the year 2262).
BAG_TIME_LIMIT_S = 2**63 / 1e9
# header.stamp.sec is an int32: a stamped type (wheel/force, temperature, pressure) ends in 2038.
_STAMP_LIMIT_NS = 2**31 * 10**9

HELP = """\
Each CSV file forms a group with the options that follow it: FILE.csv is the first group, and
every --csv FILE starts another. --map, --time-column, --time-unit, --scale, --delimiter and
--decimal apply to the group they follow.
COLUMN is the exact header text or a 1-based column number (use numbers for long or repeated
headers: a repeated name is refused). The time column cannot also be mapped. The message type of
each topic comes from the contract's table; the CSV value is force.z (wheel/force), temperature,
fluid_pressure or data. Log time (and header.stamp where the type has one) is the time column in
--time-unit (default seconds; --scale on the time column multiplies it instead). Per file, times
below 1e9 s are relative and are offset by --epoch (default 946684800 s = 2000-01-01T00:00:00Z),
times above are taken as Unix time.

The file: columns separated by ',', ';' or tab (detected; --delimiter forces one), numbers with
a decimal point, or a decimal comma when the delimiter is not ',' (--decimal forces one). With a
decimal comma a '.' may only group thousands (1.000,5 is 1000.5; a note counts such cells); any
other '.' is refused (give --decimal .). '#' lines are skipped, before the header and between
the data (the summary counts those). A first row of numbers only is data (no header: give
columns by number). A row of units under the header (s,N,m or [s],[N],[m]) is skipped; the time
column's unit there (s, ms, us, ns) is used as --time-unit would be (a different --time-unit is
an error), and a mapped column in another unit than its topic's (mm for measured/x1, kN for
wheel/force) is refused until --scale gives the factor. A first column without a header that
counts 0, 1, 2, ... is a row index (pandas writes one): refused unless --time-column is given.
Text that is not UTF-8 is read as cp1252 (a note says so).
The time column may hold ISO 8601 date-times (2026-12-25T10:00:00.123456, 2026-12-25 10:00:00.123,
with Z or +01:00, or none: then UTC): absolute times, exact to the digit, never moved by --epoch.
Rows with the same time as the row before are kept (equal stamps; the summary counts them). A
time below the row before is refused unless --sort is given: then the rows are sorted by time
(stable: equal times keep the file's order) and the summary counts the rows that moved.
An empty cell, or NaN, in a mapped column is no sample: that topic gets no message at that row
(a 1 Hz temperature beside 200 Hz data); the summary counts them per topic.

Example (the Quanser rig):
  tire-start import-csv run1_plates.csv --map 2=road/height --map 4=measured/x1 --time-column 1
      --map 6=measured/x2 --csv run1_actuator.csv --map 2=suspension/actuator_force --out run1
"""

# Units per second: dividing by an exact integer keeps 1718000000250 ms at exactly .25 s.
TIME_UNITS = {"s": 1, "ms": 1000, "us": 10**6, "ns": 10**9}
# A time header such as "t_ms", "time [ms]" or "stamp (us)": the unit it names.
_UNIT_IN_NAME = re.compile(r"(?:^|[_\s\[(])(ms|us|[µμ]s|ns)[\])]?$")
_UNIT_WORD = {"ms": "milliseconds", "us": "microseconds", "ns": "nanoseconds", "s": "seconds"}
# A units row's word for the time column (lower case) -> --time-unit; and the ones --scale needs.
_TIME_UNIT_TEXT = {
    **dict.fromkeys(("s", "sec", "secs", "second", "seconds"), "s"),
    **dict.fromkeys(("ms", "msec", "msecs", "millisecond", "milliseconds"), "ms"),
    **dict.fromkeys(("us", "µs", "μs", "usec", "usecs", "microsecond", "microseconds"), "us"),
    **dict.fromkeys(("ns", "nsec", "nsecs", "nanosecond", "nanoseconds"), "ns")}
_TIME_SCALE_TEXT = {"min": 60, "h": 3600, "hr": 3600, "hrs": 3600, "hour": 3600, "hours": 3600}
# Each contract topic's unit (§2): a units row's word for it as written (same), or the factor
# --scale needs; temperatures in K or °F need an offset, which --scale cannot give.
_LENGTH = {"same": {"m"}, "factor": {"mm": 1e-3, "cm": 1e-2, "dm": 0.1, "µm": 1e-6, "μm": 1e-6,
                                     "um": 1e-6, "km": 1e3, "in": 0.0254}}
_FORCE = {"same": {"N"}, "factor": {"kN": 1e3, "daN": 10.0, "mN": 1e-3, "lbf": 4.4482216152605}}
_CELSIUS = {"same": {"°C", "℃", "degC", "deg C", "C", "Celsius", "°"}, "offset": {"K", "°F", "degF", "F"}}
_TOPIC_UNITS: dict[str, tuple[str, dict]] = {
    "wheel/force": ("N", _FORCE), "suspension/actuator_force": ("N", _FORCE),
    "suspension/tire_wrench": ("N", _FORCE), "suspension/strut_wrench": ("N", _FORCE),
    "road/height": ("m", _LENGTH), "measured/x1": ("m", _LENGTH), "measured/x2": ("m", _LENGTH),
    "suspension/x1": ("m", _LENGTH), "suspension/x2": ("m", _LENGTH),
    "ambient/temperature": ("°C", _CELSIUS), "measured/tire_temperature": ("°C", _CELSIUS),
    "tire/temperature": ("°C", _CELSIUS),
    "measured/tire_pressure": ("Pa", {"same": {"Pa"}, "factor": {
        "kPa": 1e3, "hPa": 100.0, "MPa": 1e6, "mbar": 100.0, "bar": 1e5, "psi": 6894.757293168}}),
    "tire/pressure": ("Pa", {"same": {"Pa"}, "factor": {"kPa": 1e3, "hPa": 100.0, "bar": 1e5}}),
    "vehicle/speed": ("m/s", {"same": {"m/s", "m s-1", "m*s^-1", "m·s^-1", "m/sec", "mps"},
                              "factor": {"km/h": 1 / 3.6, "kph": 1 / 3.6, "kmh": 1 / 3.6, "mph": 0.44704}}),
    "tire/stiffness": ("N/m", {"same": {"N/m"}, "factor": {"kN/m": 1e3, "N/mm": 1e3, "kN/mm": 1e6}}),
    "tire/damping": ("N·s/m", {"same": {"N·s/m", "N*s/m", "Ns/m", "N s/m"}, "factor": {"kN·s/m": 1e3,
                                                                                      "kNs/m": 1e3}}),
}


@dataclass
class _Group:
    path: Path
    maps: list[tuple[str, str]] = field(default_factory=list)
    scales: dict[str, float] = field(default_factory=dict)
    time_column: str | None = None  # None: not given (the first column)
    time_unit: str | None = None  # None: not given (seconds)
    delimiter: str | None = None  # None: detect
    decimal: str | None = None  # None: follow the delimiter
    sort: bool = False  # --sort: rows out of time order are sorted, not refused


@dataclass
class _Loaded:
    """One CSV group read: its rows in time order (after --sort), times two ways."""

    times: list[float]  # s: relative, or Unix time
    ns: list[int]  # the same in integer nanoseconds (exact for date-time text), before --epoch
    values: dict[str, list[float]]  # topic -> value per row; NaN is no sample
    tname: str  # the time column, for messages
    absolute: bool  # date-time text: Unix time whatever its value
    info: dict  # what the summary counts for this file (--json "files")


class _Event(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):  # noqa: ANN001
        events = getattr(namespace, "events", None) or []
        events.append((self.dest, values))
        namespace.events = events


def _delimiter(text: str) -> str:
    try:
        return DELIMITERS[text.lower()]
    except KeyError:
        raise argparse.ArgumentTypeError("choose ',', ';' or tab ('\\t' or 'tab')") from None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import-csv", help="turn CSV logs into a bag of the contract's topics",
        description="Turn one or more CSV logs into a rosbag2 MCAP bag of the contract's topics.",
        epilog=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", type=Path, metavar="FILE.csv", help="the first CSV file")
    p.add_argument("--csv", dest="csv", action=_Event, type=Path, metavar="FILE",
                   help="another CSV file; the options after it apply to it")
    p.add_argument("--map", dest="map", action=_Event, metavar="COLUMN=TOPIC", required=True,
                   help="write COLUMN to TOPIC (repeatable)")
    p.add_argument("--time-column", dest="time", action=_Event, metavar="COLUMN",
                   help="the time column (default: the first column)")
    p.add_argument("--time-unit", dest="time_unit", action=_Event, choices=tuple(TIME_UNITS),
                   help="unit of the time column (default s); a header such as t_ms needs it")
    p.add_argument("--scale", dest="scale", action=_Event, metavar="COLUMN=K",
                   help="multiply COLUMN by K before writing (repeatable; also the time column)")
    p.add_argument("--delimiter", dest="delimiter", action=_Event, type=_delimiter, metavar="{,|;|tab}",
                   help="the column separator (default: detected among ',', ';' and tab)")
    p.add_argument("--decimal", dest="decimal", action=_Event, choices=(".", ","),
                   help="the decimal mark (default: found from the cells; ',' only when the delimiter "
                        "is not ',')")
    p.add_argument("--namespace", default=None, metavar="NS",
                   help="write the mapped topics under /NS (one corner of a car: /front_left/measured/x1);"
                        " a topic mapped with a leading '/' stays at the root (/ambient/temperature)")
    p.add_argument("--out", type=Path, required=True, help="the bag directory to create")
    p.add_argument("--epoch", type=float, default=None,
                   help=f"seconds added to relative times (default {DEFAULT_EPOCH_S})")
    p.add_argument("--sort", action="store_true",
                   help="sort each file's rows by time (stable) instead of refusing a time below the "
                        "row before; the summary counts the rows moved")
    p.add_argument("--compression", choices=("zstd", "none"), default="zstd")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run, events=None)


def _split(text: str, what: str) -> tuple[str, str]:
    col, sep, rest = text.rpartition("=")
    if not sep or not col.strip() or not rest.strip():
        raise UserError(f"--{what} expects COLUMN={'TOPIC' if what == 'map' else 'K'}, got {text!r}")
    return col.strip(), rest.strip()


def _groups(args: argparse.Namespace) -> list[_Group]:
    groups = [_Group(args.file)]
    for kind, value in args.events or []:
        g = groups[-1]
        if kind == "csv":
            groups.append(_Group(value))
        elif kind == "map":
            g.maps.append(_split(value, "map"))
        elif kind == "scale":
            col, k = _split(value, "scale")
            try:
                g.scales[col] = float(k)
            except ValueError:
                raise UserError(f"--scale {value}: {k!r} is not a number") from None
            if not math.isfinite(g.scales[col]):
                raise UserError(f"--scale {value}: the factor must be finite")
        elif kind == "time":
            g.time_column = value.strip()
        else:  # time_unit, delimiter, decimal
            setattr(g, kind, value)
    for g in groups:
        if not g.maps:
            raise UserError(f"{g.path}: no --map for this file")
        g.sort = bool(getattr(args, "sort", False))
    return groups


def _column(path: Path, table: Table, spec: str) -> tuple[int, str]:
    """(0-based index, name for messages) of a column given by header text or 1-based number."""
    header, row = table.header, table.header_row
    width = len(header) if header is not None else len(table.rows[0][1])
    if header is not None and spec in header:
        found = [str(i + 1) for i, h in enumerate(header) if h == spec]
        if len(found) > 1:  # taking the first would be a guess the user never sees
            numbers = ", ".join(found[:-1]) + " or " + found[-1]
            raise UserError(f"{path}: row {row}: column {spec!r} is ambiguous, the header repeats it "
                            f"(columns {', '.join(found)}): give the column by number: {numbers}")
        return header.index(spec), repr(spec)
    if spec.isdigit():
        i = int(spec)
        if 1 <= i <= width:
            return i - 1, f"{i} ({header[i - 1]!r})" if header and header[i - 1] else str(i)
        hint = f": not separated by {table.delimiter!r}? see --delimiter" if width == 1 else ""
        raise UserError(f"{path}: row {row}: no column {i} (the file has {width} columns{hint})")
    if header is None:
        raise UserError(f"{path}: no column {spec!r}: the file has no header (row {row} is numbers), "
                        f"give columns by number (1 to {width})")
    listed = ", ".join(f"{i + 1}={h!r}" for i, h in enumerate(header[:12]))
    raise UserError(f"{path}: row {row}: no column {spec!r} (columns: {listed})")


def _cell(path: Path, row: list[str], r: int, idx: int, name: str) -> str:
    if idx >= len(row):
        raise UserError(f"{path}: row {r}, column {name}: missing (the row has {len(row)} cells)")
    return row[idx].strip()


def _number(path: Path, cell: str, r: int, name: str, decimal: str) -> float:
    """The cell's value; NaN for an empty cell or a literal NaN (no sample), else an error."""
    if not cell:
        return math.nan
    try:
        v = parse_number(cell, decimal)
    except DotInDecimalCommaError:
        raise UserError(f"{path}: row {r}, column {name}: a '.' in a number of a decimal-comma file "
                        f"({cell!r}): give --decimal . if '.' is the decimal point") from None
    except ValueError:
        raise UserError(f"{path}: row {r}, column {name}: not a number ({cell!r})") from None
    if math.isinf(v):
        raise UserError(f"{path}: row {r}, column {name}: not finite ({cell!r})")
    return v


def _time_factor(g: _Group, header_name: str | None, scale: float | None,
                 unit_cell: str = "", units_row: int | None = None,
                 tname: str = "") -> tuple[float, int, str]:
    """(K, units per second, the unit read): seconds are cell * K / units, from --scale K, from
    --time-unit or from the units row's cell for the time column.

    A header naming a unit (t_ms) without --time-unit is refused, not followed: a guess that is
    wrong for one logger makes every time 1000 times off without a word, while the refusal costs
    one option and names it. A units row is the logger saying it, so it is followed; a
    --time-unit that contradicts it is refused (one of the two is wrong).
    """
    if scale is not None and g.time_unit is not None:
        raise UserError(f"{g.path}: give --time-unit or --scale for the time column, not both")
    if scale is not None:
        return scale, 1, "--scale"
    told = None  # the units row's time unit
    cell = unit_cell.strip()
    if cell:
        told = _TIME_UNIT_TEXT.get(cell.lower())
        where = f"{g.path}: row {units_row}: the units row gives {cell!r} for the time column {tname}"
        if told is None and g.time_unit is None:
            k = _TIME_SCALE_TEXT.get(cell.lower())
            hint = (f"add --scale {tname.split()[0]}={k} to read it in seconds" if k else
                    "give --time-unit if it is the time, or --time-column for the time column")
            raise UserError(f"{where}, not a unit of time (s, ms, us, ns): {hint}")
        if told is not None and g.time_unit is not None and told != g.time_unit:
            raise UserError(f"{where}, but --time-unit is {g.time_unit}: drop --time-unit, or check "
                            "which is right")
    if g.time_unit is None and header_name:
        m = _UNIT_IN_NAME.search(header_name.lower())
        if m:
            unit = "us" if m.group(1)[0] in "µμ" else m.group(1)
            if told is None:
                raise UserError(f"{g.path}: the time column {header_name!r} looks like {_UNIT_WORD[unit]}, "
                                f"not seconds: add --time-unit {unit} (or --time-unit s if it is seconds)")
            if told != unit:
                raise UserError(f"{g.path}: the time column {header_name!r} looks like {_UNIT_WORD[unit]}, "
                                f"its units row (row {units_row}) says {cell!r}: give --time-unit")
    unit = g.time_unit or told or "s"
    return 1.0, TIME_UNITS[unit], unit


def _unit_scale(g: _Group, table: Table, topic: str, idx: int, name: str, col: str,
                scaled: bool, unchecked: list[str]) -> None:
    """Refuse a mapped column whose units-row unit is not its topic's (mm for measured/x1) unless
    --scale gives the factor; a unit this table does not know goes to ``unchecked``."""
    unit = table.units[idx].strip() if table.units and idx < len(table.units) else ""
    if not unit:
        return
    want, known = _TOPIC_UNITS.get(topic, (None, {}))
    if want is None or unit in known.get("same", ()):
        return
    where = (f"{g.path}: row {table.units_row}: column {name} ({topic}) is in {unit!r} by the units row, "
             f"the topic is in {want}")
    if unit in known.get("offset", ()):
        raise UserError(f"{where}: convert the column to {want} first (--scale multiplies, it cannot "
                        "shift)")
    k = known.get("factor", {}).get(unit)
    if k is not None and not scaled:
        raise UserError(f"{where}: add --scale {col}={k:.10g}")
    if k is None and not scaled:
        unchecked.append(f"{name} {unit!r} ({topic}, in {want})")


def _row_index(table: Table, ti: int) -> bool:
    """True if column ``ti`` has no header and counts 0, 1, 2: pandas' ``to_csv(index=True)``
    writes such a row index first, and taken as seconds it makes 1 Hz data without a word."""
    if table.header is None or table.header[ti] or len(table.rows) < 3:
        return False
    return [row[ti].strip() if ti < len(row) else "" for _, row in table.rows[:3]] == ["0", "1", "2"]


def _out_of_range(g: _Group, tname: str, ts: list[float], in_seconds: bool) -> UserError:
    """The error for times a bag cannot stamp; when the column is read as seconds by default and
    would fit as ms, us or ns (epoch milliseconds, typically), it names that --time-unit."""
    msg = f"{g.path}: column {tname}: times out of range for a bag (before 1970 or after 2262)"
    for unit in ("ms", "us", "ns") if in_seconds else ():
        t0, t1 = ts[0] / TIME_UNITS[unit], ts[-1] / TIME_UNITS[unit]
        if t0 >= 0 and t1 < BAG_TIME_LIMIT_S:
            start = (time.strftime("Unix times from %Y-%m-%d %H:%M:%S UTC", time.gmtime(t0))
                     if t0 >= _ABSOLUTE_S else f"times from {t0:.10g} s")
            return UserError(f"{msg}; as {unit} they are {start}: add --time-unit {unit}")
    return UserError(msg)


def load_group(g: _Group, notes: list[str] | None = None) -> tuple[list[float], dict[str, list[float]]]:
    """(times in s, topic → values) of one CSV group; a NaN value is no sample at that row.

    Every problem names its row and column; what the reader chose (delimiter, encoding, no
    header, thousands separators) is appended to ``notes``.
    """
    got = _load(g, notes)
    return got.times, got.values


def _rows_text(rows: list[int]) -> str:
    shown = ", ".join(str(r) for r in rows[:5])
    return f"row {shown}" if len(rows) == 1 else f"rows {shown}" + (
        f" and {len(rows) - 5} more" if len(rows) > 5 else "")


def _load(g: _Group, notes: list[str] | None) -> _Loaded:
    """:func:`load_group`, with the times in integer ns, the time column's name for messages and
    the per-file counts."""
    from tire_start_ros.bags.topics import DIAGNOSTICS, topic_type

    table = read_table(g.path, g.delimiter, g.decimal)
    notes = notes if notes is not None else []
    notes += table.notes
    ti, tname = _column(g.path, table, g.time_column or "1")
    if g.time_column is None and _row_index(table, ti):
        raise UserError(f"{g.path}: column {ti + 1} has no header and counts 0, 1, 2, ...: a row index "
                        "(pandas to_csv writes one)? give --time-column")
    cols: list[tuple[str, int, str]] = []
    for col, topic in g.maps:
        try:
            if topic_type(topic) == DIAGNOSTICS:
                raise KeyError(topic)
        except KeyError:
            from tire_start_ros.bags.topics import VALUE_TOPICS

            raise UserError(f"--map {col}={topic}: not a topic of the contract "
                            f"(choose from {', '.join(VALUE_TOPICS)})") from None
        idx, name = _column(g.path, table, col)
        if idx == ti:  # its values would become the stamps and the real time column be ignored
            which = f"--time-column {g.time_column}" if g.time_column else "the first column, by default"
            raise UserError(f"{g.path}: --map {col}={topic}: column {name} is the time column ({which}): "
                            "give --time-column for the file's time column")
        cols.append((topic.strip("/"), idx, name))
    scales: dict[int, float] = {}  # by column index: a column given by name and by number is one
    for col, k in g.scales.items():
        idx, _ = _column(g.path, table, col)
        if idx != ti and idx not in {c[1] for c in cols}:
            raise UserError(f"--scale {col}=...: column {col!r} is neither mapped nor the time column "
                            f"in {g.path}")
        scales[idx] = k
    unchecked: list[str] = []
    for (col, _), (topic, idx, name) in zip(g.maps, cols, strict=True):
        _unit_scale(g, table, topic, idx, name, col, idx in scales, unchecked)
    if unchecked:
        notes.append(f"{g.path}: units not checked against the topics' (written as they are): "
                     + ", ".join(unchecked))
    if not table.rows:
        raise UserError(f"{g.path}: no data rows after the header"
                        + (f" and its units row (row {table.units_row})" if table.units_row else ""))
    first_r, first_row = table.rows[0]
    first_cell = first_row[ti].strip() if ti < len(first_row) else ""
    dated = parse_datetime_ns(first_cell) is not None
    if dated:
        if g.time_unit is not None or ti in scales:
            option = "--time-unit" if g.time_unit is not None else "--scale"
            raise UserError(f"{g.path}: row {first_r}, column {tname}: date-time text ({first_cell!r}): "
                            f"{option} does not apply to it")
        t_mult, per_s, unit = 1.0, 1, "date-time"
    else:
        _refuse_other_dates(g.path, first_r, tname, first_cell)
        t_mult, per_s, unit = _time_factor(
            g, table.header[ti] if table.header else None, scales.get(ti),
            table.units[ti] if table.units and ti < len(table.units) else "", table.units_row, tname)
    grouped: list[tuple[int, str, str]] = []  # (row, column, cell) read with thousands separators

    def value(row: list[str], r: int, idx: int, name: str) -> float:
        cell = _cell(g.path, row, r, idx, name)
        v = _number(g.path, cell, r, name, table.decimal)
        if table.decimal == "," and "." in cell:
            grouped.append((r, name, cell))
        return v

    rows: list[int] = []
    tcells: list[str] = []  # the time cells as written, for messages
    times: list[float] = []
    stamps: list[int] = []  # date-time text only: exact ns
    naive = 0
    values: dict[str, list[float]] = {c[0]: [] for c in cols}
    for r, row in table.rows:
        if dated:
            cell = _cell(g.path, row, r, ti, tname)
            got = parse_datetime_ns(cell)
            if got is None:
                what = "no time" if not cell or cell.lower() == "nan" else "not a date-time like row " \
                    f"{first_r}'s"
                raise UserError(f"{g.path}: row {r}, column {tname}: {what} ({cell!r})")
            stamps.append(got[0])
            naive += got[1]
            times.append(got[0] / 1e9)
        else:
            t = value(row, r, ti, tname) * t_mult / per_s
            if math.isnan(t):
                raise UserError(f"{g.path}: row {r}, column {tname}: no time ({row[ti].strip()!r})")
            times.append(t)
        rows.append(r)
        tcells.append(row[ti].strip())
        for topic, idx, name in cols:
            values[topic].append(value(row, r, idx, name) * scales.get(idx, 1.0))
    for topic, _, name in cols:
        if all(math.isnan(v) for v in values[topic]):
            raise UserError(f"{g.path}: column {name} ({topic}): every cell is empty or NaN")
    if not dated:
        if not (abs(min(times)) < BAG_TIME_LIMIT_S and abs(max(times)) < BAG_TIME_LIMIT_S):
            # checked before converting: 1e299 s is finite, its nanoseconds are not
            raise _out_of_range(g, tname, [min(times), max(times)],
                                g.time_unit is None and unit == "s" and ti not in scales)
        stamps = [_ns(t) for t in times]
    info: dict = {"path": str(g.path), "rows": len(rows), "time": unit, "units_row": table.units_row,
                  "comment_lines": len(table.comments), "sorted_rows": 0, "repeated_times": 0}

    def shown(i: int) -> str:
        """Row i's time as the file writes it (date-time text) or in seconds."""
        return repr(tcells[i]) if dated else f"{times[i]:.10g} s"

    # Rows below the highest time before them: refused, or with --sort moved up (stably).
    late: list[int] = []
    top = 0
    for i in range(1, len(stamps)):
        if stamps[i] < stamps[top]:
            late.append(i)
        else:
            top = i
    if late and not g.sort:
        i = late[0]
        before = max(range(i), key=lambda j: (stamps[j], -j))
        raise UserError(f"{g.path}: row {rows[i]}, column {tname}: time does not increase ({shown(i)} after "
                        f"{shown(before)} in row {rows[before]}): give --sort to sort the rows by time")
    if late:
        i = late[0]
        before = max(range(i), key=lambda j: (stamps[j], -j))
        notes.append(f"{g.path}: --sort: {len(late)} row(s) were below a time before them (first row "
                     f"{rows[i]}: {shown(i)} after {shown(before)} in row {rows[before]}): the rows are "
                     "sorted by time, equal times in the file's order")
        order = sorted(range(len(stamps)), key=lambda j: stamps[j])  # stable
        rows, times, stamps = [rows[j] for j in order], [times[j] for j in order], [stamps[j] for j in order]
        tcells = [tcells[j] for j in order]
        values = {k: [v[j] for j in order] for k, v in values.items()}
        info["sorted_rows"] = len(late)
    repeats = [i for i in range(1, len(stamps)) if stamps[i] == stamps[i - 1]]
    if repeats:
        info["repeated_times"] = len(repeats)
        notes.append(f"{g.path}: {len(repeats)} row(s) repeat the time of the row before (first row "
                     f"{rows[repeats[0]]}, at {shown(repeats[0])}): "
                     "every row kept, as messages with equal stamps")
    if table.comments:
        notes.append(f"{g.path}: {len(table.comments)} '#' comment line(s) inside the data skipped "
                     f"({_rows_text(table.comments)})")
    if dated:
        zone = f"; {naive} of {len(rows)} without a zone, taken as UTC" if naive else ""
        notes.append(f"{g.path}: column {tname}: date-time text, read as absolute time{zone}")
    elif table.units and ti < len(table.units) and table.units[ti].strip() and g.time_unit is None \
            and ti not in scales:
        notes.append(f"{g.path}: the time column {tname} is in {unit}, as its units row (row "
                     f"{table.units_row}) says")
    if grouped:
        r, name, cell = grouped[0]
        notes.append(f"{g.path}: '.' read as a thousands separator in {len(grouped)} cells (row {r}, "
                     f"column {name}: {cell!r} is {parse_number(cell, ','):.10g}); "
                     "give --decimal . if '.' is the decimal point")
    return _Loaded(times, stamps, values, tname, dated, info)


# Dates and times written another way than ISO 8601: 25.12.2026 10:00, 12/25/2026 10:00:00 AM, or
# a time of day alone. Read as numbers they fail anyway; the error says what would work.
_OTHER_DATE = re.compile(r"\d{1,4}[./-]\d{1,2}[./-]\d{1,4}([ T]+\d{1,2}:\d{2}.*)?")
_TIME_OF_DAY = re.compile(r"\d{1,2}:\d{2}(:\d{2}([.,]\d+)?)?")


def _refuse_other_dates(path: Path, r: int, tname: str, cell: str) -> None:
    if _OTHER_DATE.fullmatch(cell):
        raise UserError(f"{path}: row {r}, column {tname}: a date in a form not read ({cell!r}): the time "
                        "column takes ISO 8601 (2026-12-25T10:00:00.123, Z or +01:00 for the zone) or "
                        "numbers (seconds, or see --time-unit)")
    if _TIME_OF_DAY.fullmatch(cell):
        raise UserError(f"{path}: row {r}, column {tname}: a time of day without a date ({cell!r}): write "
                        "ISO 8601 date-times (2026-12-25T10:00:00.123) or seconds")


def _ns(t: float) -> int:
    """Nanoseconds of ``t`` s; whole and fractional seconds apart, since at Unix times t * 1e9 is
    a float 256 ns coarse (1718000000.25 s would become ...249999872 ns)."""
    whole = math.floor(t)
    return int(whole) * 10**9 + round((t - whole) * 1e9)


def run(args: argparse.Namespace) -> int:
    from tire_start_ros.bags.cdr import encode_value  # the CDR without rclpy: a plain install imports too
    from tire_start_ros.bags.topics import qualify, topic_type
    from tire_start_ros.bags.writer import BagWriteError, BagWriter

    groups = _groups(args)
    space = (args.namespace or "").strip("/")
    if space and not all(part.isidentifier() for part in space.split("/")):
        raise UserError(f"--namespace {args.namespace!r}: not a ROS namespace (letters, digits, '_', '/')")
    seen: dict[str, Path] = {}
    stored: dict[str, str] = {}  # the contract's name -> the name in the bag
    for g in groups:
        for _, topic in g.maps:
            key = topic.strip("/")
            if key in seen:
                raise UserError(f"topic {key} is mapped twice ({seen[key]} and {g.path})")
            seen[key] = g.path
            stored[key] = f"/{space}/{key}" if space and not topic.startswith("/") else f"/{key}"
    notes: list[str] = []
    loaded = [_load(g, notes) for g in groups]
    if args.out.exists():
        raise UserError(f"{args.out} already exists; choose a new bag path")
    # each file its own kind (the help says so); date-time text is always absolute
    relative = [not got.absolute and got.times[0] < _ABSOLUTE_S for got in loaded]
    epoch = args.epoch if args.epoch is not None else (DEFAULT_EPOCH_S if any(relative) else 0.0)
    if not math.isfinite(epoch):
        raise UserError("--epoch must be finite")
    if not abs(epoch) < BAG_TIME_LIMIT_S:
        raise UserError(f"--epoch {epoch:g}: times out of range for a bag (before 1970 or after 2262)")
    epoch_ns = int(round(epoch * 1e9))
    if args.epoch is not None and not any(relative):
        notes.append("--epoch is not used: every file has absolute (Unix) times")
    if any(relative) and not all(relative):
        rel = ", ".join(str(g.path) for g, r in zip(groups, relative, strict=True) if r)
        hint = "" if args.epoch is not None else "; give --epoch to line them up"
        notes.append(f"relative times ({rel}) are placed after --epoch {epoch:.10g} s, the other files "
                     f"keep their Unix times{hint}")
    events = []
    empty: dict[str, int] = {}
    for g, got, rel in zip(groups, loaded, relative, strict=True):
        vals, tname = got.values, got.tname
        offset = epoch_ns if rel else 0
        ns = [offset + n for n in got.ns]
        plus = f" with --epoch {epoch:.10g} s added" if rel else ""
        if ns[0] < 0 or ns[-1] >= 2**63:  # times in order (sorted if need be): the ends are the extremes
            raise UserError(f"{g.path}: column {tname}: times out of range for a bag "
                            f"(before 1970 or after 2262){plus}")
        stamped = [t for t in vals if topic_type(t) != "std_msgs/msg/Float64"]
        if stamped and ns[-1] >= _STAMP_LIMIT_NS:
            raise UserError(f"{g.path}: column {tname}: times after 2038-01-19{plus}, beyond the header "
                            f"stamp of {stamped[0]} (its seconds are a signed 32-bit integer)")
        for topic, vs in vals.items():
            events += [(n, topic, v) for n, v in zip(ns, vs, strict=True) if not math.isnan(v)]
            empty[topic] = sum(math.isnan(v) for v in vs)
    events.sort(key=lambda e: e[0])  # stable: equal times keep file and column order
    try:
        with BagWriter(args.out, compression=args.compression, wall_clock=False) as w:
            for topic in seen:
                w.add_topic(stored[topic], topic_type(topic))
            for n, topic, v in events:
                w.write(stored[topic], encode_value(topic_type(topic), v, n), n)
            counts = w.counts
    except BagWriteError as exc:
        raise UserError(str(exc)) from None
    doc = {"out": str(args.out), "epoch_s": epoch,
           "topics": {qualify(stored[t]): counts[qualify(stored[t])] for t in seen},
           "empty_cells": {qualify(stored[t]): empty[t] for t in seen},
           "start_ns": events[0][0], "end_ns": events[-1][0], "notes": notes,
           "files": [got.info for got in loaded]}
    if args.json:
        print_json(doc)
    else:
        for n in notes:
            print(f"note: {n}")
        for t, n in doc["topics"].items():
            k = doc["empty_cells"][t]
            print(f"{t}: {n} messages" + (f" ({k} empty or NaN cells: no sample there)" if k else ""))
        print(f"wrote {args.out}")
    return 0
