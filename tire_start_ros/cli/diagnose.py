"""``tire-start diagnose``: what the seed's model gets wrong on measured data, the cause, the gain (§5)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis.result import Diagnosis, Predictions, json_safe
from tire_start_ros.cli.common import UserError, print_json
from tire_start_ros.model.params import QuarterCarParams

PREDICTION_COLUMNS = Predictions.COLUMNS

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


def write_predictions(predictions: Predictions, path: Path) -> Path:
    """The contract's predictions CSV (absent outputs are ``nan``)."""
    t = np.asarray(predictions.t, dtype=float)
    cols = []
    for c in PREDICTION_COLUMNS:
        v = getattr(predictions, c, None)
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
    return ", ".join(f"{k} {v:.1f} %" if v is not None and math.isfinite(v) else f"{k} –"
                     for k, v in (fp or {}).items())


def load_data(args: argparse.Namespace) -> tuple[QuarterCarParams, Dataset, Dataset | None]:
    """The six constants and the bag(s), each Dataset carrying the parameter file's warm-up settings
    and soak, typed and checked as the node takes them (the laws scaled through the file's c1, k1)."""
    from tire_start_ros.analysis.load import LoadError, load_bag
    from tire_start_ros.bags.reader import BagError
    from tire_start_ros.config.params_file import load_params_file
    from tire_start_ros.config.settings import settings_from_values

    settings = settings_from_values(load_params_file(args.params))
    try:
        fit = load_bag(args.bag, namespace=args.namespace)
        validate = load_bag(args.validate, namespace=args.namespace) if args.validate else None
    except (LoadError, BagError) as exc:
        raise UserError(str(exc)) from None

    def carry(d: Dataset) -> Dataset:
        return replace(d, warmup=settings.warmup, soak_hours=settings.realtime.soak_hours)

    return settings.params, carry(fit), None if validate is None else carry(validate)


def run(args: argparse.Namespace) -> int:
    from tire_start_ros.analysis.diagnosis import DiagnoseError, diagnose
    from tire_start_ros.analysis.report.plots import labelled_signature

    t0 = time.perf_counter()
    params, fit, validate = load_data(args)
    t_load = time.perf_counter() - t0
    progress = _Progress()
    try:
        diagnosis = diagnose(fit, params, validate=validate, progress=progress)
    except DiagnoseError as exc:
        raise UserError(str(exc)) from None
    finally:
        progress.close()
    t_fit = time.perf_counter() - t0 - t_load

    doc = diagnosis.to_json(label=labelled_signature)  # JSON-safe: numpy converted, non-finite -> null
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
    _print_text(diagnosis, doc["data"])
    return 0


def _print_text(d: Diagnosis, data: dict[str, Any]) -> None:
    b, rec, ext = d.baseline, d.recalibrated, d.extended
    print(f"validation data: {d.validation}")
    print(f"seed model (nominal constants): fit {_fmt_fit(b.fit_percent)}")
    if b.whiteness_p:
        print(
            "  residual whiteness (Ljung-Box p): "
            + ", ".join(f"{k} {v:.3g}" if math.isfinite(v) else f"{k} –" for k, v in b.whiteness_p.items())
        )
    bounds = b.cross_correlation_bounds
    for k, corr in b.cross_correlation_max.items():
        print(
            f"  max |input-residual correlation| {k}: "
            + ", ".join(f"{i} {v:.2f} (bound {bounds.get(k, {}).get(i, math.nan):.3f})"
                        for i, v in corr.items() if math.isfinite(v))
        )
    print(f"six constants refit: fit {_fmt_fit(rec.fit_percent)}")
    for name, m in rec.moved.items():
        if m.change_percent is not None:
            print(f"  {name}: {m.nominal:.4g} -> {m.fitted:.4g} ({m.change_percent:+.1f} %)")
    print(f"cause: {d.cause}" + (f" (causes: {', '.join(d.causes)})" if len(d.causes) > 1 else ""))
    detail = json_safe(d.detail.to_json())
    if detail:
        print("  detail: " + json.dumps(_rounded(detail), allow_nan=False)[:600])
    print(f"extended model: fit {_fmt_fit(ext.fit_percent)}")
    if d.reference is not None:
        print(f"black-box reference ({d.reference.model}): fit {_fmt_fit(d.reference.fit_percent)}"
              + (f" [{d.reference.note}]" if d.reference.note else ""))
    if d.remaining is not None:
        print(f"left over: {d.remaining.verdict}")
    if d.candidates:
        print("candidates (the significant and determined first, then by delta criterion; < 0 beats the "
              "recalibrated model):")
        for c in d.candidates:
            dc = c.delta_criterion
            params = ", ".join(f"{k}={v:.4g}" for k, v in c.params.items() if math.isfinite(v))
            print(
                f"  {c.effect:<22} delta {'None' if not math.isfinite(dc) else f'{dc:+.1f}':>9}  "
                f"fit {_fmt_fit(c.fit_percent)}  {params}"
            )
    for n in d.notes:
        print(f"note: {n}")
    from tire_start_ros.analysis.report.verdict import verdict

    print()
    print("verdict: " + verdict(d))
    if data.get("predictions"):
        print(f"wrote {data['predictions']}")
    if data.get("report"):
        print(f"report: {data['report']}")
