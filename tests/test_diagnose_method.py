"""The diagnosis method on data with a hidden effect (engineer A's part of issue 6).

Each case draws its strength from a seed it prints (``DIAGNOSE_SEED=N`` reruns one case with another
seed); the generator's truth is only compared with the answer, never passed to ``diagnose``.
"""

from __future__ import annotations

import json
import math
import os
import random
import zlib

import numpy as np
import pytest

from tire_start_ros.analysis import effects as E
from tire_start_ros.analysis import stats
from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis import DiagnoseError, diagnose
from tire_start_ros.analysis.report.plots import signature_text
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth
from tire_start_ros.testing.truth import truth_simulate

NORMAL = load_model_params("normal")
# 20 s at 100 Hz: every effect of the library is named at moderate strength in records this short
# (as in 60 s at 200 Hz, which cost each diagnosis 4-5 times as much); the sweep (make test-sweep)
# keeps the 60 s records and counts the detection rates.
DURATION, RATE = 20.0, 100.0
MODERATE = (1.0, 1.5)  # the strength band the tests require to be found


def _seed(name: str) -> int:
    env = os.environ.get("DIAGNOSE_SEED")
    return int(env) if env else zlib.crc32(name.encode()) % 100000


def _case(effect: str, name: str | None = None) -> tuple[synth.Synthetic, int, float]:
    seed = _seed(name or effect)
    strength = 0.0 if effect == "none" else random.Random(seed).uniform(*MODERATE)
    print(f"\n{effect}: seed {seed}, strength {strength:.3f} (rerun with DIAGNOSE_SEED={seed})")
    return synth.generate(effect, strength, seed, DURATION, RATE, NORMAL), seed, strength


# --- stats -----------------------------------------------------------------------------------


def test_fit_percent_known_values():
    y = np.sin(np.linspace(0, 10, 500))
    assert stats.fit_percent(y, y) == pytest.approx(100.0)
    assert stats.fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    assert stats.fit_percent(y, 0.5 * y + 0.5 * y.mean()) == pytest.approx(50.0)


def test_ljung_box_white_passes_sinusoid_fails():
    rng = np.random.default_rng(1)
    white = rng.standard_normal(5000)
    assert stats.ljung_box(white, 20)[1] > 0.01
    sine = np.sin(0.05 * np.arange(5000)) + 0.1 * rng.standard_normal(5000)
    assert stats.ljung_box(sine, 20)[1] < 1e-10
    r = stats.acf(white, 30)
    assert r[0] == pytest.approx(1.0)
    assert np.mean(np.abs(r[1:]) < stats.correlation_bound(5000)) > 0.9


def test_ccf_finds_the_lag_and_effective_samples():
    rng = np.random.default_rng(2)
    u = rng.standard_normal(4000)
    e = np.roll(u, 5) + 0.5 * rng.standard_normal(4000)
    c = stats.ccf(u, e, 10)
    assert int(np.argmax(c)) - 10 == 5
    assert stats.effective_samples(rng.standard_normal(4000)) > 3500
    ar = np.zeros(4000)
    for k in range(1, 4000):
        ar[k] = 0.9 * ar[k - 1] + rng.standard_normal()
    assert stats.effective_samples(ar) < 300


# --- effect formulations against the independent per-sample truth ----------------------------------


@pytest.fixture(scope="module")
def fine_data():
    """10 s at 1 kHz: the effects' fitting formulations must converge to the RK4 truth."""
    return synth.generate("none", 0.0, 11, 10.0, 1000.0, NORMAL, noise=0.0).data


def _effect_agreement(truth: np.ndarray, model: np.ndarray, linear: np.ndarray) -> float:
    """Fit % of the effect's own contribution (model − linear against truth − linear), wheel and body."""
    return min(stats.fit_percent(truth[:, i] - linear[:, i], model[:, i] - linear[:, i]) for i in range(2))


