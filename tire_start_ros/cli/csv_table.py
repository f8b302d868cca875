"""Reading the CSV files real loggers write, for ``tire-start import-csv``.

Excel in Europe writes ``;`` and decimal commas, DAQ exports use tabs and ``#`` comment lines
(at the top and between the data), LabVIEW writes a units row under the header, Windows tools
write cp1252 text, and some loggers write no header at all. This module turns such a file into
rows of cells; what the cells mean is the importer's business.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as dt
import io
import re
from dataclasses import dataclass, field
from pathlib import Path

from tire_start_ros.cli.common import UserError

DELIMITERS = {",": ",", ";": ";", "\t": "\t", "tab": "\t", "\\t": "\t"}
_NAMES = {",": "','", ";": "';'", "\t": "tab"}
_SNIFF_LINES = 6


@dataclass
class Table:
    """The rows of one CSV file; row numbers are the file's line numbers (1-based)."""

    header: list[str] | None  # None: the first row is data (columns by number only)
    header_row: int  # the header's row number, or the first data row's when there is none
    rows: list[tuple[int, list[str]]]  # (row number, cells) of the non-blank data rows
    delimiter: str
    decimal: str
    notes: list[str] = field(default_factory=list)
    # the row under the header when it holds units (s, N, [m], (°C)): its cells, brackets taken
    # off, one per header column ("" where none); None when there is no such row
    units: list[str] | None = None
    units_row: int | None = None
    comments: list[int] = field(default_factory=list)  # '#' lines after the first row: row numbers


def _decode(path: Path, data: bytes, notes: list[str]) -> str:
    """UTF-8 (with or without BOM), UTF-16 with a BOM (Excel's "Unicode text"), else cp1252.

    Windows tools write headers such as ``Temp (°C)`` in cp1252; refusing those helps nobody, but
    the user is told, since a wrong guess would show as odd characters in the header.
    """
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            return data.decode("utf-16")
        except UnicodeDecodeError as exc:
            raise UserError(f"{path}: not UTF-16 text despite its byte-order mark ({exc.reason})") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        pass
    for enc in ("cp1252", "latin-1"):  # latin-1 decodes any byte: the last resort
        try:
            text = data.decode(enc)
        except UnicodeDecodeError:
            continue
        notes.append(f"{path}: not UTF-8 text, read as {enc}")
        return text
    raise AssertionError("latin-1 decodes every byte")  # pragma: no cover


def _sniff(lines: list[str]) -> str:
    """The delimiter among tab, ``;`` and ``,`` that splits the first lines into equally many
    fields (more than one); tab and ``;`` first, since with a decimal comma a ``,`` also splits.
    """
    counts = {d: [len(r) for r in csv.reader(lines, delimiter=d)] for d in ("\t", ";", ",")}
    for d, n in counts.items():
        if n and n[0] > 1 and all(k == n[0] for k in n):
            return d
    best = max(counts, key=lambda d: counts[d][0] if counts[d] else 0)  # ragged rows: the header decides
    return best if counts[best] and counts[best][0] > 1 else ","


# German Excel groups thousands with '.': 1.000 or 1.000,5. Strict: a first group without a leading
# zero, then groups of exactly three digits, and no exponent, so that 0.005, 1.5 or 3.632E-05 (a
# decimal point) is not taken for one.
_THOUSANDS = re.compile(r"[+-]?[1-9]\d{0,2}(\.\d{3})+(,\d*)?")


class DotInDecimalCommaError(ValueError):
    """A '.' in a decimal-comma number that is not thousands grouping: the file's decimal mark is
    likely '.', and reading it either way would be a guess."""


def parse_number(cell: str, decimal: str) -> float:
    """``float`` of a stripped cell; with ``decimal == ","`` a comma is the decimal point and a
    '.' only a thousands separator (1.000,5 is 1000.5), else :class:`DotInDecimalCommaError`."""
    if decimal != ",":
        return float(cell)
    if "." in cell:
        if not _THOUSANDS.fullmatch(cell):
            try:
                float(cell)
            except ValueError:
                raise ValueError(cell) from None  # not a number at all, with either mark
            raise DotInDecimalCommaError(cell)
        cell = cell.replace(".", "")
    return float(cell.replace(",", "."))


