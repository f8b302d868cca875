"""``tire-start diagnose`` end to end: JSON of contract §5, predictions CSV, HTML report, rig data."""

from __future__ import annotations

import csv
import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis import result as R
from tire_start_ros.analysis.effects import ALL_CAUSES, EFFECT_IDS
from tire_start_ros.analysis.report import write_report
from tire_start_ros.bags import cdr
from tire_start_ros.bags.topics import topic_type
from tire_start_ros.bags.writer import BagWriter
from tire_start_ros.cli.main import main
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.testing import synth
from tire_start_ros.testing.input_bags import write_bag

REPO = Path(__file__).resolve().parents[1]
RIG = REPO.parent / "shared" / "datasets" / "quanser_rig"
EPOCH_NS = 946_684_800 * 1_000_000_000
EFFECTS = (
    "none",
    "parameter_mismatch",
    "tire_warmup",
    "speed_damping",
    "progressive_stiffness",
    "tire_liftoff",
    "flat_spot",
    "sensor_delay",
    "damper_friction",
)


def fit_percent(y, yhat):
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    return 100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean()))


def generated_bag(path, effect="tire_warmup", seed=3, duration=20.0, rate=100.0):
    """A measured-style bag from the test generator (one hidden effect at strength 1); 20 s at
    100 Hz name the effect as 60 s at 200 Hz do, for a fifth of the diagnosis's cost."""
    return write_bag(synth.generate(effect, 1.0, seed, duration=duration, rate=rate).data, path)


# -- the report on a hand-made diagnosis (no dependence on the method) --------------------------------
def fake_diagnosis(cause="tire_warmup", n=3000, dt=0.01):
    """A Diagnosis with made-up numbers, built from the result types the method returns."""
    rng = np.random.default_rng(0)
    t = np.arange(n) * dt
    x2 = 0.01 * np.sin(2 * np.pi * 1.2 * t) * np.exp(-t / 20)
    x1 = 0.002 * np.sin(2 * np.pi * 9 * t + 0.3)
    pred = R.Predictions(
        t=t,
        x1_measured=x1 + rng.normal(0, 1e-5, n),
        x2_measured=x2 + rng.normal(0, 1e-4, n),
        x1_baseline=0.8 * x1,
        x2_baseline=1.1 * x2,
        x1_extended=0.99 * x1,
        x2_extended=1.01 * x2,
    )
    lags = np.arange(0, 31)
    acf = {"x1": np.r_[1.0, 0.8 ** lags[1:]], "x2": np.r_[1.0, rng.normal(0, 0.02, 30)]}
    ccf = {k: {i: rng.normal(0, 0.05, 61) for i in ("force", "road_height")} for k in ("x1", "x2")}
    nominal = QuarterCarParams(25.0, 400.0, 1.5e6, 2.0e4, 10.0, 1.5e3)
    refit = replace(nominal, tire_stiffness=1.7e6)
    cands = [
        R.Candidate(
            effect=e,
            summary=f"{e} summary",
            params={"scale": 1.0 - 0.1 * i},
            units={"scale": ""},
            uncertainty={"scale": 0.05},
            constants=refit,
            criterion=-1e4 + 50 * i,
            delta_criterion=-200.0 + 50 * i,
            residual_power_ratio=0.5,
            fit_percent={"x1": 95.0 - i, "x2": 97.0 - i},
            fit_seconds=1.0,
            signature=R.Signature(e, np.linspace(-30, 20, 20), np.linspace(3, 0.5, 20),
                                  facts={"kind": "residual_vs_temperature", "output": "x1"}),
        )
        for i, e in enumerate(EFFECTS[2:])
    ]
    if cause in EFFECTS[2:]:
        cands.sort(key=lambda c: c.effect != cause)
    moved = R.MovedConstant(1.5e6, 1.7e6, 13.3, 2.0, 6.0)
    detail = {
        "none": R.NoCause("nothing beats the nominal model", -1.0, cands[0].effect, -200.0),
        "parameter_mismatch": R.MismatchCause(["tire_stiffness"], {"tire_stiffness": moved}, -50.0,
                                              cands[0].effect, -5.0),
        "unexplained": R.UnexplainedCause("the residual still correlates with the inputs", {"excess": {}},
                                          cands[0].effect, -5.0),
    }.get(cause) or R.EffectCause(cause, "summary", {"scale": 1.0}, {"scale": 0.05}, {"scale": ""}, -200.0,
                                  cands[1].effect, -150.0)
    return R.Diagnosis(
        baseline=R.Baseline(
            fit_percent={"x1": 60.2, "x2": -12.5},
            whiteness_p={"x1": 1e-12, "x2": 0.3},
            ljung_box_q={"x1": 500.0, "x2": 20.0},
            cross_correlation_max={
                "x1": {"force": 0.4, "road_height": 0.02},
                "x2": {"force": 0.01, "road_height": 0.3},
            },
            cross_correlation_bound=0.047,
        ),
        recalibrated=R.Recalibration(
            params=refit,
            fit_percent={"x1": 80.0, "x2": 90.0},
            moved={"tire_stiffness": moved},
            offsets={"x1": 0.0, "x2": 0.0},
            criterion=-9800.0,
            delta_criterion_vs_nominal=-50.0,
            residual_power_ratio_vs_nominal=0.8,
        ),
        cause=cause,
        detail=detail,
        candidates=cands,
        extended=R.Extended(cause, {"x1": 95.0, "x2": 97.0}, {"x1": 0.5, "x2": 0.5}),
        validation="the last 30 % of fit.bag (t ≥ 42 s)",
        predictions=pred,
        residual_analysis=R.ResidualAnalysis(lags, np.arange(-30, 31), acf, ccf, 0.047),
        notes=["fit data: fit note: resampled", "decimated 1000 Hz → 100 Hz with block-averaged inputs"],
    )


