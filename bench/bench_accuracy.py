"""Accuracy of the forward methods as dt halves (the README's convergence table)."""

from __future__ import annotations

from typing import Any


def run(quick: bool = False) -> dict[str, Any]:
    from tire_start_ros.config.params_file import load_model_params
    from tire_start_ros.model.accuracy import convergence_table

    dts = (4e-4, 2e-4, 1e-4) if quick else (8e-4, 4e-4, 2e-4, 1e-4, 5e-5)
    table = convergence_table(load_model_params("adverse"), dts).splitlines()
    header = [c.strip() for c in table[0].strip("|").split("|")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table[2:]]
    step_ratios = [float(r[2]) for r in rows[1:]]
    sine_ratios = [float(r[5]) for r in rows[1:]]
    return {
        "title": "Accuracy as dt halves (adverse preset, error at t = 0.2 s vs lsim on a 64x finer grid)",
        "tables": [{"caption": "relative error; ratio = error(2 dt) / error(dt)", "header": header,
                    "rows": rows}],
        "checks": [
            {"goal": "midpoint sum is second order for a held input (ratio 4 +- 0.5)",
             "value": ", ".join(f"{r:.2f}" for r in step_ratios),
             "passed": all(3.5 < r < 4.5 for r in step_ratios)},
            {"goal": "a held smooth input is first order (ratio 2 +- 0.4)",
             "value": ", ".join(f"{r:.2f}" for r in sine_ratios),
             "passed": all(1.6 < r < 2.4 for r in sine_ratios)},
        ],
    }