# ISO 8601 date and time as loggers write it: 2026-12-25T10:00:00.123456, 2026-12-25 10:00:00,123,
# with or without a zone (Z, UTC, +01:00, +0100, +01). Seconds may be left out (10:00).
_DATETIME = re.compile(r"(\d{4})-(\d{2})-(\d{2})[Tt ](\d{2}):(\d{2})(?::(\d{2})(?:[.,](\d+))?)?"
                       r"\s*(?:([Zz]|UTC)|([+-])(\d{2})(?::?(\d{2}))?)?")
_EPOCH = dt.datetime(1970, 1, 1)


def parse_datetime_ns(cell: str) -> tuple[int, bool] | None:
    """(Unix time in integer nanoseconds, True if the text names no zone) of an ISO 8601 date-time
    cell, exact to the digit written (up to 9 decimals; more are rounded); None if it is not one.
    A time without a zone is UTC (the caller says so)."""
    m = _DATETIME.fullmatch(cell.strip())
    if not m:
        return None
    y, mo, d, h, mi = (int(m.group(i)) for i in range(1, 6))
    sec = int(m.group(6) or 0)
    try:
        delta = dt.datetime(y, mo, d, h, mi, sec) - _EPOCH  # validates: no 2026-13-01, no 25:00
    except ValueError:
        return None
    frac = m.group(7) or ""
    ns = int(frac[:9].ljust(9, "0")) + (len(frac) > 9 and frac[9] >= "5")
    ns += (delta.days * 86400 + delta.seconds) * 10**9
    if m.group(9):
        oh, om = int(m.group(10)), int(m.group(11) or 0)
        if oh > 23 or om > 59:
            return None
        ns -= (1 if m.group(9) == "+" else -1) * (oh * 3600 + om * 60) * 10**9
    return ns, not (m.group(8) or m.group(9))


def _is_numbers(cells: list[str], decimal: str) -> bool:
    """True if every non-empty cell is a number or an ISO date-time: such a first row is data, not
    a header (a number with the other decimal mark too, so that the error names it rather than
    taking it as a name)."""
    filled = [c.strip() for c in cells if c.strip()]
    try:
        for c in filled:
            if parse_datetime_ns(c) is None:
                with contextlib.suppress(DotInDecimalCommaError):
                    parse_number(c, decimal)
    except ValueError:
        return False
    return bool(filled)


# A unit cell: s, ms, µs, N, kN, m/s, m/s^2, m/s², °C, deg C, kPa, N*s/m, N·s/m, 1/min, %, '-'; or
# anything short in brackets: [s], (m), {N}, <V>. Short, so that a row of text data is not one.
_UNIT = re.compile(r"-|%|‰|1/[A-Za-z]\w{0,8}|[A-Za-zµμ°Ω℃][\w°µμΩ/·*^.²³%-]{0,11}(?: [A-Za-z°][\w/]{0,5})?")
_BRACKETED = re.compile(r"\[([^\]]{0,24})\]|\(([^)]{0,24})\)|\{([^}]{0,24})\}|<([^>]{0,24})>")
# The "unit" of a date-time column: its format (yyyy-mm-dd hh:mm:ss.fff, hh:mm:ss).
_DATE_FORMAT = re.compile(r"(?i)(?=.*(?:yy|hh))[ymdhnsfzt:.,\-/ ]{5,30}")


def _unit_of(cell: str) -> str | None:
    """The unit a cell of a units row names ("" for an empty cell or '-'), or None when the cell
    does not look like a unit."""
    c = cell.strip()
    if not c:
        return ""
    b = _BRACKETED.fullmatch(c)
    if b:
        inner = next(g for g in b.groups() if g is not None).strip()
        return "" if inner in ("", "-") else inner
    if _UNIT.fullmatch(c) or _DATE_FORMAT.fullmatch(c):
        return "" if c == "-" else c
    return None