def _referenced_images(index: Path) -> list[str]:
    return re.findall(r"<img src='([^']+)'", index.read_text(encoding="utf-8"))


@pytest.mark.parametrize("cause", ["tire_warmup", "none", "parameter_mismatch", "unexplained"])
def test_report_from_a_hand_made_diagnosis(tmp_path, cause):
    diag = fake_diagnosis(cause)
    fit = Dataset(np.arange(10.0), *(np.zeros(10),) * 5, source="fit.bag", notes=["fit note: resampled"])
    index = write_report(diag, fit, None, tmp_path / "rep")
    text = index.read_text(encoding="utf-8")
    imgs = _referenced_images(index)
    for name in (
        "fit.png",
        "fit_zoom.png",
        "residuals.png",
        "acf.png",
        "ccf.png",
        "signature.png",
        "signatures.png",
    ):
        assert name in imgs
    for name in imgs:
        assert (index.parent / name).stat().st_size > 2000
    assert "How far is the seed" in text and "Which physical effect" in text and "How much better" in text
    assert "60.2 %" in text and "-12.5 %" in text and "95.0 %" in text  # the numbers in the summary
    assert "fit note: resampled" in text and "decimated 1000 Hz" in text
    assert "tire_stiffness" in text and "+13.3 %" in text
    assert "http" not in text.replace("http-equiv", "")  # self-contained: no external resources
    if cause == "none":
        assert "None of the 7 candidate effects" in text
        assert "not significant" in text
    elif cause == "parameter_mismatch":
        assert "cause is <span class='cause'>parameter_mismatch</span>" in text


def test_report_with_one_output_and_no_candidates(tmp_path):
    diag = fake_diagnosis("none")
    for k in ("x2_measured", "x2_baseline", "x2_extended"):
        setattr(diag.predictions, k, np.full(len(diag.predictions.t), np.nan))
    diag.candidates = []
    diag.residual_analysis = R.ResidualAnalysis(np.zeros(0), np.zeros(0), {}, {}, 0.047)
    index = write_report(diag, None, None, tmp_path / "rep")
    imgs = _referenced_images(index)
    assert "fit.png" in imgs and "signature.png" not in imgs
    assert "No candidate effect was fitted" in index.read_text(encoding="utf-8")


# -- the command ------------------------------------------------------------------------------------
def run_cli(argv, capsys):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_bad_input_is_one_line_exit_2(tmp_path, capsys):
    t = np.arange(1000) / 250
    with BagWriter(tmp_path / "noout", wall_clock=False) as w:
        w.add_topic("wheel/force", topic_type("wheel/force"))
        for ti in t:
            ns = EPOCH_NS + int(ti * 1e9)
            w.write("/wheel/force", cdr.wrench_stamped(ns, 1.0), ns)
    rc, out, err = run_cli(["diagnose", tmp_path / "noout", "--params", "normal", "--json"], capsys)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "no measured/x1 or measured/x2 topic: nothing to compare" in err
    rc, out, err = run_cli(["diagnose", tmp_path / "missing", "--params", "normal"], capsys)
    assert rc == 2 and "cannot read the bag" in err and "Traceback" not in err
    rc, out, err = run_cli(["diagnose", tmp_path / "noout", "--params", "no_such_preset"], capsys)
    assert rc == 2 and "parameter file 'no_such_preset' not found" in err


