"""The seed's Figures 3-6: x1 and x2 under a unit step force H(t), normal against adverse.

The curves use the convolution form of eq. 8 (the midpoint sum, computed recursively); on the
enlarged window the dense Toeplitz matrix of eq. 8 is also built and the two are compared, so the
figures are the paper's method itself, not a substitute.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.laplace import modes
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulate import input_matrix, simulate

DT = 1e-4  # s: 240 samples per wheel-hop period (about 24 ms)
DURATION = 6.0  # s: about five body periods, long enough to settle
ZOOM = 0.15  # s: the enlarged time axis of Figures 4 and 6 (about six wheel-hop periods)


@dataclass(frozen=True)
class CaseResult:
    """Everything the table reports for one preset."""

    name: str
    params: QuarterCarParams
    t: np.ndarray
    x: np.ndarray  # (N, 2): x1, x2 in m under a 1 N step
    body_period_s: float
    body_damping_ratio: float
    wheel_period_s: float
    wheel_damping_ratio: float
    x1_peak: float
    x2_peak: float
    x1_settled: float
    x2_settled: float
    toeplitz_max_rel_diff: float  # convolution vs Toeplitz on the enlarged window


def run_case(name: str, params: QuarterCarParams) -> CaseResult:
    n = int(round(DURATION / DT)) + 1
    t = np.arange(n) * DT
    u = input_matrix(n, force=1.0)
    x = simulate(params, DT, u, "convolution")
    nz = int(round(ZOOM / DT)) + 1
    xt = simulate(params, DT, u[:nz], "toeplitz")
    diff = float(np.max(np.abs(xt - x[:nz])) / np.max(np.abs(xt)))
    body, wheel = modes(params)
    return CaseResult(
        name, params, t, x, body.period_s, body.damping_ratio, wheel.period_s,
        wheel.damping_ratio, float(x[:, 0].max()), float(x[:, 1].max()),
        float(x[-1, 0]), float(x[-1, 1]), diff,
    )


def percent(a: float, b: float) -> float:
    """(adverse - normal) / normal in %."""
    return 100.0 * (a - b) / b


TABLE_ROWS = (
    ("body mode period", "s", "body_period_s"),
    ("body mode damping ratio", "-", "body_damping_ratio"),
    ("wheel-hop period", "s", "wheel_period_s"),
    ("wheel-hop damping ratio", "-", "wheel_damping_ratio"),
    ("x1 peak", "m/N", "x1_peak"),
    ("x2 peak", "m/N", "x2_peak"),
    ("x1 settled", "m/N", "x1_settled"),
    ("x2 settled", "m/N", "x2_settled"),
)


def table(normal: CaseResult, adverse: CaseResult) -> list[dict[str, object]]:
    rows = []
    for label, unit, attr in TABLE_ROWS:
        a, b = getattr(adverse, attr), getattr(normal, attr)
        rows.append({"quantity": label, "unit": unit, "normal": b, "adverse": a,
                     "difference_percent": percent(a, b)})
    return rows


def markdown_table(rows: list[dict[str, object]]) -> str:
    lines = ["| quantity | unit | normal | adverse | adverse vs normal |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['quantity']} | {r['unit']} | {r['normal']:.4g} | {r['adverse']:.4g} | "
            f"{r['difference_percent']:+.2f} % |"
        )
    return "\n".join(lines)


def plot_figures(normal: CaseResult, adverse: CaseResult, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    specs = [
        (3, normal, None, "Figure 3: normal conditions, unit step force"),
        (4, normal, ZOOM, "Figure 4: x1, normal conditions (enlarged time axis)"),
        (5, adverse, None, "Figure 5: adverse conditions, unit step force"),
        (6, adverse, ZOOM, "Figure 6: x1, adverse conditions (enlarged time axis)"),
    ]
    for number, case, zoom, title in specs:
        fig, ax = plt.subplots(figsize=(7, 4))
        sel = case.t <= (zoom or DURATION)
        ax.plot(case.t[sel], case.x[sel, 0] * 1e6, color="red", label="1: x1 (wheel)")
        if zoom is None:
            ax.plot(case.t[sel], case.x[sel, 1] * 1e6, color="blue", label="2: x2 (body)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("displacement [µm] per 1 N")
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = out / f"figure{number}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for case, style in ((normal, "-"), (adverse, "--")):
        axes[0].plot(case.t, case.x[:, 1] * 1e6, style, label=f"x2, {case.name}")
        sel = case.t <= ZOOM
        axes[1].plot(case.t[sel], case.x[sel, 0] * 1e6, style, label=f"x1, {case.name}")
    for ax, title in zip(axes, ("body x2", "wheel x1 (enlarged)"), strict=True):
        ax.set_title(f"normal against adverse: {title}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("displacement [µm] per 1 N")
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.tight_layout()
    path = out / "normal_vs_adverse.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


def reproduce(out: Path | None = None) -> dict[str, object]:
    normal = run_case("normal", load_model_params("normal"))
    adverse = run_case("adverse", load_model_params("adverse"))
    rows = table(normal, adverse)
    doc: dict[str, object] = {
        "dt": DT,
        "duration_s": DURATION,
        "table": rows,
        "toeplitz_check": {
            "window_s": ZOOM,
            "max_relative_difference": max(normal.toeplitz_max_rel_diff, adverse.toeplitz_max_rel_diff),
        },
    }
    if out is not None:
        doc["figures"] = [str(p) for p in plot_figures(normal, adverse, out)]
        (out / "table.md").write_text(markdown_table(rows) + "\n", encoding="utf-8")
        doc["table_file"] = str(out / "table.md")
    return doc
