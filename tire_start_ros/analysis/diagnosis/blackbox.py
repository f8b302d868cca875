"""Step 1a of the diagnosis: the black-box linear reference (contract §5 ``reference``).

A linear model of the same inputs and outputs with no physics in it
(:func:`tire_start_ros.analysis.reference.identify`), fitted on the same (decimated) fit data and
scored by pure simulation on the same validation data as every physical model (from rest at the
record's start, like them). The physical model
below it means its structure is wrong (inputs, sensors, a missing mode); above it, that a named
nonlinearity is real.
"""

from __future__ import annotations

import time

import numpy as np

from tire_start_ros.analysis.diagnosis.prepare import FIT_MAX_SAMPLES, INPUT_NAMES, Prepared, decimate
from tire_start_ros.analysis.diagnosis.result import Reference
from tire_start_ros.analysis.diagnosis.score import Validation


def reference(prep: Prepared, val: Validation) -> Reference:
    """The reference's fit % on the validation data; a Reference with a ``note`` when it fails."""
    from tire_start_ros.analysis import reference as blackbox

    t0 = time.perf_counter()
    # Contiguous data for the subspace step: the whole fit part, or its last FIT_MAX_SAMPLES on a
    # long record (nearest the held-out part; a drive's first minute may hold no road input yet).
    # Outputs measured at every k-th sample only (prep.fit.output_every): the reference lives at
    # their rate, on the inputs' means over each of their intervals (prepare.decimate).
    k = prep.fit.output_every
    fit, record = decimate(prep.fit, k), decimate(prep.record, k)
    part = fit.slice(max(fit.n - FIT_MAX_SAMPLES, 0), fit.n)
    names = [n for n in INPUT_NAMES if np.any(getattr(part, n) != 0.0)]
    u = np.column_stack([getattr(part, n) for n in names])
    y = np.column_stack([getattr(part, o) for o in prep.outputs])
    try:
        model = blackbox.identify(u, y, part.dt)
        u_rec = np.column_stack([getattr(record, n) for n in names])
        y_hat = model.simulate(u_rec)[np.minimum(val.rows // k, record.n - 1)]
    except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
        return Reference(fit_percent={}, model="none", order=0, seconds=time.perf_counter() - t0,
                         note=f"no black-box reference: {exc}")
    full = np.zeros((len(y_hat), 2))
    for j in range(len(prep.outputs)):
        full[:, val.cols[j]] = y_hat[:, j]
    return Reference(fit_percent=val.fit_percent(full), model=model.describe(), order=int(model.order),
                     seconds=time.perf_counter() - t0, note="; ".join(model.notes) or None)
