"""``tire-start replay``: the node's model over a bag's inputs, as fast as possible, no DDS."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tire_start_ros.cli.common import UserError, print_json
from tire_start_ros.config.params_file import load_params_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="run the node's model over a bag's inputs and write the outputs to a new bag",
        description="Feeds the bag's input topics (wheel/force, ambient/temperature, vehicle/speed, "
        "road/height, suspension/actuator_force) in log-time order to the same model code the "
        "node runs, and writes the inputs and every output topic to OUT_BAG. Deterministic: the "
        "same bag twice gives identical output payloads.",
    )
    p.add_argument("bag", type=Path, help="input bag (rosbag2 directory or .mcap)")
    p.add_argument("--params", required=True, help="parameter file or preset (adverse, normal, quanser_rig)")
    p.add_argument("--out", required=True, type=Path, help="output bag directory (must not exist)")
    p.add_argument("--namespace", default=None, help="the inputs' namespace in the bag, if any")
    p.add_argument("--compression", choices=("zstd", "none"), default="zstd")
    p.add_argument("--plot", type=Path, help="PNG of x1, x2, c1 and tire temperature")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tire_start_ros.bags.reader import BagError
    from tire_start_ros.bags.writer import BagWriteError
    from tire_start_ros.config.settings import settings_from_values
    from tire_start_ros.runtime.replay import plot_replay, replay

    settings = settings_from_values(load_params_file(args.params))
    progress, finish = _progress_bar()
    try:
        result = replay(args.bag, settings, args.out, compression=args.compression,
                        namespace=args.namespace, progress=progress)
    except (BagError, BagWriteError) as exc:
        raise UserError(str(exc)) from None
    finally:
        finish()
    for warning in result.warnings:
        print(f"tire-start replay: warning: {warning}", file=sys.stderr)
    plot = str(plot_replay(result, args.plot, f"replay of {args.bag.name}")) if args.plot else None
    summary = {
        "bag": str(args.bag), "out": str(args.out), "inputs": result.inputs,
        "output_samples": result.outputs, "rejected": {k: v for k, v in result.counters.items() if v},
        "bag_duration_s": result.bag_duration_s, "wall_s": result.wall_s,
        "realtime_factor": result.realtime_factor, "plot": plot,
        "unstamped": result.unstamped, "wrong_type": result.wrong_type,
    }
    if args.json:
        print_json(summary)
    else:
        print(f"replayed {sum(result.inputs.values())} input messages ({result.bag_duration_s:.1f} s of bag) "
              f"in {result.wall_s:.2f} s: {result.realtime_factor:.0f}x real time")
        print(f"wrote {result.outputs} output samples to {args.out}" + (f"; plot {plot}" if plot else ""))
        if summary["rejected"]:
            print(f"rejected or handled inputs: {summary['rejected']}")
        late = summary["rejected"].get("stamp_late", 0) if summary["rejected"] else 0
        if late:  # found from outside: read as a contradiction with "only stamps count"
            print(f"stamp_late: {late} wheel forces came after a later-stamped one in log-time order (the "
                  "order a live node receives them) and were dropped, as the node drops them; "
                  "`tire-start diagnose` reads the bag sorted by stamp and keeps them")
        if result.unstamped:
            print(f"unstamped (header.stamp 0, log time used): {result.unstamped}")
        if result.wrong_type:
            print(f"left out, stored with another type than the contract's: {result.wrong_type}")
    return 0


def _progress_bar():
    """A rich progress bar on stderr when it is a terminal; nothing otherwise."""
    if not sys.stderr.isatty():
        return None, lambda: None
    from rich.progress import Progress

    bar = Progress(transient=True)
    bar.start()
    task = bar.add_task("replaying", total=None)

    def update(done: int, total: int) -> None:
        bar.update(task, completed=done, total=total)

    return update, bar.stop