@pytest.mark.parametrize(
    "effect",
    [
        "progressive_stiffness",
        "tire_liftoff",
        "damper_friction",
        "sensor_delay",
        "speed_damping",
        "flat_spot",
    ],
)
def test_effect_simulation_matches_per_sample_truth(effect, fine_data):
    d, p = fine_data, NORMAL
    u = d.inputs
    lin = E.linear_outputs(p, d.dt, u)
    z = E.linear_states(p, d.dt, u)
    eff = E.get_effect(effect)
    if effect == "progressive_stiffness":
        truth = truth_simulate(p, d.dt, u, {"b2": 0.4, "qs": (p.m1 + p.m2) * E.G / p.c1})
        model = eff.simulate(p, d, np.array([0.4, 0.0]))
    elif effect == "tire_liftoff":
        load = 1.5 * float(np.std(E.tire_force(p, z, d.road_height)))
        truth = truth_simulate(p, d.dt, u, {"static_load": load})
        model = eff.simulate(p, d, np.array([load]))
    elif effect == "damper_friction":
        ff = 0.15 * float(np.std(E.strut_force(p, z, d.road_height)))
        truth = truth_simulate(p, d.dt, u, {"friction": ff, "v0": 0.01})
        model = E.friction_outputs(p, d.dt, u, ff, 0.01)
    elif effect == "sensor_delay":
        truth = truth_simulate(p, d.dt, u, {}, delay=2.7e-3)
        model = eff.simulate(p, d, np.array([2.7e-3]))
    elif effect == "speed_damping":
        k1 = p.k1 * eff.factor(d, 1.0) * 50.0
        truth = truth_simulate(p, d.dt, u, {}, k1=k1)
        level = p.k1 * 50.0 * float(np.mean(eff.factor(d, 1.0)))  # simulate normalises by the mean factor
        model = eff.simulate(p.with_tire(p.c1, level), d, np.array([1.0]), eff.prepare(d, p))
        lin = E.linear_outputs(p.with_tire(p.c1, p.k1 * 50.0), d.dt, u)
    else:  # flat_spot: the truth steps the dip on a substep grid
        rise = E.warmup_trajectory(d)["rise"]
        sub = 4
        fine = Dataset(
            np.arange(d.n * sub) * d.dt / sub,
            *(np.zeros(d.n * sub),) * 3,
            None,
            None,
            np.repeat(d.ambient_c, sub),
            np.repeat(d.speed, sub),
        )
        dip = E.flat_spot_profile(fine, np.repeat(rise, sub), 1e-3, 10.0, oversample=1).reshape(d.n, sub)
        truth = truth_simulate(p, d.dt, u, {}, road_sub=dip, sub=sub)
        model = eff.simulate(p, d, np.array([1e-3, 10.0]), eff.prepare(d, p))
    assert np.max(np.abs(truth - lin)) > 0  # the effect does something
    # friction: the fitted force is held per sample (a stiff damping delayed by half a sample), hence 85
    assert _effect_agreement(truth, model, lin) > (85.0 if effect == "damper_friction" else 90.0)


def test_linear_truth_equals_the_exact_zoh_model(fine_data):
    d = fine_data
    truth = truth_simulate(NORMAL, d.dt, d.inputs, {})
    lin = E.linear_outputs(NORMAL, d.dt, d.inputs)
    assert min(stats.fit_percent(truth[:, i], lin[:, i]) for i in range(2)) > 99.99


# --- the diagnosis names the hidden effect ----------------------------------------------------


