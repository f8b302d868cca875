"""``tire-start fleet diagnose|replay|summary``: many bags on Dask distributed, results in DuckDB."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tire_start_ros.cli.common import UserError, print_json

EPILOG = """\
BAGS are rosbag2 directories, .mcap files, folders (searched recursively) or glob patterns.
Results go to RESULTS_DIR/fleet.duckdb (tables bags, diagnoses, candidates, replays, errors) and
RESULTS_DIR/parquet/*.parquet. A rerun skips bags already there for the same content, parameters
and code version. Needs the [fleet] extra: pip install 'tire_start_ros[fleet]'.

Examples:
  tire-start fleet diagnose drives/ --params normal --out results --workers 2
  tire-start fleet replay drives/ --params new.yaml --out results --address tcp://sched:8786
  tire-start fleet summary results
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fleet",
        help="diagnose or replay-test many bags on Dask distributed; a results store and summary",
        description="Runs `tire-start diagnose` or `tire-start replay` over a fleet of bags on Dask "
        "distributed (an embedded local cluster by default, or an existing one with --address), keeps "
        "every result in a DuckDB store with Parquet copies, and summarises it.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    fleet = p.add_subparsers(dest="fleet_command", metavar="diagnose|replay|summary")
    fleet.required = True

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("bags", nargs="+", metavar="BAGS", help="bag directories, .mcap files, folders, globs")
        q.add_argument("--params", required=True,
                       help="parameter file or preset (adverse, normal, quanser_rig)")
        q.add_argument("--out", required=True, type=Path, metavar="RESULTS_DIR", help="results directory")
        where = q.add_mutually_exclusive_group()
        where.add_argument("--workers", type=int, default=None, metavar="N",
                           help="worker processes of the local cluster (default 2)")
        where.add_argument("--address", default=None, metavar="A",
                           help="an existing Dask scheduler, e.g. tcp://HOST:8786")
        q.add_argument("--json", action="store_true", help="print the run's counts as one JSON document")

    d = fleet.add_parser("diagnose", help="`tire-start diagnose` on every bag (validation: the last 30 %%)")
    common(d)
    d.set_defaults(func=run_diagnose)
    r = fleet.add_parser("replay", help="replay every bag with --params and compare with its recorded "
                         "outputs; exit 0 only when every bag is within --tolerance")
    common(r)
    r.add_argument("--against", nargs="+", default=None, metavar="TOPIC",
                   help="recorded output topics to compare (default: the suspension outputs in each bag: "
                   "suspension/x1, x2, tire_wrench, strut_wrench)")
    r.add_argument("--tolerance", type=float, default=1e-6,
                   help="largest absolute difference allowed, in the topic's unit (m, N, K, Pa; "
                   "default 1e-6)")
    r.set_defaults(func=run_replay)
    s = fleet.add_parser("summary", help="the fleet's tables, and RESULTS_DIR/index.html")
    s.add_argument("results", type=Path, metavar="RESULTS_DIR")
    s.add_argument("--json", action="store_true", help="print the summary as one JSON document")
    s.set_defaults(func=run_summary)


def _require_fleet() -> None:
    missing = []
    for mod in ("distributed", "duckdb"):
        try:
            __import__(mod)
        except ImportError:
            missing.append(mod)
    if missing:
        raise UserError(f"{', '.join(missing)} not installed: pip install 'tire_start_ros[fleet]'")


def _run(args: argparse.Namespace, job: str) -> tuple:
    _require_fleet()
    from tire_start_ros.fleet.run import FleetError, run_fleet

    try:
        return run_fleet(job, args.bags, args.params, args.out, workers=args.workers, address=args.address,
                         against=getattr(args, "against", None), tolerance=getattr(args, "tolerance", 1e-6))
    except FleetError as exc:
        raise UserError(str(exc)) from None


def run_diagnose(args: argparse.Namespace) -> int:
    report = _run(args, "diagnose")
    if args.json:
        print_json(report.as_dict())
    else:
        print(f"diagnosed {report.succeeded} bag(s), {report.failed} failed, {report.skipped} skipped "
              f"(already in the store); results in {args.out}")
    return 0


def run_replay(args: argparse.Namespace) -> int:
    from tire_start_ros.fleet.run import replay_verdict

    report = _run(args, "replay")
    ok, failures = replay_verdict(args.out, report)
    if args.json:
        print_json({**report.as_dict(), "passed": ok, "failures": failures})
    else:
        for f in failures:
            if f["topic"] is None:
                print(f"FAIL {f['bag']}: {f['reason']}: {f['error']}")
            elif f["max_abs_diff"] is None:
                print(f"FAIL {f['bag']} {f['topic']}: not compared ({f['samples']} samples matched)")
            else:
                print(f"FAIL {f['bag']} {f['topic']}: max |diff| {f['max_abs_diff']:.3g} at "
                      f"{f['worst_time']:.3f} s, rms {f['rms_diff']:.3g} (tolerance {f['tolerance']:g}; "
                      f"{f['unmatched']} unmatched)")
        print(f"{'PASS' if ok else 'FAIL'}: {len(report.bag_hashes)} bag(s) replayed against their recorded "
              f"outputs, {len({f['bag'] for f in failures})} outside tolerance or failed")
    return 0 if ok else 1


def run_summary(args: argparse.Namespace) -> int:
    _require_fleet()
    from tire_start_ros.fleet.store import Store
    from tire_start_ros.fleet.summary import format_text, summarize

    try:
        with Store(args.results, read_only=True) as store:
            doc = summarize(store)
    except FileNotFoundError as exc:
        raise UserError(str(exc)) from None
    from tire_start_ros.fleet.html import write_index  # F2's page; lazily: it pulls in matplotlib

    index = write_index(args.results / "fleet.duckdb", args.results / "index.html")
    doc["index_html"] = str(index)
    if args.json:
        print_json(doc)
    else:
        print(format_text(doc))
        print(f"wrote {index}", file=sys.stdout)
    return 0
