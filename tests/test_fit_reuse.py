"""What the fit reuses to go faster gives exactly the numbers it would compute afresh (issue 15).

Three shortcuts of the diagnosis's fit: the modal forms of many constants decomposed in one batched
LAPACK call (``state_space.prefetch_continuous``), an effect's terms reused while only the six
constants move (``Effect.terms_use_params`` False), and a simulation reused while only an output
offset moves (``fit.Problem``). Each is checked here bit for bit against the plain computation.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tire_start_ros.analysis.diagnosis import fit
from tire_start_ros.analysis.effects.registry import EFFECTS
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model import state_space
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.testing import synth


def _same(a: object, b: object) -> bool:
    """Equal to the last bit: arrays, dataclasses, plain objects (a force law), tuples, numbers."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and np.array_equal(a, b)
    if type(a) is not type(b):
        return False
    if dataclasses.is_dataclass(a):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if hasattr(a, "__dict__"):
        return _same(sorted(vars(a).items()), sorted(vars(b).items()))
    return a == b or (a != a and b != b)  # NaN equals NaN here


def _random_constants(n: int, seed: int) -> list[QuarterCarParams]:
    """Constants around the normal car, factors up to ~e^±4, some with no tire damping (real poles)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        f = np.exp(rng.normal(0.0, 1.5, 6))
        out.append(QuarterCarParams(40 * f[0], 400 * f[1], 2e5 * f[2], 2e4 * f[3],
                                    0.0 if i % 7 == 0 else 10 * f[4], 1500 * f[5]))
    return out


def test_batched_modal_forms_equal_the_single_ones_bit_for_bit():
    constants = _random_constants(400, 3)
    single = []
    for q in constants:
        A, B, _ = state_space.state_matrices(q)
        single.append(state_space.modal_form(A, B))
    state_space._modal_cache.clear()
    state_space.prefetch_continuous(constants)
    kinds = set()
    for q, form in zip(constants, single, strict=True):
        hit = state_space._modal_cache[state_space.params_key(q)]
        assert _same(hit[2], form), q
        if form is not None:
            kinds.add(form[1].dtype.kind)
    assert kinds == {"c", "f"}, "both complex and all-real eigenvalues were among the cases"


@pytest.fixture(scope="module")
def record():
    p = load_model_params("normal")
    return p, synth.generate("none", 0.0, seed=5, duration=5.0, rate=100.0, params=p).data


@pytest.mark.parametrize("effect", [e for e in EFFECTS if not e.terms_use_params], ids=lambda e: e.id)
def test_an_effect_that_says_its_terms_ignore_the_constants_does(effect, record):
    p, data = record
    if effect.unavailable(data):
        pytest.skip(effect.unavailable(data))
    ctx = effect.prepare(data, p)
    theta = effect.starts(ctx, data)[-1]
    other = QuarterCarParams(p.m1 * 1.3, p.m2 * 0.8, p.c1 * 1.7, p.c2 * 0.6, p.k1 * 2.0 + 1.0, p.k2 * 0.5)
    assert _same(effect.terms(p, data, theta, ctx), effect.terms(other, data, theta, ctx))


@pytest.mark.parametrize("effect_id", ["tire_warmup", "flat_spot", "damper_friction", "input_gain"])
def test_a_jacobian_with_reuse_equals_one_computed_afresh(effect_id, record):
    """Every column of a finite-difference Jacobian (constants, offsets, the effect's parameters) the
    same with the reuse as from a new Problem at each point (nothing reused)."""
    p, data = record
    effect = next(e for e in EFFECTS if e.id == effect_id)
    outputs = ["x1", "x2"]

    def model(prob: fit.Problem) -> fit.Model:
        ctx = effect.prepare(data, p)
        theta = effect.starts(ctx, data)[-1]
        x = np.concatenate([np.full(6, 0.05), [0.01, -0.02], prob.effect_internal(effect, data, theta)])
        return fit.Model(effect.id, effect, x, len(x), ctx)

    reused = fit.Problem(p, data, outputs)
    m = model(reused)
    x0 = m.x.copy()
    for j in [-1, *range(len(x0))]:  # the base point, then each column in the Jacobian's order
        x = x0.copy()
        if j >= 0:
            x[j] += 1e-4 * max(1.0, abs(x[j]))
        fresh = fit.Problem(p, data, outputs)
        assert np.array_equal(reused.residual(m, x), fresh.residual(model(fresh), x)), j


def test_a_diagnosis_fits_each_effect_once_per_input_hold(monkeypatch):
    """The hold comparison and the candidates both need the sensor delay on the same
    recalibration: it is fitted once per preparation (run._Front.fit_candidate), and named; its
    form with a delay of each output's own (a variant) once too."""
    from tire_start_ros.analysis.diagnosis import diagnose

    p = load_model_params("normal")
    data = synth.generate("sensor_delay", 1.2, seed=11, duration=8.0, rate=100.0, params=p).data
    calls: list[tuple[int, str]] = []
    plain = fit.fit_candidate

    def counted(prob, eff, recal, nominal=None):
        calls.append((id(prob), f"{eff.id}/{eff.variant}" if eff.variant else eff.id))
        return plain(prob, eff, recal, nominal)

    monkeypatch.setattr(fit, "fit_candidate", counted)
    d = diagnose(data, p)
    assert d.cause == "sensor_delay"
    assert sum(1 for _, e in calls if e == "sensor_delay") >= 2  # held and linear holds
    assert len(calls) == len(set(calls)), [c for c in calls if calls.count(c) > 1]
    assert any(e == "sensor_delay/per_output" for _, e in calls)
