"""The black-box linear reference (analysis/reference.py): it reaches what the true linear system
reaches, with white or coloured noise, with a delay or a flipped input, falls clearly short on a
nonlinear system, answers bad data with a plain ValueError, and on the Quanser rig."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from tire_start_ros.analysis.reference import ReferenceModel, identify
from tire_start_ros.analysis.stats import fit_percent
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.state_space import discretize
from tire_start_ros.testing.truth import truth_simulate

RIG = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "quanser_rig"
DT = 1.0 / 800.0  # ~20 samples per period of the normal car's 39 Hz wheel mode, as the diagnosis decimates
HOLDOUT = 0.3


def filtered_noise(rng: np.random.Generator, n: int, scale: float, pole: float) -> np.ndarray:
    """Low-passed white noise of standard deviation ~scale (a road, a force)."""
    x = lfilter([1.0 - pole], [1.0, -pole], rng.standard_normal(n))
    return scale * x / x.std()


def quarter_car_inputs(rng: np.random.Generator, n: int) -> np.ndarray:
    """[wheel force (N), road height (m), actuator force (N)]: kN, cm and 100 N scales."""
    return np.column_stack([
        filtered_noise(rng, n, 1000.0, 0.9),
        filtered_noise(rng, n, 0.01, 0.95),
        filtered_noise(rng, n, 200.0, 0.9),
    ])


def quarter_car(u: np.ndarray, dt: float = DT) -> np.ndarray:
    """[x1, x2] (m) of the linear quarter car (normal preset, exact ZOH), from rest."""
    Phi, Gamma = discretize(load_model_params("normal"), dt)
    x = np.zeros(4)
    y = np.empty((len(u), 2))
    for i in range(len(u)):
        y[i] = x[0], x[2]
        x = Phi @ x + Gamma @ u[i]
    return y


def held_out_fits(y: np.ndarray, yhat: np.ndarray, start: int) -> list[float]:
    return [fit_percent(y[start:, o], yhat[start:, o]) for o in range(y.shape[1])]


def reference_vs_truth(u: np.ndarray, y: np.ndarray, y_truth: np.ndarray, **kw) -> tuple[
        ReferenceModel, list[float], list[float]]:
    """The reference fitted on the first 70 %, simulated over the whole record from rest; fit % on
    the last 30 % of the reference and of the truth (both against the noisy measurement)."""
    n_fit = int(round((1.0 - HOLDOUT) * len(u)))
    model = identify(u[:n_fit], y[:n_fit], DT, **kw)
    ref = held_out_fits(y, model.simulate(u), n_fit)
    truth = held_out_fits(y, y_truth, n_fit)
    print(model.describe(), {k: round(v, 2) for k, v in model.selection.items()},
          "reference", np.round(ref, 2), "truth", np.round(truth, 2))
    return model, ref, truth


def test_known_fourth_order_system_with_white_noise():
    rng = np.random.default_rng(1)
    u = quarter_car_inputs(rng, 8000)
    y_true = quarter_car(u)
    y = y_true + 0.05 * y_true.std(axis=0) * rng.standard_normal(y_true.shape)
    model, ref, truth = reference_vs_truth(u, y, y_true)
    for r, t in zip(ref, truth, strict=True):
        assert r >= t - 1.0
    assert model.order == 4 or model.selection[4] >= max(model.selection.values()) - 0.5
    assert model.spectral_radius < 1.0
    assert model.A.shape == (model.order, model.order) and model.B.shape == (model.order, 3)
    assert model.C.shape == (2, model.order) and model.D.shape == (2, 3) and model.offsets.shape == (2,)
    assert "order" in model.describe() and "3 inputs, 2 outputs" in model.describe()


def test_coloured_output_noise_still_gives_the_deterministic_fit():
    """Output error, not prediction error: strongly coloured noise (AR(1), pole 0.95, lag-one
    correlation 0.95, corner ~6 Hz between the two modes, 30 % of the output's spread) must not
    pull the model towards the noise. (With the pole at 0.99, noise in the body mode's own band,
    the fit stays below the truth's: local minima of the output-error criterion; see the module.)"""
    rng = np.random.default_rng(2)
    u = quarter_car_inputs(rng, 8000)
    y_true = quarter_car(u)
    noise = np.column_stack([filtered_noise(rng, len(u), 1.0, 0.95) for _ in range(2)])
    y = y_true + 0.3 * y_true.std(axis=0) * noise
    model, ref, truth = reference_vs_truth(u, y, y_true)
    n_fit = int(round((1.0 - HOLDOUT) * len(u)))
    clean = held_out_fits(y_true, model.simulate(u), n_fit)
    print("against the noise-free outputs", np.round(clean, 2))
    for r, t, c in zip(ref, truth, clean, strict=True):
        assert r >= t - 1.0
        assert c >= 85.0


def test_delay_and_flipped_input_fit_as_well_as_the_truth():
    """No physics to get wrong: the actuator force entering with the opposite sign and the
    measurements two samples late are just another linear system."""
    rng = np.random.default_rng(3)
    u = quarter_car_inputs(rng, 8000)
    flipped = u * np.array([1.0, 1.0, -1.0])
    y_true = np.vstack([np.zeros((2, 2)), quarter_car(flipped)[:-2]])
    y = y_true + 0.05 * y_true.std(axis=0) * rng.standard_normal(y_true.shape)
    model, ref, truth = reference_vs_truth(u, y, y_true)
    for r, t in zip(ref, truth, strict=True):
        assert r >= t - 1.0
    # the assumed structure (no flip, no delay) is far off: the test is not trivial
    wrong = held_out_fits(y, quarter_car(u), int(round((1.0 - HOLDOUT) * len(u))))
    assert max(wrong) < min(truth) - 20.0


def test_nonlinear_system_stays_clearly_below_the_truth():
    """A tire that lifts off (contact force cannot pull, RK4 oracle): no linear model reaches the
    truth, so the physical model above the reference means the nonlinearity is real."""
    rng = np.random.default_rng(4)
    p = load_model_params("normal")
    n = 6000
    u = np.column_stack([np.zeros(n), filtered_noise(rng, n, 0.012, 0.9), np.zeros(n)])
    static_load = (p.m1 + p.m2) * 9.81
    y_true = truth_simulate(p, DT, u, {"static_load": static_load})
    y = y_true + 0.02 * y_true.std(axis=0) * rng.standard_normal(y_true.shape)
    model, ref, truth = reference_vs_truth(u, y, y_true)
    assert min(truth) > 95.0
    for r, t in zip(ref, truth, strict=True):
        assert r < t - 5.0


# --- degenerate input -------------------------------------------------------------------------


def small_case(n: int = 3000, seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = quarter_car_inputs(rng, n)
    y = quarter_car(u)
    return u, y + 0.02 * y.std(axis=0) * rng.standard_normal(y.shape)


def test_one_output_and_a_zero_input_column():
    u, y = small_case()
    u[:, 0] = 0.0  # no wheel force measured
    model = identify(u, y[:, 1], DT)  # 1-D y: one output
    assert model.C.shape[0] == 1 and model.inputs_used == (1, 2)
    assert np.all(model.B[:, 0] == 0.0) and np.all(model.D[:, 0] == 0.0)
    assert any("column 0" in note for note in model.notes)
    yhat = model.simulate(u)
    assert yhat.shape == (len(u), 1)
    assert fit_percent(y[:, 1], yhat[:, 0]) > 90.0
    assert "2 inputs, 1 output" in model.describe()


@pytest.mark.parametrize(
    "case, message",
    [
        ("very short", "too short"),
        ("all inputs zero", "nothing to respond to"),
        ("constant output", "constant"),
        ("NaN", "NaN"),
        ("lengths differ", "same time grid"),
        ("bad dt", "dt"),
        ("bad fraction", "selection_fraction"),
        ("3-D input", "shape"),
    ],
)
def test_bad_data_gives_a_plain_value_error(case, message):
    u, y = small_case(400)
    dt, kw = DT, {}
    if case == "very short":
        u, y = u[:20], y[:20]
    elif case == "all inputs zero":
        u = np.zeros_like(u)
    elif case == "constant output":
        y[:, 1] = 0.25
    elif case == "NaN":
        y[7, 0] = np.nan
    elif case == "lengths differ":
        y = y[:-1]
    elif case == "bad dt":
        dt = 0.0
    elif case == "bad fraction":
        kw = {"selection_fraction": 1.0}
    elif case == "3-D input":
        u = u[:, :, None]
    with pytest.raises(ValueError, match=message):
        identify(u, y, dt, **kw)


@pytest.mark.parametrize("n", [30, 45, 80, 150])
def test_short_data_gives_a_model_or_a_plain_error(n):
    """Near the minimum length: a valid stable model, or a ValueError that says it is too short;
    never an obscure numpy error."""
    u, y = small_case(n, seed=6)
    try:
        model = identify(u, y, DT)
    except ValueError as exc:
        assert "too short" in str(exc)
        return
    assert 1 <= model.order <= 10 and model.spectral_radius < 1.0
    assert np.all(np.isfinite(model.simulate(u)))


def test_time_budget_keeps_a_valid_model():
    """A budget too small for any refinement still returns the subspace model (never times out
    into an error)."""
    u, y = small_case(3000)
    model = identify(u, y, DT, time_budget_s=0.0)
    assert model.spectral_radius < 1.0
    assert "output-error" in model.method
    assert fit_percent(y[:, 0], model.simulate(u)[:, 0]) > 50.0


# --- the Quanser rig -------------------------------------------------------------------------


def load_rig(run: str) -> tuple[np.ndarray, np.ndarray]:
    """u = [wheel force (absent: 0), road height, actuator force], y = [x1, x2], with the CSV
    reader of ``tire-start import-csv`` and the README's column mapping."""
    from tire_start_ros.cli.import_csv import _Group, load_group

    t, plates = load_group(_Group(RIG / f"{run}_plates.csv",
                                  [("2", "road/height"), ("4", "measured/x1"), ("6", "measured/x2")]))
    ta, act = load_group(_Group(RIG / f"{run}_actuator.csv", [("2", "suspension/actuator_force")]))
    assert np.allclose(t, ta)
    u = np.column_stack([np.zeros(len(t)), plates["road/height"], act["suspension/actuator_force"]])
    return u, np.column_stack([plates["measured/x1"], plates["measured/x2"]])


@pytest.mark.skipif(not RIG.is_dir(), reason="rig data not available (../shared/datasets/quanser_rig)")
def test_quanser_rig_run1_and_run3():
    """Fitted on one run, simulated from the start of the other (the diagnosis's --validate).

    run3 -> run1: the road and actuator force move independently in run3 (correlation 0.03) and
    the reference reaches about 90 / 87 % on run1 (README, rig section: the physical model,
    refit and extended, reaches 85 / 73 and 88 / 78 % there). run1 -> run3: the two inputs are
    correlated at 0.91 in run1, so a black box cannot tell their effects apart, and it fails on
    run3 where they are independent; the note says so (no bound claimed there)."""
    u1, y1 = load_rig("run1")
    u3, y3 = load_rig("run3")
    m31 = identify(u3, y3, 0.002)
    fit31 = [fit_percent(y1[:, o], m31.simulate(u1)[:, o]) for o in range(2)]
    m13 = identify(u1, y1, 0.002)
    fit13 = [fit_percent(y3[:, o], m13.simulate(u3)[:, o]) for o in range(2)]
    print("run3 -> run1:", m31.describe(), np.round(fit31, 1), m31.notes)
    print("run1 -> run3:", m13.describe(), np.round(fit13, 1), m13.notes)
    assert m31.inputs_used == (1, 2) and m31.spectral_radius < 1.0
    assert min(fit31) > 85.0
    assert not any("correlated" in note for note in m31.notes)
    assert any("correlated at +0.91" in note for note in m13.notes)
