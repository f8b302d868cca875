"""The fleet commands: find the bags, skip those already done, run the rest on Dask, store the rows.

Called by :mod:`tire_start_ros.cli.fleet`; messages go to ``log`` (stderr), the return values are for
the command's exit code and ``--json``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tire_start_ros.fleet.discover import BagPath, content_hash, find_bags
from tire_start_ros.fleet.engine import Engine, ProgressLine, Task
from tire_start_ros.fleet.store import Store, code_version, params_hash

Log = Callable[[str], None]


class FleetError(ValueError):
    """A mistake in the command line (no bag found, a bad tolerance): one line, exit 2."""


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


@dataclass
class RunReport:
    """What one ``fleet diagnose`` or ``fleet replay`` run did."""

    job: str
    found: int = 0
    duplicates: int = 0
    skipped: int = 0
    ran: int = 0
    succeeded: int = 0
    failed: int = 0
    params_hash: str = ""
    code_version: str = ""
    bag_hashes: list[str] = field(default_factory=list)
    unreadable: list[str] = field(default_factory=list)  # paths that could not be read to hash them

    def as_dict(self) -> dict[str, Any]:
        return {k: v for k, v in vars(self).items() if k not in ("bag_hashes", "unreadable")}


def _load_values(params: str) -> dict[str, Any]:
    """The parameter file's values, checked as the node checks them (ParameterError otherwise)."""
    from tire_start_ros.config.params_file import load_params_file
    from tire_start_ros.config.settings import settings_from_values

    values = load_params_file(params)
    settings_from_values(values)
    return values


def _hashed(store: Store, bags: list[BagPath], job: str, ph: str, cv: str,
            report: RunReport, log: Log) -> list[tuple[BagPath, str]]:
    """Each bag with its content hash (kept from the store when size and mtime are unchanged), each
    content once; a bag that cannot be read to hash it is an error row."""
    seen: dict[str, BagPath] = {}
    for b in bags:
        try:
            h = store.known_hash(b.path, b.size_bytes, b.mtime_ns) or content_hash(b.path)
        except OSError as exc:
            msg = f"cannot read {b.path}: {exc.strerror or exc}"
            log(f"fleet {job}: {msg}")
            store.write_error(job, None, b.path, b.size_bytes, b.mtime_ns, ph, cv, "unreadable bag", msg, 1,
                              False)
            report.failed += 1
            report.unreadable.append(str(b.path))
            continue
        if h in seen:
            report.duplicates += 1
            log(f"fleet {job}: {b.path} has the same content as {seen[h].path}; taken once")
            continue
        seen[h] = b
    return [(b, h) for h, b in seen.items()]


def _units(hashed: list[tuple[BagPath, str]], job: str, log: Log) -> list[tuple[BagPath, str, str | None]]:
    """(bag, key, corner) of every job to run: a bag of one corner (or none) is one job keyed by its
    content hash, its namespace found by the job; a whole car's bag (the corners' own topics under
    several namespaces) one job per corner, keyed ``HASH/NAMESPACE`` (found from outside: only the
    most common namespace was taken, so `fleet replay` passed a car whose other corner was off)."""
    from tire_start_ros.fleet.jobs import bag_corners

    units: list[tuple[BagPath, str, str | None]] = []
    for b, h in hashed:
        try:
            names = bag_corners(b.path, job)
        except Exception:  # noqa: BLE001 - an unreadable bag: its job reports why
            names = []
        if len(names) <= 1:
            units.append((b, h, None))
            continue
        log(f"fleet {job}: {b.path}: {len(names)} corners ({', '.join(n or '/' for n in names)}), each "
            "taken on its own")
        units += [(b, f"{h}/{n}", n) for n in names]
    return units


def _exception_row(exc: BaseException) -> tuple[str, str]:
    """(reason, message) of a task that raised twice or whose worker died twice."""
    name = type(exc).__name__
    if name == "KilledWorker":
        return "worker died", f"the worker holding this bag died twice ({exc})"
    return f"crash: {name}", f"{name}: {exc}"


def run_fleet(job: str, bag_args: Sequence[str], params: str, out: Path, *, workers: int | None = None,
              address: str | None = None, against: list[str] | None = None, tolerance: float = 1e-6,
              log: Log = _stderr) -> RunReport:
    """``fleet diagnose`` (job "diagnose") or ``fleet replay`` (job "replay") over ``bag_args``."""
    from tire_start_ros.fleet import jobs

    if workers is not None and workers < 1:
        raise FleetError(f"--workers must be at least 1, got {workers}")
    if not tolerance >= 0:
        raise FleetError(f"--tolerance must be >= 0, got {tolerance}")
    if Path(out).exists() and not Path(out).is_dir():
        raise FleetError(f"--out {out}: a file, not a folder (--out names the results folder)")
    if against:
        bad = [t for t in against if t.strip("/") not in jobs.COMPARABLE_OUTPUTS]
        if bad:
            raise FleetError(f"--against: {', '.join(bad)} not a one-value output topic (choose from "
                             f"{', '.join(jobs.COMPARABLE_OUTPUTS)})")
        against = sorted({t.strip("/") for t in against})
    values = _load_values(params)
    extra = {"against": against, "tolerance": tolerance} if job == "replay" else None
    ph, cv = params_hash(values, extra), code_version()
    report = RunReport(job, params_hash=ph, code_version=cv)
    bags, problems = find_bags(bag_args)
    if not bags and problems:
        raise FleetError("; ".join(problems))
    if not bags:
        raise FleetError("no bag found in " + " ".join(map(str, bag_args)))
    report.found = len(bags)
    with Store(out) as store:
        for p in problems:
            log(f"fleet {job}: warning: {p}")
        hashed = _units(_hashed(store, bags, job, ph, cv, report, log), job, log)
        report.bag_hashes = [h for _, h, _ in hashed]
        done = store.finished(job, ph, cv)
        todo = [u for u in hashed if u[1] not in done]
        report.skipped = len(hashed) - len(todo)
        found = f"{len(bags)} bag(s) found"
        if report.duplicates:
            found += f" ({report.duplicates} the same content as another, taken once)"
        if len(hashed) > len(bags) - report.duplicates - len(report.unreadable):
            found += f", {len(hashed)} corner(s) to take one by one"
        log(f"fleet {job}: {found}, {report.skipped} skipped (already in the store for these parameters "
            f"and code {cv}), {len(todo)} to {job}")
        if todo:
            _execute(store, job, todo, values, params, against, tolerance, workers, address, report, log)
        store.export_parquet()
    return report