@pytest.mark.parametrize("effect", E.EFFECT_IDS)
def test_diagnose_names_the_hidden_effect(effect):
    syn, seed, strength = _case(effect)
    d = diagnose(syn.data, NORMAL)
    ranked = [(c.effect, round(c.delta_criterion, 1)) for c in d.candidates]
    print(f"cause {d.cause}; candidates {ranked}")
    assert d.cause == effect, f"seed {seed} strength {strength:.3f}: got {d.cause}, candidates {ranked}"
    gain = d.extended.fit_percent
    assert all(gain[o] >= d.recalibrated.fit_percent[o] - 0.05 for o in gain)
    doc = d.to_json()
    json.dumps(doc, allow_nan=False)
    assert doc["candidates"][0]["effect"] == effect
    assert all(len(getattr(d.predictions, c)) == len(d.predictions.t) for c in d.predictions.COLUMNS)
    fp = stats.fit_percent(d.predictions.x1_measured, d.predictions.x1_extended)
    assert fp == pytest.approx(gain["x1"])
    if effect == "tire_warmup":  # the signature shows c1 falling as the tire warms, as the law says
        sig = d.candidates[0].signature
        x, y, model = sig.x, sig.y, sig.lines["y_model"]
        assert sig.facts["kind"] == "stiffness_per_window"
        assert x[-1] - x[0] > 5.0, signature_text(sig).note  # kelvin of warm-up over the record
        assert np.corrcoef(x, y)[0, 1] < -0.8
        assert np.max(np.abs(y - model)) < 0.25 * (np.max(model) - np.min(model)), (y, model)


def test_clean_data_gives_none():
    for k in range(2):
        syn, seed, _ = _case("none", f"none-{k}")
        d = diagnose(syn.data, NORMAL)
        ranked = [(c.effect, round(c.delta_criterion, 1)) for c in d.candidates]
        assert d.cause == "none", f"false alarm, seed {seed}: {d.cause} {ranked}"


def test_a_constant_off_by_20_percent_is_parameter_mismatch():
    seed = _seed("parameter_mismatch")
    # Force exactly 20 % on a named constant (the generator picks one at random).
    truth_p = NORMAL.as_dict()
    truth_p["suspension_stiffness"] *= 1.2
    syn = synth.generate("none", 0.0, seed, DURATION, RATE, load_model_params("normal").__class__(**truth_p))
    d = diagnose(syn.data, NORMAL)
    assert d.cause == "parameter_mismatch", [(c.effect, c.delta_criterion) for c in d.candidates]
    assert d.detail.parameters[0] == "suspension_stiffness"
    assert d.detail.moved["suspension_stiffness"].change_percent == pytest.approx(20.0, abs=2.0)


def test_generated_parameter_mismatch_names_the_constant():
    syn, seed, _ = _case("parameter_mismatch", "pm-generated")
    d = diagnose(syn.data, NORMAL)
    assert d.cause == "parameter_mismatch"
    assert d.detail.parameters[0] == syn.truth["parameter"], (seed, d.detail)


# --- bad input -----------------------------------------------------------------------------


def _small() -> Dataset:
    return synth.generate("none", 0.0, 3, 8.0, 200.0, NORMAL).data


def test_bad_input_messages():
    d = _small()
    with pytest.raises(DiagnoseError, match="no measured/x1 or measured/x2"):
        diagnose(Dataset(d.t, d.force, d.road_height, d.actuator_force, None, None), NORMAL)
    z = np.zeros(d.n)
    with pytest.raises(DiagnoseError, match="no input"):
        diagnose(Dataset(d.t, z, z, z, d.x1, d.x2), NORMAL)
    with pytest.raises(DiagnoseError, match="too short"):
        diagnose(d.slice(0, 100), NORMAL)
    x1 = d.x1.copy()
    x1[10] = math.nan
    with pytest.raises(DiagnoseError, match="x1 has 1 NaN"):
        diagnose(Dataset(d.t, d.force, d.road_height, d.actuator_force, x1, d.x2), NORMAL)