def test_predictions_writer_recomputes(tmp_path):
    from tire_start_ros.cli.diagnose import PREDICTION_COLUMNS, write_predictions

    diag = fake_diagnosis()
    diag.predictions.x2_extended = np.full(len(diag.predictions.t), np.nan)  # x2 not measured
    path = write_predictions(diag.predictions, tmp_path / "p.csv")
    with open(path) as f:
        assert next(csv.reader(f)) == list(PREDICTION_COLUMNS)
    a = np.genfromtxt(path, delimiter=",", names=True)
    assert np.all(np.isnan(a["x2_extended"]))
    assert fit_percent(a["x1_measured"], a["x1_baseline"]) == pytest.approx(
        fit_percent(diag.predictions.x1_measured, diag.predictions.x1_baseline), abs=1e-6
    )


def check_document(doc):
    """Contract §5's fields, and the verdict consistent with the causes."""
    for key in ("baseline", "cause", "detail", "candidates", "extended", "validation", "causes",
                "reference", "unexplained"):
        assert key in doc, key
    assert doc["cause"] in ALL_CAUSES
    assert isinstance(doc["causes"], list) and set(doc["causes"]) <= set(EFFECT_IDS)
    if doc["causes"]:
        assert doc["cause"] == doc["causes"][0]
        assert doc["extended"]["effect"] == "+".join(doc["causes"])
    else:
        assert doc["cause"] in ("none", "parameter_mismatch", "unexplained")
    assert set(doc["reference"]["fit_percent"]) == set(doc["baseline"]["fit_percent"])
    assert doc["reference"]["model"]
    for key in ("residual_whiteness_p", "cross_correlation_max", "verdict"):
        assert key in doc["unexplained"], key
    for key in ("fit_percent", "whiteness_p", "cross_correlation_max", "cross_correlation_bounds"):
        assert key in doc["baseline"], key
    assert "fit_percent" in doc["extended"]
    assert "fit_percent" in doc["recalibrated"]
    assert isinstance(doc["candidates"], list)
    for c in doc["candidates"]:
        for key in ("effect", "params", "criterion", "fit_percent"):
            assert key in c, key
    json.dumps(doc, allow_nan=False)


def test_diagnose_end_to_end(tmp_path, capsys):
    bag = generated_bag(tmp_path / "bag")
    rc, out, err = run_cli(
        [
            "diagnose",
            bag,
            "--params",
            "normal",
            "--json",
            "--predictions",
            tmp_path / "p.csv",
            "--report",
            tmp_path / "rep",
        ],
        capsys,
    )
    assert rc == 0, err
    doc = json.loads(out)  # the one JSON document, nothing else on stdout
    check_document(doc)
    assert len(doc["candidates"]) == len(EFFECT_IDS)  # the data have every signal: every effect tried
    for c in doc["candidates"]:  # every signature labelled by the report's table, from its numbers
        sig = c["signature"]
        assert sig["kind"] and sig["xlabel"] and sig["note"], c
        assert sig["title"] != f"{c['effect']}: signature", c
    a = np.genfromtxt(tmp_path / "p.csv", delimiter=",", names=True)
    assert list(a.dtype.names) == [
        "t",
        "x1_measured",
        "x2_measured",
        "x1_baseline",
        "x2_baseline",
        "x1_extended",
        "x2_extended",
    ]
    for k in ("x1", "x2"):
        for kind, section in (("baseline", "baseline"), ("extended", "extended")):
            want = doc[section]["fit_percent"][k]
            assert fit_percent(a[f"{k}_measured"], a[f"{k}_{kind}"]) == pytest.approx(want, abs=0.05)
    index = tmp_path / "rep" / "index.html"
    imgs = _referenced_images(index)
    assert {"fit.png", "residuals.png", "acf.png", "ccf.png"} <= set(imgs)
    for name in imgs:
        assert (tmp_path / "rep" / name).is_file()
    assert doc["data"]["report"] == str(index)
    # the human-readable form
    rc, out, err = run_cli(["diagnose", bag, "--params", "normal", "--report", tmp_path / "rep2"], capsys)
    assert rc == 0 and "cause: " in out and "seed model (nominal constants): fit" in out
    # the verdict in words, the same in the terminal and the report, and the report's path last
    last = out.strip().splitlines()
    assert last[-2].startswith("verdict: Cause: tire_warmup")
    assert last[-1] == f"report: {tmp_path / 'rep2' / 'index.html'}"
    page = (tmp_path / "rep2" / "index.html").read_text(encoding="utf-8")
    import html as html_mod

    assert html_mod.escape(last[-2].removeprefix("verdict: ")) in page


