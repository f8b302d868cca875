"""The results store: one DuckDB file in RESULTS_DIR, Parquet copies of its tables beside it.

Only the client process writes it (workers return plain dicts, :mod:`.jobs`), and each bag's rows go
in one transaction, so a run killed half-way leaves a database that opens with every finished bag
in it (DuckDB's write-ahead log is replayed on the next open). The tables (F2's page and anyone's
pandas/polars/Spark read them by these names):

- ``bags``: one row per content hash: path, size, vehicle, namespace, start time, duration.
- ``diagnoses``: one row per (bag, parameters, code version): the cause(s), fit % before and after
  extension (and of the black-box reference when the diagnosis gives one), the full JSON.
- ``candidates``: every effect tried on every bag, with its criterion and fitted parameters.
- ``replays``: per bag and recorded topic, the replay's max and RMS difference and the worst instant.
- ``errors``: what could not be done, why, and how many attempts it took.

Keys: ``params_hash`` (sha256 of the parameter values, :func:`params_hash`) and ``code_version``
(:func:`code_version`), so a new parameter file or a code change recomputes and an unchanged rerun
skips.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path
from typing import Any

DB_NAME = "fleet.duckdb"
PARQUET_DIR = "parquet"
TABLES = ("bags", "diagnoses", "candidates", "replays", "errors")
# The packages a result depends on (not the CLI, node, paper or the page): their sources make the code
# version, so editing the report or the page does not recompute a fleet.
RESULT_PACKAGES = ("core", "model", "tire", "bags", "config", "runtime", "analysis")
RESULT_MODULES = ("fleet/jobs.py", "fleet/discover.py")

SCHEMA = """
CREATE TABLE IF NOT EXISTS bags (
    bag_hash TEXT PRIMARY KEY, path TEXT, size_bytes BIGINT, vehicle TEXT, namespace TEXT,
    start_time DOUBLE, duration_s DOUBLE, mtime_ns BIGINT);
CREATE TABLE IF NOT EXISTS diagnoses (
    bag_hash TEXT, params_hash TEXT, code_version TEXT, cause TEXT, causes TEXT,
    baseline_fit_x1 DOUBLE, baseline_fit_x2 DOUBLE, extended_fit_x1 DOUBLE, extended_fit_x2 DOUBLE,
    reference_fit_x1 DOUBLE, reference_fit_x2 DOUBLE, tire_temperature_c DOUBLE,
    detail_json TEXT, result_json TEXT, seconds DOUBLE, finished_at TIMESTAMP, params_name TEXT);
CREATE TABLE IF NOT EXISTS candidates (
    bag_hash TEXT, params_hash TEXT, code_version TEXT, effect TEXT, criterion DOUBLE,
    delta_criterion DOUBLE, fit_x1 DOUBLE, fit_x2 DOUBLE, params_json TEXT, rank INTEGER,
    significant BOOLEAN);
CREATE TABLE IF NOT EXISTS replays (
    bag_hash TEXT, params_hash TEXT, code_version TEXT, topic TEXT, samples BIGINT,
    max_abs_diff DOUBLE, rms_diff DOUBLE, worst_time DOUBLE, tolerance DOUBLE, passed BOOLEAN,
    unmatched BIGINT, paired TEXT, seconds DOUBLE, finished_at TIMESTAMP);
CREATE TABLE IF NOT EXISTS errors (
    bag_hash TEXT, path TEXT, job TEXT, params_hash TEXT, code_version TEXT, error TEXT,
    attempts INT, finished_at TIMESTAMP, reason TEXT, transient BOOLEAN);
"""
# The order rows are exported (and compared) in: never the order bags happened to finish.
ORDER = {
    "bags": "bag_hash",
    "diagnoses": "bag_hash, params_hash, code_version",
    "candidates": "bag_hash, params_hash, code_version, rank, effect",
    "replays": "bag_hash, params_hash, code_version, topic",
    "errors": "job, bag_hash, path, params_hash, code_version",
}


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def params_hash(values: dict[str, Any], extra: dict[str, Any] | None = None) -> str:
    """Of the parameter values as the node takes them (a preset and an equal file hash alike),
    plus what else changes a job's rows (replay: the topics compared and the tolerance)."""
    return _digest({"params": values, **(extra or {})})


@lru_cache(maxsize=1)
def code_version() -> str:
    """``VERSION+HASH``: the package version and a hash of the sources results depend on."""
    from tire_start_ros import __version__

    root = Path(__file__).resolve().parents[1]
    files = sorted(f for pkg in RESULT_PACKAGES for f in (root / pkg).rglob("*.py"))
    files += [root / m for m in RESULT_MODULES]
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
    return f"{__version__}+{h.hexdigest()[:12]}"


