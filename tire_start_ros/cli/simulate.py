"""``tire-start simulate``: the offline response to a step or to a CSV of inputs.

Writing the CSV used to take three quarters of the command's time (``f"{v:.17g}"`` per cell and
``csv.writer`` per row: ~3.5 s per 10^6 rows). :func:`format_csv_rows` builds the same text with
numpy, byte for byte, in about a tenth of that; :func:`read_input_csv` parses a plain numeric
input CSV with pyarrow where installed, else ``np.loadtxt``, and keeps the row-by-row reader for
everything else, so every message about a bad cell is the one it always was. numpy and the model
are imported in :func:`run`, so ``tire-start simulate --help`` does not pay for them.

(Just over 400 lines: the fast CSV reader and writer sit beside the careful reader whose messages
they must match; a shared CSV module is the next step if another command writes CSVs.)
"""

from __future__ import annotations

import argparse
import csv
import functools
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

from tire_start_ros.cli.common import UserError, print_json

if TYPE_CHECKING:
    import numpy as np

INPUT_COLUMNS = ("force", "road_height", "actuator_force")
# The choices of --method: tire_start_ros.model.simulate.METHODS (a test keeps them equal), named
# here so that building the parser does not import the model (scipy).
METHODS = ("state-space", "convolution", "toeplitz")
CSV_HEADER = ("t", "x1", "x2")
CSV_LINE_END = b"\r\n"  # csv.writer's default, which the command always wrote
CSV_CHUNK_ROWS = 16384  # rows formatted per numpy pass: small enough to stay in cache
# The seed's midpoint rectangles are off by about (|s|max dt)^2 / 24 of the response (measured against
# the exact ZOH state space: 1.2 % at |s| dt = 0.52, 8 % at 1.31, 38 % at 2.62); warn beyond this.
MIDPOINT_ERROR_WARN = 0.01


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="offline response x1, x2 to a step force or a CSV of inputs",
        description="Simulate the constant-coefficient quarter car (contract §1). Inputs are held "
        "from one sample to the next (zero-order hold); x at t_n depends on inputs before t_n.",
    )
    p.add_argument("--params", required=True,
                   help="parameter file, or a preset: adverse, normal, quanser_rig")
    p.add_argument(
        "--input", default="step",
        help="'step' (unit Heaviside force, the seed's H(t)) or a CSV with columns t and any of "
        "force [N], road_height [m], actuator_force [N] (uniform t)",
    )
    p.add_argument("--step-force", type=float, default=1.0, help="step height in N (default 1)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds, for --input step (default 10)")
    p.add_argument("--dt", type=float, default=1e-3, help="sample time in s, for --input step (default 1e-3)")
    p.add_argument("--method", choices=METHODS, default="state-space")
    p.add_argument("--out", type=Path,
                   help="CSV with columns t,x1,x2, 17 significant digits (default: stdout)")
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of the CSV")
    p.set_defaults(func=run)


# ----------------------------------------------------------------------------- reading the input