def _units(cells: list[str], decimal: str) -> list[str] | None:
    """The units of a row under the header, or None when it is not a units row: not data (some
    cell is neither a number, a NaN nor a date-time) and every non-empty cell looks like a unit."""
    if _is_numbers(cells, decimal) or not any(c.strip() for c in cells):
        return None
    units = [_unit_of(c) for c in cells]
    if any(u is None for u in units):
        return None
    for c in cells:  # 'nan', 'inf' look like words; a row with one is data
        with contextlib.suppress(ValueError):
            parse_number(c.strip(), decimal)
            return None
    return [u or "" for u in units]


_COMMA_NUMBER = re.compile(r"^[+-]?\d*,\d+([eE][+-]?\d+)?$|^[+-]?\d{1,3}(\.\d{3})+,\d*$")


def _decimal_mark(rows: list[tuple[int, list[str]]], delimiter: str) -> str:
    """The decimal mark of a file not told it: a comma when the delimiter is not one and some
    cell is a number with a decimal comma (``1,25``, ``1.000,5``), else a point (LabVIEW and DAQ
    tab exports write points; a German export writes commas)."""
    if delimiter == ",":
        return "."
    return "," if any(_COMMA_NUMBER.match(c.strip()) for _, row in rows for c in row) else "."


# Excel writes its error values in cells (#N/A, #DIV/0!; German #NV, #WERT!): a line starting with
# one is data with a bad cell, not a comment.
_EXCEL_ERROR = re.compile(
    r"#(?:N/A|NV|VALUE!|WERT!|DIV/0!|REF!|BEZUG!|NAME\?|NUM!|ZAHL!|NULL!)(?=[,;\t\s]|$)")


def read_table(path: Path, delimiter: str | None = None, decimal: str | None = None) -> Table:
    """The file's rows; ``None`` means detect (the delimiter) or follow the delimiter (decimal:
    a comma only when the delimiter is not a comma). ``#`` lines are skipped wherever they are
    (those after the first row are counted in ``comments``); a units row under the header is
    taken off the data into ``units``.
    """
    notes: list[str] = []
    try:
        text = _decode(path, path.read_bytes(), notes)
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    lines = io.StringIO(text, newline="").readlines()
    comments: list[int] = []
    started = False
    for i, line in enumerate(lines):  # blank out comments: row numbers stay line numbers
        bare = line.lstrip()
        if bare.startswith("#") and not _EXCEL_ERROR.match(bare):
            lines[i] = "\n"
            if started:
                comments.append(i + 1)
        elif bare.strip():
            started = True
    try:
        if delimiter is None:
            delimiter = _sniff([ln for ln in lines if ln.strip()][:_SNIFF_LINES])
            if delimiter != ",":
                notes.append(f"{path}: columns separated by {_NAMES[delimiter]}")
        if decimal == "," and delimiter == ",":
            raise UserError(f"{path}: --decimal , needs a delimiter other than ',' (see --delimiter)")
        rows = [(r, row) for r, row in enumerate(csv.reader(lines, delimiter=delimiter), start=1)
                if any(c.strip() for c in row)]
        if decimal is None:
            decimal = _decimal_mark(rows, delimiter)
            if decimal == ",":
                notes.append(f"{path}: numbers with a decimal comma")
    except csv.Error as exc:
        raise UserError(f"{path}: not a readable CSV file ({exc})") from None
    if not rows:
        raise UserError(f"{path}: empty file (no rows besides comments and blank lines)")
    first_row, first = rows[0]
    if _is_numbers(first, decimal):
        notes.append(f"{path}: no header (row {first_row} is numbers): it is data, columns by number")
        return Table(None, first_row, rows, delimiter, decimal, notes, comments=comments)
    header = [h.strip() for h in first]
    data = rows[1:]
    units = _units(data[0][1], decimal) if data else None
    units_row = None
    if units is not None:
        units_row = data[0][0]
        units = (units + [""] * len(header))[:max(len(header), len(units))]
        data = data[1:]
        shown = ", ".join(u or "-" for u in units[:12]) + (", ..." if len(units) > 12 else "")
        notes.append(f"{path}: row {units_row} holds units ({shown}): not data")
    return Table(header, first_row, data, delimiter, decimal, notes, units, units_row, comments)