def test_diagnose_with_validate_bag(tmp_path, capsys):
    # the document's shape with a second bag, not a cause: 10 s records do
    a = generated_bag(tmp_path / "a", seed=5, duration=10.0)
    b = generated_bag(tmp_path / "b", seed=6, duration=10.0)
    rc, out, err = run_cli(["diagnose", a, "--params", "normal", "--validate", b, "--json"], capsys)
    assert rc == 0, err
    doc = json.loads(out)
    check_document(doc)
    assert "b" in doc["validation"]


@pytest.mark.skipif(not RIG.is_dir(), reason="rig data not available (../shared/datasets/quanser_rig)")
def test_rig_run1_validated_on_run3(tmp_path, capsys):
    bags = {}
    for run in ("run1", "run3"):
        rc = main(
            [
                "import-csv",
                str(RIG / f"{run}_plates.csv"),
                "--map",
                "2=road/height",
                "--map",
                "4=measured/x1",
                "--map",
                "6=measured/x2",
                "--csv",
                str(RIG / f"{run}_actuator.csv"),
                "--map",
                "2=suspension/actuator_force",
                "--out",
                str(tmp_path / run),
            ]
        )
        assert rc == 0
        bags[run] = tmp_path / run
    capsys.readouterr()
    rc, out, err = run_cli(
        ["diagnose", bags["run1"], "--params", "quanser_rig", "--validate", bags["run3"], "--json"], capsys
    )
    assert rc == 0, err
    doc = json.loads(out)
    check_document(doc)
    print(
        json.dumps({k: doc[k] for k in ("baseline", "recalibrated", "cause", "extended")}, indent=1)[:3000]
    )
    for k in ("x1", "x2"):
        base = doc["baseline"]["fit_percent"][k]
        assert doc["recalibrated"]["fit_percent"][k] >= base - 0.5
        assert doc["extended"]["fit_percent"][k] >= doc["recalibrated"]["fit_percent"][k] - 0.5
        # issue 13: at least as good as a black-box linear model of the same inputs and outputs
        assert doc["extended"]["fit_percent"][k] >= doc["reference"]["fit_percent"][k] - 1.0
    assert doc["extended"]["at_bound"] == []  # the plausibility prior keeps every constant inside
    assert doc["unexplained"]["verdict"]  # and it says how much is left
    # what the README says the tool found on the rig: the actuator force enters with the opposite
    # sign, more than 3σ from +1 (and the cause explains most of the structure it is named for, so
    # choose.EXPLAINED_SHARE leaves it named)
    assert doc["cause"] == "input_gain", doc["cause"]
    detail = doc["detail"]
    gain, sd = detail["params"]["actuator_force_gain"], detail["uncertainty"]["actuator_force_gain"]
    assert gain < 0 and (1.0 - gain) > 3 * sd, (gain, sd)


@pytest.mark.skipif(not RIG.is_dir(), reason="rig data not available (../shared/datasets/quanser_rig)")
def test_rig_run3_validated_on_run1_keeps_the_physical_causes(tmp_path):
    """The other direction: the sign and a friction are physical, a lag on top of them needs the
    wheel plate at 0.44 × its mass; that addition is refused and said, the causes before it stand
    (until session 22 the whole answer was ``unexplained``, while the README showed three causes)."""
    from tire_start_ros.analysis.diagnosis import diagnose
    from tire_start_ros.analysis.load import load_bag
    from tire_start_ros.config.params_file import load_model_params

    bags = {}
    for run in ("run1", "run3"):
        assert main(["import-csv", str(RIG / f"{run}_plates.csv"), "--map", "2=road/height", "--map",
                     "4=measured/x1", "--map", "6=measured/x2", "--csv", str(RIG / f"{run}_actuator.csv"),
                     "--map", "2=suspension/actuator_force", "--out", str(tmp_path / run)]) == 0
        bags[run] = load_bag(tmp_path / run)
    d = diagnose(bags["run3"], load_model_params("quanser_rig"), bags["run1"])
    assert d.causes and d.causes[0] == "input_gain", (d.cause, d.causes, d.notes)
    assert d.detail.to_json()["params"]["actuator_force_gain"] < 0
    assert d.extended.at_bound == []
    refused = [n for n in d.notes if "passed the test but needs" in n]
    assert all("not kept" in n and "× nominal" in n for n in refused), refused
    for k in ("x1", "x2"):
        assert d.extended.fit_percent[k] >= d.recalibrated.fit_percent[k] - 0.5


def test_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["diagnose", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--params", "--validate", "--predictions", "--report", "--json", "--namespace"):
        assert opt in out