def read_input_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(t, u) from a CSV; every problem is reported with its row and column."""
    import numpy as np

    from tire_start_ros.model.simulate import input_matrix

    try:
        with path.open(newline="", encoding="utf-8") as fh:
            header_row = next(csv.reader(fh), None)
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    if header_row is None:
        raise UserError(f"{path}: empty file")
    header = [h.strip() for h in header_row]
    if "t" not in header:
        raise UserError(f"{path}: no 't' column (found: {', '.join(header)})")
    used = [c for c in INPUT_COLUMNS if c in header]
    if not used:
        raise UserError(f"{path}: no input column (need any of {', '.join(INPUT_COLUMNS)})")
    cols = {name: header.index(name) for name in ("t", *used)}
    data = _read_plain_numbers(path, list(cols.values()))
    if data is None:
        data = _read_cells_checked(path, cols)
    if len(data) < 2:
        raise UserError(f"{path}: need at least two rows of data")
    t = data[:, 0]
    dts = np.diff(t)
    bad = np.flatnonzero(dts <= 0)
    if bad.size:
        raise UserError(f"{path}: row {bad[0] + 3}, column 't': time does not increase")
    if np.ptp(dts) > 1e-6 * np.mean(dts):
        raise UserError(
            f"{path}: column 't' is not uniformly sampled (dt from {dts.min():g} to {dts.max():g} s)"
        )
    u = input_matrix(len(t), **{name: data[:, i + 1] for i, name in enumerate(used)})
    return t, u


# Bytes a plain numeric CSV body is made of. With only these, np.loadtxt and float() read every
# cell alike (both parse correctly rounded) and csv rows are the physical lines.
_PLAIN_BODY = b"0123456789.eE+-,\r\n"


def _read_plain_numbers(path: Path, indices: list[int]) -> np.ndarray | None:
    """The data rows' ``indices`` columns by ``np.loadtxt``, or None unless the file is plain.

    Plain: one header line, then only digits, signs, points, exponents, commas and line ends,
    every line (\\n or \\r\\n) one row, every cell finite. Anything else (quotes, blank lines, text,
    NaN, a short row) goes to :func:`_read_cells_checked`, which names the row and column.
    """
    import numpy as np

    try:
        raw = path.read_bytes()
    except OSError:
        return None
    body = raw.partition(b"\n")[2]
    if body.translate(None, _PLAIN_BODY):
        return None
    cr = body.count(b"\r")  # one-byte counts are fast; look for CRLF pairs only if there is a CR
    if cr and cr != body.count(b"\r\n"):
        return None
    rows = body.count(b"\n") + (0 if body.endswith(b"\n") or not body else 1)

    def complete(data: np.ndarray | None) -> bool:
        return data is not None and data.shape == (rows, len(indices)) and bool(np.isfinite(data).all())

    data = _read_plain_with_arrow(raw, indices)
    if complete(data):
        return data
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data": counted below
            data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=indices, comments=None,
                              ndmin=2, dtype=np.float64, encoding="utf-8")
    except ValueError:
        return None
    return data if complete(data) else None


def _read_plain_with_arrow(raw: bytes, indices: list[int]) -> np.ndarray | None:
    """The same columns by pyarrow's CSV reader where it is installed (the ``fleet`` extra), else None.

    About 5x faster than ``np.loadtxt`` on 10^6 rows (0.1-0.15 s against 0.66-0.75 s, plus 0.2 s to
    import it; issue 15). Its float parser rounds correctly, as ``float()`` does, so the values are
    the same doubles (tests/test_simulate_csv.py). Only for a body that passed the plain check; a
    row it cannot read (a short row, an empty cell) returns None and ``np.loadtxt`` decides."""
    try:
        import pyarrow as pa
        import pyarrow.csv as pa_csv
    except ImportError:
        return None
    import numpy as np

    names = [f"c{i}" for i in range(max(indices) + 1)]
    wanted = [names[i] for i in indices]
    try:
        table = pa_csv.read_csv(
            pa.BufferReader(raw),
            read_options=pa_csv.ReadOptions(skip_rows=1, column_names=names),
            parse_options=pa_csv.ParseOptions(delimiter=","),
            convert_options=pa_csv.ConvertOptions(column_types=dict.fromkeys(wanted, pa.float64()),
                                                  include_columns=wanted, strings_can_be_null=False,
                                                  quoted_strings_can_be_null=False))
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return None
    columns = [table.column(name) for name in wanted]
    if any(c.null_count for c in columns):
        return None
    return np.column_stack([c.to_numpy() for c in columns]) if columns else None


def _read_cells_checked(path: Path, cols: dict[str, int]) -> np.ndarray:
    """The slow, careful reader: csv rows, one float() per cell, the first bad cell reported."""
    import numpy as np

    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    data = np.zeros((len(rows) - 1, len(cols)))
    for r, row in enumerate(rows[1:], start=2):
        for c, (name, idx) in enumerate(cols.items()):
            try:
                value = float(row[idx])
            except (IndexError, ValueError):
                cell = row[idx] if idx < len(row) else "<missing>"
                raise UserError(f"{path}: row {r}, column {name!r}: not a number ({cell!r})") from None
            if not math.isfinite(value):
                raise UserError(f"{path}: row {r}, column {name!r}: not finite ({value})")
            data[r - 2, c] = value
    return data


# ----------------------------------------------------------------------------- writing the CSV


def write_csv(out: BinaryIO, columns: Sequence[np.ndarray], header: Sequence[str] = CSV_HEADER) -> None:
    """The header and the rows of ``columns``, each cell as ``"%.17g" % value``, CRLF lines."""
    out.write(",".join(header).encode("ascii") + CSV_LINE_END)
    n = len(columns[0])
    for start in range(0, n, CSV_CHUNK_ROWS):
        out.write(format_csv_rows([c[start:start + CSV_CHUNK_ROWS] for c in columns]))


def format_csv_rows(columns: Sequence[np.ndarray], line_end: bytes = CSV_LINE_END) -> bytes:
    """CSV lines of the rows of ``columns``: ``"%.17g,%.17g,...\\r\\n"``, built with numpy.

    17 significant digits read back to the same double (IEEE 754); the text is what ``%.17g``
    prints. Each value is laid out in four 64-bit words whose unused bytes are zero, and the
    zero bytes are deleted at the end (``bytes.translate``). Rows with NaN or Inf go through
    ``%`` formatting (the simulation never makes them; the input is checked).
    """
    import numpy as np

    cols = [np.ascontiguousarray(c, dtype=np.float64) for c in columns]
    if all(np.isfinite(c).all() for c in cols):
        ends = int.from_bytes(line_end.ljust(8, b"\0"), "little")
        words = np.empty((_WORDS_PER_VALUE * len(cols) + 1, len(cols[0])), dtype=np.uint64)
        try:
            for j, c in enumerate(cols):
                sep = ord(",") if j < len(cols) - 1 else 0
                _value_words(words[_WORDS_PER_VALUE * j:_WORDS_PER_VALUE * (j + 1)], c, sep)
        except ArithmeticError:  # not seen in testing; the text below is the same, only slower
            pass
        else:
            words[-1] = ends
            return words.T.tobytes().translate(None, b"\0")
    line = ",".join(["%.17g"] * len(cols)) + line_end.decode("ascii")
    return "".join([line % tuple(r) for r in np.column_stack(cols).tolist()]).encode("ascii")


_WORDS_PER_VALUE = 4  # sign and "0.000" | digits 0-7 and the point | digits 8-15 | 16, exponent, sep


@functools.cache
def _tables() -> dict[str, np.ndarray]:
    """Lookup tables of the formatter, built once (~30 ms): exact powers of ten and byte masks."""
    from fractions import Fraction

    import numpy as np

    def pow10(j: int) -> tuple[float, float, float]:
        # hi + lo = 10**j * 2**-s to 106 bits; the factor 2**s (exact) keeps both finite
        s = 600 if j > 250 else -600 if j < -250 else 0
        exact = Fraction(10) ** j / Fraction(2) ** s
        hi = float(exact)
        return hi, float(exact - Fraction(hi)), 2.0**s

    def masks(byte_kept) -> np.ndarray:
        """(3, 17): for index i = 0..16, the 24-byte digit string's kept bytes as 3 words."""
        rows = []
        for i in range(17):
            b = bytes(0xFF if byte_kept(i, pos) else 0 for pos in range(24))
            rows.append([int.from_bytes(b[8 * w:8 * w + 8], "little") for w in range(3)])
        return np.array(rows, dtype=np.uint64).T.copy()

    def exponent_word(k: int) -> int:
        """'e', sign and two or three digits, at bytes 2-6 of the last word; none if %g is fixed."""
        if -4 <= k <= 16:
            return 0
        text = b"e%+03d" % k
        return int.from_bytes(text, "little") << 16

    def prefix_word(k: int) -> int:
        """ "0." and -k - 1 zeros for fixed notation below 1, after the sign byte."""
        return int.from_bytes(b"0." + b"0" * (-k - 1), "little") << 8 if -4 <= k < 0 else 0

    hi, lo, scale = np.array([pow10(j) for j in range(_J_MIN, _J_MAX + 1)]).T.copy()
    ks = range(_K_MIN, _K_MAX + 1)
    dots = int.from_bytes(b"." * 8, "little")
    return {
        "hi": hi, "lo": lo, "scale": scale,
        # by decimal exponent k (index k - _K_MIN)
        "exponent": np.array([exponent_word(k) for k in ks], dtype=np.uint64),
        "prefix": np.array([prefix_word(k) for k in ks], dtype=np.uint64),
        # the index of the last digit before the point (fixed notation) or 0 (scientific)
        "point": np.array([k if -4 <= k <= 16 else 0 for k in ks], dtype=np.int64),
        # digits 0..m of the 17 (trailing zeros dropped)
        "keep": masks(lambda m, pos: pos <= m),
        # digits 0..d stay, the rest move up one byte for the point at byte d + 1 (d = 16: none)
        "low": masks(lambda d, pos: pos <= d),
        "dot": masks(lambda d, pos: pos == d + 1 and d < 16) & np.uint64(dots),
    }