def _now() -> dt.datetime:
    return dt.datetime.now(dt.timezone.utc).replace(tzinfo=None)


def _num(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else None


def _fit(section: Any, output: str) -> float | None:
    return _num(((section or {}).get("fit_percent") or {}).get(output))


def causes_of(doc: dict[str, Any]) -> list[str]:
    """The document's ``causes`` (issue 13), or for a document without it the one named effect."""
    causes = doc.get("causes")
    if isinstance(causes, list):
        return [str(c) for c in causes]
    cause = doc.get("cause")
    return [] if cause in (None, "none", "parameter_mismatch", "unexplained") else [str(cause)]


class Store:
    """The DuckDB file of a RESULTS_DIR, opened for a run or a summary."""

    def __init__(self, results_dir: Path, read_only: bool = False) -> None:
        import duckdb

        self.dir = Path(results_dir)
        self.path = self.dir / DB_NAME
        if read_only:
            if not self.path.is_file():
                raise FileNotFoundError(f"{self.dir}: no {DB_NAME} here (run `tire-start fleet diagnose` "
                                        "first)")
            self.con = duckdb.connect(str(self.path), read_only=True)
        else:
            self.dir.mkdir(parents=True, exist_ok=True)
            self.con = duckdb.connect(str(self.path))
            self.con.execute(SCHEMA)

    def close(self) -> None:
        self.con.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- reading --------------------------------------------------------------------------------
    def rows(self, table: str) -> list[tuple]:
        """Every row of ``table`` in the fixed order (:data:`ORDER`)."""
        return self.con.execute(f"SELECT * FROM {table} ORDER BY {ORDER[table]}").fetchall()

    def columns(self, table: str) -> list[str]:
        return [r[0] for r in self.con.execute(f"DESCRIBE {table}").fetchall()]

    def known_hash(self, path: Path, size: int, mtime_ns: int) -> str | None:
        """The content hash stored for this path when its size and modification time are unchanged."""
        row = self.con.execute("SELECT bag_hash FROM bags WHERE path = ? AND size_bytes = ? AND mtime_ns = ?",
                               [str(path), size, mtime_ns]).fetchone()
        return row[0].partition("/")[0] if row else None  # a corner's key is HASH/NAMESPACE

    def finished(self, job: str, params: str, code: str) -> set[str]:
        """Bags with a result for this job, parameters and code (or an error that would recur)."""
        table = "diagnoses" if job == "diagnose" else "replays"
        done = {r[0] for r in self.con.execute(
            f"SELECT DISTINCT bag_hash FROM {table} WHERE params_hash = ? AND code_version = ?",
            [params, code]).fetchall()}
        done |= {r[0] for r in self.con.execute(
            "SELECT DISTINCT bag_hash FROM errors WHERE job = ? AND params_hash = ? AND code_version = ? "
            "AND bag_hash IS NOT NULL AND NOT transient", [job, params, code]).fetchall()}
        return done

    # -- writing: one transaction per bag ------------------------------------------------------
    def _begin(self, job: str, bag_hash: str | None, params: str, code: str) -> None:
        """Start the bag's transaction, removing what an earlier attempt left for this key."""
        self.con.execute("BEGIN TRANSACTION")
        if bag_hash is None:
            return
        tables = ("diagnoses", "candidates") if job == "diagnose" else ("replays",)
        for t in tables:
            self.con.execute(f"DELETE FROM {t} WHERE bag_hash = ? AND params_hash = ? AND code_version = ?",
                             [bag_hash, params, code])
        self.con.execute("DELETE FROM errors WHERE job = ? AND bag_hash = ? AND params_hash = ? "
                         "AND code_version = ?", [job, bag_hash, params, code])

    def _bag(self, bag_hash: str, path: Path, size: int, mtime_ns: int, info: dict[str, Any] | None) -> None:
        info = info or {}
        self.con.execute(
            "INSERT INTO bags VALUES (?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT (bag_hash) DO UPDATE SET "
            "path = excluded.path, size_bytes = excluded.size_bytes, mtime_ns = excluded.mtime_ns, "
            "vehicle = coalesce(excluded.vehicle, bags.vehicle), "
            "namespace = coalesce(excluded.namespace, bags.namespace), "
            "start_time = coalesce(excluded.start_time, bags.start_time), "
            "duration_s = coalesce(excluded.duration_s, bags.duration_s)",
            [bag_hash, str(path), size, info.get("vehicle"), info.get("namespace"), info.get("start_time"),
             info.get("duration_s"), mtime_ns])

    def _commit(self) -> None:
        self.con.execute("COMMIT")

    def _rollback(self) -> None:
        self.con.execute("ROLLBACK")

    def _in_transaction(self, job: str, bag_hash: str | None, params: str, code: str, write: Any) -> None:
        self._begin(job, bag_hash, params, code)
        try:
            write()
        except BaseException:
            self._rollback()
            raise
        self._commit()

    def add_bag(self, bag_hash: str, path: Path, size: int, mtime_ns: int) -> None:
        """A bag seen (before its job ran): path, size, modification time; facts come with results."""
        self._bag(bag_hash, path, size, mtime_ns, None)

    def write_diagnosis(self, bag_hash: str, path: Path, size: int, mtime_ns: int, params: str, code: str,
                        params_name: str, result: dict[str, Any]) -> None:
        """A worker's ``diagnose_bag`` dict (status ok) as rows of bags, diagnoses and candidates."""
        doc = result["document"]

        def write() -> None:
            self._bag(bag_hash, path, size, mtime_ns, result.get("bag"))
            self.con.execute(
                "INSERT INTO diagnoses VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [bag_hash, params, code, doc.get("cause"), json.dumps(causes_of(doc)),
                 _fit(doc.get("baseline"), "x1"), _fit(doc.get("baseline"), "x2"),
                 _fit(doc.get("extended"), "x1"), _fit(doc.get("extended"), "x2"),
                 _fit(doc.get("reference"), "x1"), _fit(doc.get("reference"), "x2"),
                 _num(result.get("tire_temperature_c")),
                 json.dumps(doc.get("detail"), sort_keys=True), json.dumps(doc, sort_keys=True),
                 float(result.get("seconds") or 0.0), _now(), params_name])
            rows = [[bag_hash, params, code, c.get("effect"), _num(c.get("criterion")),
                     _num(c.get("delta_criterion")), _fit(c, "x1"), _fit(c, "x2"),
                     json.dumps(c.get("params"), sort_keys=True), rank, bool(c.get("significant"))]
                    for rank, c in enumerate(doc.get("candidates") or [])]
            if rows:
                self.con.executemany("INSERT INTO candidates VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", rows)

        self._in_transaction("diagnose", bag_hash, params, code, write)

    def write_replay(self, bag_hash: str, path: Path, size: int, mtime_ns: int, params: str, code: str,
                     result: dict[str, Any]) -> None:
        """A worker's ``replay_bag`` dict (status ok): one replays row per compared topic."""
        now = _now()

        def write() -> None:
            self._bag(bag_hash, path, size, mtime_ns, result.get("bag"))
            rows = [[bag_hash, params, code, t["topic"], t["samples"], _num(t["max_abs_diff"]),
                     _num(t["rms_diff"]), _num(t["worst_time"]), t["tolerance"], t["passed"],
                     t["unmatched"], t["paired"], float(result.get("seconds") or 0.0), now]
                    for t in result["topics"]]
            self.con.executemany("INSERT INTO replays VALUES (" + ", ".join(["?"] * 14) + ")", rows)

        self._in_transaction("replay", bag_hash, params, code, write)

    def write_error(self, job: str, bag_hash: str | None, path: Path, size: int | None, mtime_ns: int | None,
                    params: str, code: str, reason: str, error: str, attempts: int, transient: bool,
                    info: dict[str, Any] | None = None) -> None:
        """What went wrong with one bag (``bag_hash`` None: it could not even be read to hash it)."""

        def write() -> None:
            if bag_hash is not None:
                self._bag(bag_hash, path, size or 0, mtime_ns or 0, info)
            self.con.execute("INSERT INTO errors VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                             [bag_hash, str(path), job, params, code, error, attempts, _now(), reason,
                              transient])

        self._in_transaction(job, bag_hash, params, code, write)

    # -- Parquet ---------------------------------------------------------------------------------
    def export_parquet(self) -> list[Path]:
        """Every table to ``RESULTS_DIR/parquet/TABLE.parquet`` (rows in :data:`ORDER`), each file
        written beside and renamed over the old one, so a reader never sees half a file."""
        out = self.dir / PARQUET_DIR
        out.mkdir(exist_ok=True)
        files = []
        for table in TABLES:
            final = out / f"{table}.parquet"
            tmp = out / f".{table}.parquet.tmp"
            self.con.execute(f"COPY (SELECT * FROM {table} ORDER BY {ORDER[table]}) TO '{tmp}' "
                             "(FORMAT PARQUET)")
            tmp.replace(final)
            files.append(final)
        return files


def rows_as_dicts(store: Store, table: str, drop: Iterable[str] = ()) -> list[dict[str, Any]]:
    """``table``'s rows as dicts in the fixed order, without the columns in ``drop``."""
    cols = store.columns(table)
    skip = set(drop)
    return [{c: v for c, v in zip(cols, r, strict=True) if c not in skip} for r in store.rows(table)]