def test_a_rate_below_the_models_modes_is_said_first():
    """Found from outside (session 26): a CSV's time column in ms imported as seconds gave a
    0.2 Hz record, diagnosed `unexplained` without a word that no mode can be seen at that rate."""
    from tire_start_ros.analysis.diagnosis import prepare

    d = _small()
    slow = d.with_signals(t=d.t * 1000.0)  # 5 ms read as 5 s
    notes = prepare.prepare(slow, NORMAL, None, lambda data, outputs: 1.0).notes
    assert notes[0].startswith("sampled at 0.2 Hz, below twice the highest mode"), notes
    assert "milliseconds read as seconds" in notes[0]
    assert not any("below twice the highest mode" in n
                   for n in prepare.prepare(d, NORMAL, None, lambda data, outputs: 1.0).notes)


def test_missing_signals_skip_candidates_with_a_note_and_validate_resamples():
    d = _small()
    bare = Dataset(d.t, d.force, d.road_height, d.actuator_force, d.x1, None)
    v = synth.generate("none", 0.0, 4, 8.0, 400.0, NORMAL).data
    stages = []
    out = diagnose(bare, NORMAL, validate=v, progress=lambda s, f: stages.append(f))
    notes = " ".join(out.notes)
    for eff in ("tire_warmup", "speed_damping", "flat_spot"):
        assert f"{eff} skipped" in notes
    assert "resampled" in notes and "x2 not measured" in notes
    assert stages[-1] == 1.0 and stages == sorted(stages)
    assert np.all(np.isnan(out.predictions.x2_measured))
    json.dumps(out.to_json(), allow_nan=False)


def test_synth_cli_writes_a_measured_bag_and_keeps_the_truth_apart(tmp_path):
    from tire_start_ros.analysis.load import load_bag
    from tire_start_ros.cli.main import main

    bag, truth = tmp_path / "bag", tmp_path / "truth.json"
    args = ["synth", "--effect", "sensor_delay", "--duration", "4", "--rate", "200", "--seed", "5", "--tpms"]
    assert main([*args, "--out", str(bag), "--truth", str(truth)]) == 0
    assert json.loads(truth.read_text())["effect"] == "sensor_delay"
    assert not any("sensor_delay" in p.read_bytes().decode("latin-1") for p in bag.iterdir())
    d = load_bag(bag)
    ref = synth.generate("sensor_delay", 1.0, 5, 4.0, 200.0, NORMAL, tpms=True).data
    assert d.n == ref.n and np.allclose(d.x1, ref.x1) and np.allclose(d.force, ref.force)
    assert d.tire_temperature_c is not None and d.speed is not None
    assert main([*args, "--out", str(bag)]) == 2  # exists


def test_constants_moved_beside_the_causes_are_noted_when_determined_and_large():
    """Found from outside: a 7.7 ms delay beside a body 20 % heavier named the delay alone, and the
    heavier body showed only in the extended model's constants. The note's rule: moved by more than
    MOVED_NOTE_PERCENT and MOVED_Z σ, not already named (at a bound, implausible)."""
    from tire_start_ros.analysis.diagnosis import choose, fit

    x = np.array([math.log(1.03), math.log(1.22), math.log(0.8), math.log(1.5), 0.0, math.log(0.85), 0.0])
    sds = np.array([0.001, 0.004, 0.004, 0.2, 0.01, 0.004, 0.01])  # tire stiffness -20 %, but skipped
    m = fit.Model("sensor_delay", None, x, 7, cov=np.diag(sds**2))
    moved = fit.moved_beside(m, ["tire_stiffness"], choose.MOVED_NOTE_PERCENT, choose.MOVED_Z)
    # wheel +3 % (too small), body +22 % (noted), tire stiffness skipped, suspension stiffness +50 %
    # but 2 σ (undetermined), suspension damping -15 % (noted)
    assert set(moved) == {"body_mass", "suspension_damping"}, moved
    assert moved["body_mass"][0] == pytest.approx(22.0) and moved["body_mass"][1] == pytest.approx(0.4)
    note = choose.moved_beside_note(moved)
    assert note.startswith("beside the causes, the final model moves body mass +22.0 % (± 0.4 %), "
                           "suspension damping -15.0 % (± 0.4 %) from nominal"), note