_K_MIN, _K_MAX = -324, 308  # the decimal exponents of finite doubles
_J_MIN, _J_MAX = 16 - _K_MAX, 16 - _K_MIN  # j = 16 - k: the power of ten that makes 17 digits
_SPLIT = 134217729.0  # 2**27 + 1: Veltkamp's split of a double into two 26-bit halves


def _value_words(words: np.ndarray, v: np.ndarray, sep: int) -> None:
    """The ``%.17g`` text of finite ``v`` into ``words`` (4, n) uint64, little-endian, zero bytes
    unused: [sign, "0.000"] [digits 0-7 with the point] [digits 8-15] [digit 16, exponent, sep]."""
    import numpy as np

    tab = _tables()
    U = np.uint64
    a = np.abs(v)
    zero = a == 0
    any_zero = bool(zero.any())
    if any_zero:
        a = np.where(zero, 1.0, a)
    R, k = _decimal_digits(a, tab)
    g0 = R // U(10**9)  # digits 0-7
    r = R - g0 * U(10**9)
    g1 = r // U(10)  # digits 8-15
    d16 = r - g1 * U(10)
    w0, w1 = _bytes_of_8_digits(g0), _bytes_of_8_digits(g1)
    # index of the last nonzero digit (digit 0 never is zero)
    last = np.where(d16 != 0, 16, np.where(w1 != 0, 8 + _top_byte(w1 | U(1)), _top_byte(w0)))
    ki = k - _K_MIN
    # %g: fixed notation for exponents -4 ... 16 (precision - 1), else scientific. point: the
    # index of the last digit before the point (< 0: the "0.000" prefix holds the point)
    point = tab["point"].take(ki)
    m = np.maximum(last, point)
    d = np.where((last > point) & (point >= 0), point, 16)
    ascii0 = U(0x3030303030303030)
    A = (w0 + ascii0) & tab["keep"][0].take(m)
    B = (w1 + ascii0) & tab["keep"][1].take(m)
    C = (d16 + U(48)) & tab["keep"][2].take(m)
    lo_a, lo_b, lo_c = tab["low"][0].take(d), tab["low"][1].take(d), tab["low"][2].take(d)
    up_a, up_b = A & ~lo_a, B & ~lo_b
    sign = np.signbit(v).astype(U) * U(ord("-"))
    words[0] = sign | tab["prefix"].take(ki)
    words[1] = (A & lo_a) | (up_a << U(8)) | tab["dot"][0].take(d)
    words[2] = (B & lo_b) | (up_b << U(8)) | (up_a >> U(56)) | tab["dot"][1].take(d)
    words[3] = ((C & lo_c) | ((C & ~lo_c) << U(8)) | (up_b >> U(56)) | tab["dot"][2].take(d)
                | tab["exponent"].take(ki) | U(sep << 56))
    if any_zero:  # "0" or "-0"
        zi = np.flatnonzero(zero)
        words[0, zi] = sign[zi] | U(ord("0") << 8)
        words[1:3, zi] = 0
        words[3, zi] = U(sep << 56)