def _execute(store: Store, job: str, todo: list[tuple[BagPath, str, str | None]], values: dict[str, Any],
             params: str,
             against: list[str] | None, tolerance: float, workers: int | None, address: str | None,
             report: RunReport, log: Log) -> None:
    from tire_start_ros.fleet import jobs

    ph, cv = report.params_hash, report.code_version
    if job == "diagnose":
        tasks = [Task(f"diagnose-{_task_key(h)}", jobs.diagnose_bag, (str(b.path), values, str(params), c))
                 for b, h, c in todo]
    else:
        tasks = [Task(f"replay-{_task_key(h)}", jobs.replay_bag, (str(b.path), values, against, tolerance, c))
                 for b, h, c in todo]
    with Engine(workers, address, log) as engine:
        progress = ProgressLine(job, len(todo), report.skipped)
        try:
            for outcome in engine.run(tasks):
                b, h, _ = todo[outcome.index]
                ok = _record(store, job, b, h, ph, cv, str(params), outcome.result, outcome.exception, log)
                report.ran += 1
                report.succeeded += int(ok)
                report.failed += int(not ok)
                progress.update(failed=not ok)
        finally:
            progress.close()


def _task_key(key: str) -> str:
    """A Dask task name's part for a job key (the hash's first 12 digits, and the corner)."""
    h, _, corner = key.partition("/")
    return h[:12] + (f"-{corner.replace('/', '-')}" if corner else "")


def _record(store: Store, job: str, b: BagPath, h: str, ph: str, cv: str, params_name: str,
            result: dict[str, Any] | None, exc: BaseException | None, log: Log) -> bool:
    """One finished bag into the store (one transaction); True when it succeeded."""
    if exc is not None:
        reason, msg = _exception_row(exc)
        store.write_error(job, h, b.path, b.size_bytes, b.mtime_ns, ph, cv, reason, msg, 2, True)
        log(f"fleet {job}: {b.path}: {msg}")
        return False
    assert result is not None
    if result["status"] != "ok":
        store.write_error(job, h, b.path, b.size_bytes, b.mtime_ns, ph, cv, result["reason"], result["error"],
                          1, False, result.get("bag"))
        return False
    if job == "diagnose":
        store.write_diagnosis(h, b.path, b.size_bytes, b.mtime_ns, ph, cv, params_name, result)
    else:
        store.write_replay(h, b.path, b.size_bytes, b.mtime_ns, ph, cv, result)
    return True


def replay_verdict(out: Path, report: RunReport) -> tuple[bool, list[dict[str, Any]]]:
    """(every bag of this run within tolerance, the failures: bag path, topic, numbers or error),
    from the store, so bags skipped as already done count with their stored rows."""
    want = set(report.bag_hashes)
    failures: list[dict[str, Any]] = []
    with Store(out, read_only=True) as store:
        con = store.con
        rows = con.execute(
            "SELECT r.bag_hash, b.path, r.topic, r.samples, r.unmatched, r.max_abs_diff, r.rms_diff, "
            "r.worst_time, r.tolerance, r.passed FROM replays r JOIN bags b USING (bag_hash) "
            "WHERE r.params_hash = ? AND r.code_version = ? ORDER BY b.path, r.topic",
            [report.params_hash, report.code_version]).fetchall()
        errs = con.execute(
            "SELECT bag_hash, path, reason, error FROM errors WHERE job = 'replay' AND params_hash = ? AND "
            "code_version = ? ORDER BY path", [report.params_hash, report.code_version]).fetchall()
    for h, path, topic, n, unmatched, mx, rms, worst, tol, passed in rows:
        if h in want and not passed:
            corner = h.partition("/")[2]  # one corner of a whole car's bag: named with the bag
            failures.append({"bag": f"{path} [/{corner}]" if corner else path, "topic": topic, "samples": n,
                             "unmatched": unmatched, "max_abs_diff": mx, "rms_diff": rms, "worst_time": worst,
                             "tolerance": tol})
    for h, path, reason, error in errs:
        if (h is None and path in report.unreadable) or (h is not None and h in want):
            failures.append({"bag": path, "topic": None, "reason": reason, "error": error})
    passed = {h for h, *_ in rows if h in want}
    # Every bag needs rows and no failure (a bag with an error row has no replays rows).
    ok = not failures and passed == want
    return ok, failures
