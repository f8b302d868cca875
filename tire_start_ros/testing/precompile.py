"""Compile the numba loops once, at install: ``python -m tire_start_ros.testing.precompile``.

The simulator's per-sample loop, its modal filters and the truth's RK4 are ``numba.njit(cache=True)``:
the first process that calls them compiles them (about 6 s of CPU) and leaves the machine code in
``__pycache__`` beside their source. Every process that starts before that file exists compiles them
too; in a fresh clone that was each test worker, each Dask worker and each command the tests start
(issue 15, goal 5). ``make venv`` runs this module once for the source tree and once for the
installed copy (numba keys its cache by the source file), so none of them compiles.

Each effect of the diagnosis simulates a short generated record under each input hold from its
first start: that reaches every compiled function, with the argument types the fits pass.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

from tire_start_ros.analysis.effects.registry import EFFECTS
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.simulator import HOLDS
from tire_start_ros.testing import synth


def precompile() -> list[str]:
    """Simulate every effect's model once per hold; the ids of the effects simulated."""
    params = load_model_params("normal")
    done = []
    for effect in EFFECTS:
        data = synth.generate(effect.id, 1.0, 1, 4.0, 100.0, params).data  # the truth's RK4 too
        if effect.unavailable(data):
            continue
        ctx = effect.prepare(data, params)
        theta = effect.starts(ctx, data)[0]
        for hold in HOLDS:
            effect.simulate(params, replace(data, hold=hold), theta, ctx)
        done.append(effect.id)
    return done


def main() -> None:
    t0 = time.process_time()
    done = precompile()
    print(f"numba loops compiled or found in the cache ({len(done)} effects, "
          f"{time.process_time() - t0:.1f} s CPU): {Path(__file__).parents[1]}")


if __name__ == "__main__":
    main()