def _decimal_digits(a: np.ndarray, tab: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(R, k): a > 0 rounded to 17 significant digits, a ≈ R·10^(k-16), 10^16 <= R < 10^17.

    k is the exponent ``%.17g`` prints: floor(log10(a)), plus one where rounding carries to
    10^17. a·10^(16-k) is formed in double-double arithmetic (Dekker's exact product), so R is
    within 0.5 + 1e-14 of the exact value; 17 digits that close parse back to ``a`` exactly
    (the 17-digit grid is finer than half a unit in the last place of a double, 10 % to spare).
    """
    import numpy as np

    k = np.floor(np.log10(a)).astype(np.int64)
    p, rest = _times_pow10(a, k, tab)
    for _ in range(3):  # log10 is one off next to a power of ten: decide on the exact product
        low = (p < 1e16) | ((p == 1e16) & (rest < 0))
        high = (p > 1e17) | ((p == 1e17) & (rest >= 0))
        off = np.flatnonzero(low | high)
        if not off.size:
            break
        k[off] += np.where(high[off], 1, -1)
        p[off], rest[off] = _times_pow10(a[off], k[off], tab)
    else:
        raise ArithmeticError("decimal exponent did not settle")  # log10 is never that far off
    whole = np.floor(p)
    R = whole.astype(np.int64) + np.rint((p - whole) + rest).astype(np.int64)
    carry = R == 10**17
    return np.where(carry, 10**16, R).astype(np.uint64), k + carry


def _times_pow10(a: np.ndarray, k: np.ndarray, tab: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """a·10^(16-k) as p + rest: p the rounded product, rest the remainder (to ~1e-30 relative)."""
    j = 16 - k - _J_MIN
    hi, lo = tab["hi"].take(j), tab["lo"].take(j)
    a = a * tab["scale"].take(j)  # a power of two: exact
    p = a * hi
    c = _SPLIT * a
    ah = c - (c - a)
    al = a - ah
    c = _SPLIT * hi
    hh = c - (c - hi)
    hl = hi - hh
    err = ((ah * hh - p) + ah * hl + al * hh) + al * hl  # a·hi - p, exactly
    return p, err + a * lo


def _bytes_of_8_digits(x: np.ndarray) -> np.ndarray:
    """x < 10^8 (uint64) -> its 8 decimal digits, one per byte, the most significant lowest
    (SWAR: split into lanes of 10^4, 10^2, 10, dividing by multiply-and-shift)."""
    import numpy as np

    U = np.uint64
    hi = x // U(10000)
    v = hi | ((x - hi * U(10000)) << U(32))  # two 32-bit lanes < 10^4
    q = ((v * U(5243)) >> U(19)) & U(0x0000007F0000007F)  # lane // 100
    v = q | ((v - q * U(100)) << U(16))  # four 16-bit lanes < 100
    q = ((v * U(103)) >> U(10)) & U(0x000F000F000F000F)  # lane // 10
    return q | ((v - q * U(10)) << U(8))


def _top_byte(x: np.ndarray) -> np.ndarray:
    """Index of the highest nonzero byte of x > 0 whose bytes are digits (<= 9), from the
    exponent of float(x): rounding to a double cannot carry into the next byte."""
    import numpy as np

    e = (x.astype(np.float64).view(np.uint64) >> np.uint64(52)).astype(np.int64) - 1023
    return e >> 3


# ----------------------------------------------------------------------------- the command


def _coarse_step_warnings(params: object, dt: float, method: str) -> list[str]:
    """A warning when the seed's midpoint sum (convolution, toeplitz) is far from exact at this dt.

    Found from outside: ``--method convolution --dt 0.01`` settled x1 34 % off, silently. The
    state-space method is exact for held inputs at any dt."""
    if method == "state-space":
        return []
    from tire_start_ros.model.laplace import poles

    fastest = float(max(abs(poles(params))))
    error = (fastest * dt) ** 2 / 24.0
    if error <= MIDPOINT_ERROR_WARN:
        return []
    return [f"dt = {dt:g} s is coarse for the midpoint rule of --method {method}: the fastest mode "
            f"|s| = {fastest:.0f} rad/s gives |s| dt = {fastest * dt:.2f}, an error of the order of "
            f"{100 * error:.0f} % of the response ((|s| dt)^2/24); use --method state-space (exact for "
            f"held inputs) or dt <= {math.sqrt(24 * MIDPOINT_ERROR_WARN) / fastest:.2g} s"]


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from tire_start_ros.config.params_file import load_model_params
    from tire_start_ros.model.simulate import input_matrix, simulate

    params = load_model_params(args.params)
    if args.input == "step":
        if not (args.dt > 0 and math.isfinite(args.dt)):
            raise UserError(f"--dt must be a positive number of seconds, got {args.dt}")
        if not (args.duration > 0 and math.isfinite(args.duration)):
            raise UserError(f"--duration must be a positive number of seconds, got {args.duration}")
        n = int(round(args.duration / args.dt)) + 1
        t = np.arange(n) * args.dt
        u = input_matrix(n, force=args.step_force)
        dt = args.dt
    else:
        t, u = read_input_csv(Path(args.input))
        dt = float(np.mean(np.diff(t)))
    warnings = _coarse_step_warnings(params, dt, args.method)
    for w in warnings:
        print(f"tire-start simulate: warning: {w}", file=sys.stderr)
    y = simulate(params, dt, u, args.method)
    if args.json:
        print_json(
            {
                "method": args.method,
                "warnings": warnings,
                "samples": int(len(t)),
                "dt": dt,
                "x1": {"peak": float(np.max(np.abs(y[:, 0]))), "final": float(y[-1, 0])},
                "x2": {"peak": float(np.max(np.abs(y[:, 1]))), "final": float(y[-1, 1])},
                "out": str(args.out) if args.out else None,
            }
        )
    columns = (t, y[:, 0], y[:, 1])
    if args.out:
        with args.out.open("wb") as fh:
            write_csv(fh, columns)
    elif not args.json:
        sys.stdout.flush()
        write_csv(sys.stdout.buffer, columns)
        sys.stdout.buffer.flush()
    return 0
