"""``tire-start diagnose``: what the seed's model gets wrong on measured data, the cause, the gain (§5)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tire_start_ros.cli.common import UserError, print_json

PREDICTION_COLUMNS = (
    "t",
    "x1_measured",
    "x2_measured",
    "x1_baseline",
    "x2_baseline",
    "x1_extended",
    "x2_extended",
)

EPILOG = """\
The bag needs at least one measured output (measured/x1, measured/x2) and at least one input
(wheel/force, road/height, suspension/actuator_force); vehicle/speed, ambient/temperature and
measured/tire_temperature, measured/tire_pressure are used when present. Without --validate the
last 30 % of BAG is held out from the fit and the fit % is measured there.

Example (the Quanser rig, after import-csv):
  tire-start diagnose run1 --params quanser_rig --validate run3 --report report_run1 --predictions p.csv
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "diagnose",
        help="what the constant-coefficient model gets wrong on measured data, and why",
        description="Simulates the seed's constant-coefficient model over a bag's inputs, measures how far "
        "it "
        "is from the bag's measured outputs, refits the six constants, tests every candidate physical "
        "effect as an extension of the model, names the cause and reports the fit % gained on data the "
        "fit never saw (contract §5).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "bag", type=Path, help="bag with inputs and measured/* topics (rosbag2 directory or .mcap)"
    )
    p.add_argument(
        "--params", required=True, help="parameter file or preset (adverse, normal, quanser_rig)"
    )
    p.add_argument(
        "--validate",
        type=Path,
        metavar="BAG2",
        help="a second bag to measure the fit %% on (default: the last 30 %% of BAG)",
    )
    p.add_argument(
        "--predictions",
        type=Path,
        metavar="OUT.csv",
        help="write " + ",".join(PREDICTION_COLUMNS) + " on the validation data",
    )
    p.add_argument("--report", type=Path, metavar="DIR", help="write an HTML report with plots to DIR")
    p.add_argument("--namespace", default=None, help="the topics' namespace in the bag(s), if any")
    p.add_argument("--json", action="store_true", help="print the diagnosis as one JSON document")
    p.set_defaults(func=run)


class _Progress:
    """A rich progress bar on stderr when it is a terminal, else one line per stage."""

    def __init__(self) -> None:
        self.bar = None
        self.task = None
        self.last_stage = None
        if sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self.bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.percentage:>3.0f} %"),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task("diagnose", total=1.0)

    def __call__(self, stage: str, fraction: float) -> None:
        fraction = min(max(float(fraction), 0.0), 1.0) if math.isfinite(fraction) else 0.0
        if self.bar is not None:
            self.bar.update(self.task, completed=fraction, description=stage)
        elif stage != self.last_stage:
            print(f"tire-start diagnose: {stage} ({100 * fraction:.0f} %)", file=sys.stderr, flush=True)
        self.last_stage = stage

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None


def write_predictions(predictions: dict[str, Any], path: Path) -> Path:
    """The contract's predictions CSV (absent outputs are ``nan``)."""
    t = np.asarray(predictions["t"], dtype=float)
    cols = []
    for c in PREDICTION_COLUMNS:
        v = predictions.get(c)
        cols.append(np.full(len(t), np.nan) if v is None else np.asarray(v, dtype=float))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(
        path,
        np.column_stack(cols),
        delimiter=",",
        header=",".join(PREDICTION_COLUMNS),
        comments="",
        fmt="%.10g",
    )
    return path


def _rounded(x: Any) -> Any:
    """Floats to 4 significant digits, for reading."""
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    if isinstance(x, float):
        return float(f"{x:.4g}")
    return x


def _fmt_fit(fp: dict) -> str:
    return ", ".join(f"{k} {v:.1f} %" if v is not None else f"{k} –" for k, v in (fp or {}).items())


def run(args: argparse.Namespace) -> int:
    from tire_start_ros.analysis.load import LoadError, load_bag
    from tire_start_ros.bags.reader import BagError
    from tire_start_ros.config.params_file import load_model_params

    params = load_model_params(args.params)
    t0 = time.perf_counter()
    try:
        fit = load_bag(args.bag, namespace=args.namespace)
        validate = load_bag(args.validate, namespace=args.namespace) if args.validate else None
    except (LoadError, BagError) as exc:
        raise UserError(str(exc)) from None
    t_load = time.perf_counter() - t0
    try:
        from tire_start_ros.analysis.diagnose import DiagnoseError, diagnose
    except ImportError as exc:  # the method is not installed: not a user mistake, but say it plainly
        raise UserError(f"the diagnosis method is not available ({exc})") from None

    progress = _Progress()
    try:
        diagnosis = diagnose(fit, params, validate=validate, progress=progress)
    except DiagnoseError as exc:
        raise UserError(str(exc)) from None
    finally:
        progress.close()
    t_fit = time.perf_counter() - t0 - t_load

    doc = diagnosis.to_json()  # JSON-safe already: numpy scalars converted, non-finite -> null
    doc.setdefault("notes", [])
    load_notes = [f"fit data: {n}" for n in fit.notes] + (
        [f"validation data: {n}" for n in validate.notes] if validate is not None else []
    )
    doc["load_notes"] = [n for n in load_notes if n not in doc["notes"]]  # the method may list them already
    doc["data"] = {
        "fit": str(args.bag),
        "validate": str(args.validate) if args.validate else None,
        "params": str(args.params),
        "load_s": round(t_load, 3),
        "diagnose_s": round(t_fit, 3),
    }
    if args.predictions:
        write_predictions(diagnosis.predictions, args.predictions)
        doc["data"]["predictions"] = str(args.predictions)
    if args.report:
        from tire_start_ros.analysis.report import write_report

        index = write_report(diagnosis, fit, validate, args.report)
        doc["data"]["report"] = str(index)
    if args.json:
        print_json(doc)
        return 0
    _print_text(doc)
    return 0


def _print_text(doc: dict) -> None:
    b, rec, ext = doc.get("baseline", {}), doc.get("recalibrated", {}), doc.get("extended", {})
    print(f"validation data: {doc.get('validation')}")
    print(f"seed model (nominal constants): fit {_fmt_fit(b.get('fit_percent'))}")
    wp = b.get("whiteness_p") or {}
    if wp:
        print(
            "  residual whiteness (Ljung-Box p): "
            + ", ".join(f"{k} {v:.3g}" if v is not None else f"{k} –" for k, v in wp.items())
        )
    ccm, bound = b.get("cross_correlation_max") or {}, b.get("cross_correlation_bound")
    for k, d in ccm.items():
        print(
            f"  max |input-residual correlation| {k}: "
            + ", ".join(f"{i} {v:.2f}" for i, v in (d or {}).items() if v is not None)
            + (f" (99 % bound {bound:.3f})" if bound is not None else "")
        )
    if rec:
        print(f"six constants refit: fit {_fmt_fit(rec.get('fit_percent'))}")
        for name, m in (rec.get("moved") or {}).items():
            if m.get("change_percent") is not None:
                print(
                    f"  {name}: {m.get('nominal'):.4g} -> {m.get('fitted'):.4g} "
                    f"({m['change_percent']:+.1f} %)"
                )
    print(f"cause: {doc.get('cause')}")
    if doc.get("detail"):
        print("  detail: " + json.dumps(_rounded(doc["detail"]), allow_nan=False)[:600])
    print(f"extended model: fit {_fmt_fit(ext.get('fit_percent'))}")
    cands = doc.get("candidates") or []
    if cands:
        print("candidates (best first; delta criterion < 0 beats the recalibrated model):")
        for c in cands:
            dc = c.get("delta_criterion")
            params = ", ".join(f"{k}={v:.4g}" for k, v in (c.get("params") or {}).items() if v is not None)
            print(
                f"  {c.get('effect'):<22} delta {dc if dc is None else f'{dc:+.1f}':>9}  "
                f"fit {_fmt_fit(c.get('fit_percent'))}  {params}"
            )
    for n in (doc.get("load_notes") or []) + (doc.get("notes") or []):
        print(f"note: {n}")
    data = doc.get("data", {})
    if data.get("predictions"):
        print(f"wrote {data['predictions']}")
    if data.get("report"):
        print(f"wrote {data['report']}")
