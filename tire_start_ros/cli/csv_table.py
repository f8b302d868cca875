"""Reading the CSV files real loggers write, for ``tire-start import-csv``.

Excel in Europe writes ``;`` and decimal commas, DAQ exports use tabs and ``#`` comment lines,
Windows tools write cp1252 text, and some loggers write no header at all. This module turns such
a file into rows of cells; what the cells mean is the importer's business.
"""

from __future__ import annotations

import contextlib
import csv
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


def _is_numbers(cells: list[str], decimal: str) -> bool:
    """True if every non-empty cell is a number: such a first row is data, not a header (a number
    with the other decimal mark too, so that the error names it rather than taking it as a name)."""
    filled = [c.strip() for c in cells if c.strip()]
    try:
        for c in filled:
            with contextlib.suppress(DotInDecimalCommaError):
                parse_number(c, decimal)
    except ValueError:
        return False
    return bool(filled)


_COMMA_NUMBER = re.compile(r"^[+-]?\d*,\d+([eE][+-]?\d+)?$|^[+-]?\d{1,3}(\.\d{3})+,\d*$")


def _decimal_mark(rows: list[tuple[int, list[str]]], delimiter: str) -> str:
    """The decimal mark of a file not told it: a comma when the delimiter is not one and some
    cell is a number with a decimal comma (``1,25``, ``1.000,5``), else a point (LabVIEW and DAQ
    tab exports write points; a German export writes commas)."""
    if delimiter == ",":
        return "."
    return "," if any(_COMMA_NUMBER.match(c.strip()) for _, row in rows for c in row) else "."


def read_table(path: Path, delimiter: str | None = None, decimal: str | None = None) -> Table:
    """The file's rows; ``None`` means detect (the delimiter) or follow the delimiter (decimal:
    a comma only when the delimiter is not a comma). ``#`` lines before the header are skipped.
    """
    notes: list[str] = []
    try:
        text = _decode(path, path.read_bytes(), notes)
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    lines = io.StringIO(text, newline="").readlines()
    for i, line in enumerate(lines):  # blank out leading comments: row numbers stay line numbers
        if line.lstrip().startswith("#"):
            lines[i] = "\n"
        elif line.strip():
            break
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
        return Table(None, first_row, rows, delimiter, decimal, notes)
    return Table([h.strip() for h in first], first_row, rows[1:], delimiter, decimal, notes)
