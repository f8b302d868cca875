"""Helpers of the effects' signatures: evidence as numbers (the report draws and labels them)."""

from __future__ import annotations

import math

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulator import linear_outputs


def binned(x: np.ndarray, y: np.ndarray, bins: int = 12, stat: str = "mean") -> tuple[list, list]:
    """Mean (or RMS) of y in ``bins`` quantile bins of x; empty when there are too few points."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < bins * 5:
        return [], []
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    xs, ys = [], []
    for b in range(len(edges) - 1):
        m = idx == b
        if m.sum() < 3:
            continue
        xs.append(float(np.mean(x[m])))
        ys.append(float(np.sqrt(np.mean(y[m] ** 2)) if stat == "rms" else np.mean(y[m])))
    return xs, ys


def first_residual(residual: np.ndarray) -> tuple[np.ndarray, str]:
    """The wheel residual when present, else the body residual (columns may be NaN), and its name."""
    r = np.asarray(residual, float)
    return (r[:, 0], "x1") if np.isfinite(r[:, 0]).any() else (r[:, 1], "x2")


def residual_against(kind: str, x: np.ndarray, residual: np.ndarray, x_quantity: str, x_unit: str,
                     bins: int = 14) -> dict:
    """The body's (else the wheel's) mean residual binned against x: the strut effects' evidence."""
    e = np.asarray(residual, float)
    col = 1 if np.isfinite(e[:, 1]).any() else 0
    xs, ys = binned(x, e[:, col], bins, "mean")
    output = "x2" if col == 1 else "x1"
    return {"kind": kind, "x": xs, "y": ys, "x_quantity": x_quantity, "x_unit": x_unit,
            "y_quantity": f"mean {output} residual", "y_unit": "m", "output": output}


def windowed_tire_stiffness(
    record: Dataset, params: QuarterCarParams, windows: int = 12
) -> tuple[np.ndarray, np.ndarray]:
    """c1 estimated window by window from the record, the other constants held at ``params``.

    Linearised about the constant-coefficient model: in each window Δc1 = Σ J·r / Σ J² over the
    measured outputs (each scaled by its RMS), with r the measured minus the simulated output and
    J = ∂y/∂c1 (one extra simulation), both with the window's mean removed so offsets drop out.
    The wheel-hop transient that carries a change across a window boundary lasts ~25 ms: far
    shorter than a window. Returns (window starts, c1 estimates in N/m).
    """
    u = record.inputs
    y0 = linear_outputs(params, record.dt, u, record.hold)
    rel = 1e-3
    y1 = linear_outputs(params.with_tire(params.c1 * (1 + rel), params.k1), record.dt, u, record.hold)
    jac = (y1 - y0) / (params.c1 * rel)
    cols = {"x1": 0, "x2": 1}
    meas = {k: np.asarray(v, float) for k, v in record.outputs.items() if k in cols}
    edges = np.linspace(0, record.n, windows + 1).astype(int)
    est = np.full(windows, np.nan)
    for w in range(windows):
        a, b = edges[w], edges[w + 1]
        num = den = 0.0
        for k, m in meas.items():
            j = jac[a:b, cols[k]] - np.mean(jac[a:b, cols[k]])
            r = m[a:b] - y0[a:b, cols[k]]
            r = r - np.nanmean(r)
            scale = max(float(np.nanstd(m)), 1e-300) ** 2
            ok = np.isfinite(r)
            num += float(np.sum(j[ok] * r[ok])) / scale
            den += float(np.sum(j[ok] ** 2)) / scale
        if den > 0:
            est[w] = params.c1 + num / den
    return edges[:-1], est


def residual_spectrum(residual: np.ndarray, dt: float, f_max: float = 60.0) -> tuple[list, list]:
    """Welch PSD (m²/Hz) of a residual up to ``f_max`` Hz, segments of about 8 s."""
    from scipy.signal import welch

    e = np.where(np.isfinite(residual), residual, 0.0)
    nper = int(min(len(e), max(64, 2 ** int(math.log2(max(8.0 / dt, 64))))))
    f, pxx = welch(e, fs=1.0 / dt, nperseg=nper)
    keep = f <= min(f_max, f[-1])
    return f[keep].tolist(), pxx[keep].tolist()


def lag_correlation(y: np.ndarray, yh: np.ndarray, lags: np.ndarray) -> list[float]:
    """Correlation of the sample differences of y and of yh shifted by each lag (samples): the
    fast wheel dynamics dominate the differences, so a delay shows as a sharp peak."""
    y = np.asarray(y, float) - np.mean(y)
    yh = np.asarray(yh, float) - np.mean(yh)
    d, dh = np.diff(y), np.diff(yh)
    vals = []
    for k in lags.tolist():
        a = d[k:] if k >= 0 else d[:k]
        b = dh[: len(dh) - k] if k >= 0 else dh[-k:]
        den = math.sqrt(float(a @ a) * float(b @ b)) or 1.0
        vals.append(float(a @ b) / den)
    return vals
