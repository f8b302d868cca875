"""The compiled per-sample loop (model/compiled_loop.py behind simulate_record) against a plain-Python
re-implementation of the held-force exact ZOH loop written here from the documented model: every law
kind, every way a force enters the step (wheel / strut, through the tire, at the midpoint), substeps,
coefficient segments, the contact with its split step, sensor delays of either sign."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tire_start_ros.analysis.effects.nonlinear import ProgressiveTireForce, StrutFriction
from tire_start_ros.analysis.effects.strut import AsymmetricDamping, BumpStop
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.compiled_loop import law_of
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulator import simulate_record
from tire_start_ros.model.state_space import discretize
from tire_start_ros.model.terms import STRUT, WHEEL, Coefficients, Contact, OutputDelay, StateForce, Terms
from tire_start_ros.testing import synth

NORMAL = load_model_params("normal")
G = 9.80665


@pytest.fixture(scope="module")
def record() -> np.ndarray:
    """Inputs [F, zr, Fa] of 4 s at 200 Hz, the road 4 × the generator's (so the wheel can lift)."""
    u = synth.generate("none", 0.0, 3, 5.0, 200.0, NORMAL, noise=0.0).data.inputs[:800].copy()
    u[:, 1] *= 4.0
    u[:, 2] = 150.0 * np.sin(np.arange(len(u)) * 0.07)
    return u


# --- the reference: the laws and the loop written again, numpy per step ---------------------------


def reference_law(force: StateForce, p: QuarterCarParams, h: float):
    """The law of each library force from its documented formula (not its compiled form)."""
    if isinstance(force, ProgressiveTireForce):
        qs = (p.m1 + p.m2) * G / p.c1

        def law(x1, v1, x2, v2, zr):
            q = float(np.clip((zr - x1) / qs, -4.0, 4.0))
            return p.c1 * qs * q * q * (force.quadratic + force.cubic * q)
    elif isinstance(force, StrutFriction):
        mu = p.m1 * p.m2 / (p.m1 + p.m2)

        def law(x1, v1, x2, v2, zr):
            limit = mu / h * abs(v1 - v2)
            return float(np.clip(force.friction_force * math.tanh((v1 - v2) / force.smoothing_velocity),
                                 -limit, limit))
    elif isinstance(force, AsymmetricDamping):
        k_c = 2.0 * p.k2 / (1.0 + force.ratio)

        def law(x1, v1, x2, v2, zr):
            return ((k_c if v1 - v2 > 0.0 else force.ratio * k_c) - p.k2) * (v1 - v2)
    elif isinstance(force, BumpStop):

        def law(x1, v1, x2, v2, zr):
            s = x1 - x2
            beyond = s - force.compression if s > force.compression else min(s + force.extension, 0.0)
            return force.ratio * p.c2 * beyond
    else:  # a law in Python only
        law = force.law(p, h)
    return law


def reference(p: QuarterCarParams, dt: float, u: np.ndarray, terms: Terms) -> tuple[np.ndarray, int]:
    """([x1, x2] per sample, number of contact changes) of the held-force loop, then the delay."""
    n = len(u)
    forces = terms.forces
    sub = max([1, *(f.substeps(p, dt) for f in forces)])
    h = dt / sub
    laws = [reference_law(f, p, h) for f in forces]
    segments = (terms.coefficients or Coefficients((0,))).segments(p, n)
    seg_of = np.zeros(n, dtype=int)
    for j, (a, _, _) in enumerate(segments):
        seg_of[a:] = j
    contact_term = terms.contact
    fs = 0.0 if contact_term is None else contact_term.static_load
    K = 8 if contact_term is None else contact_term.fractions
    flight = p.with_tire(1e-9, 0.0)

    def step(q: QuarterCarParams, length: float, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        Phi, Gamma = discretize(q, length)
        return Phi @ z + Gamma @ v

    z = np.zeros(4)
    contact, changes = True, 0
    memory = [0.0] * len(forces)
    out = np.zeros((n, 2))
    hist = []  # per substep: state, held inputs, constants of the step
    for i in range(n):
        q = segments[seg_of[i]][2]
        if i > 0 and seg_of[i] != seg_of[i - 1] and contact:
            q_old = segments[seg_of[i - 1]][2]
            z[1] += (q_old.k1 / q_old.m1 - q.k1 / q.m1) * u[i - 1, 1]
        r = q.k1 / q.m1
        out[i] = z[0], z[2]
        F, zr, Fa = u[i]
        for _ in range(sub):
            g0 = fs + q.c1 * (zr - z[0])
            if contact_term is not None and (g0 > 0.0) != contact:
                contact, changes = not contact, changes + 1
                z[1] += -r * zr if contact else r * zr
                memory = [0.0] * len(forces)
            v1 = z[1] + r * zr if contact else z[1]
            state = (z[0], v1, z[2], z[3], zr)
            fw, fa = F, Fa
            for f, law in zip(forces, laws, strict=True):
                if f.midpoint:
                    continue
                if f.channel != WHEEL:
                    fa += law(*state)
                elif not f.through_tire or contact:
                    fw += law(*state)
            if not contact:
                fw -= fs
            model = q if contact else flight
            if any(f.midpoint for f in forces):
                on_wheel = [f.channel == WHEEL for f in forces]  # memory: 0 but for midpoint laws
                wheel_mem = sum(m for m, w in zip(memory, on_wheel, strict=True) if w)
                strut_mem = sum(m for m, w in zip(memory, on_wheel, strict=True) if not w)
                mid = step(model, h / 2, z, np.array([fw + wheel_mem, zr, fa + strut_mem]))
                mid_v1 = mid[1] + r * zr if contact else mid[1]
                for j, (f, law) in enumerate(zip(forces, laws, strict=True)):
                    if f.midpoint:
                        vanishes = f.through_tire and not contact
                        memory[j] = 0.0 if vanishes else law(mid[0], mid_v1, mid[2], mid[3], zr)
                        if f.channel == WHEEL:
                            fw += memory[j]
                        else:
                            fa += memory[j]
            v = np.array([fw, zr, fa])
            hist.append((z.copy(), v, model))
            trial = step(model, h, z, v)
            g1 = fs + q.c1 * (zr - trial[0])
            if contact_term is None or (g1 > 0.0) == contact:
                z = trial
                continue
            k = min(max(round(g0 / (g0 - g1) * K), 1), K - 1)
            z = step(model, h * k / K, z, v)
            contact, changes = not contact, changes + 1
            memory = [0.0] * len(forces)
            z[1] += -r * zr if contact else r * zr
            v = np.array([fw + fs if contact else fw - fs, zr, fa])
            z = step(q if contact else flight, h * (K - k) / K, z, v)
    common, other = terms.delays  # the reference reads one delay for both outputs
    assert common == other
    return _reference_delay(out, hist, h, sub, common), changes


def _reference_delay(out: np.ndarray, hist: list, h: float, sub: int, delay: float) -> np.ndarray:
    """x(t_n − delay) from the substeps' states and held inputs, each step with its own constants:
    a lag reads between substeps j and j + 1 before t_n, a lead after it (held at the last state
    the record defines beyond its end)."""
    if delay == 0.0:
        return out
    m = math.floor(abs(delay) / h)
    f = abs(delay) - m * h
    last = len(hist) - 1
    y = np.zeros_like(out)
    whole = f <= 1e-12 * h  # a whole number of steps: the states themselves (a split step's too)
    for i in range(len(out)):
        if whole:
            j = i * sub - m if delay > 0.0 else min(i * sub + m, last)
            y[i] = hist[j][0][[0, 2]] if j >= 0 else 0.0
            continue
        if delay > 0.0:
            j = i * sub - m - 1  # x(t_j + h − f)
            if j >= 0:
                z, v, model = hist[j]
                Phi, Gamma = discretize(model, h - f)
                y[i] = (Phi @ z + Gamma @ v)[[0, 2]]
        else:
            z, v, model = hist[min(i * sub + m, last)]  # x(t_j + f)
            Phi, Gamma = discretize(model, f)
            y[i] = (Phi @ z + Gamma @ v)[[0, 2]]
    return y


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _with_flags(force: StateForce, channel: int, through_tire: bool, midpoint: bool) -> StateForce:
    force.channel, force.through_tire, force.midpoint = channel, through_tire, midpoint
    return force


FORCES = {
    "progressive_tire": lambda: ProgressiveTireForce(0.6, 0.3),
    "strut_friction": lambda: StrutFriction(300.0, 1e-3, 2),
    "strut_friction_coulomb": lambda: StrutFriction(150.0, 1e-4, 1),
    "damper_asymmetry": lambda: AsymmetricDamping(3.0),
    "bump_stop": lambda: BumpStop(0.004, 0.006, 20.0),
}


@pytest.mark.parametrize("name", list(FORCES))
def test_each_law_kind_alone_equals_the_reference(record, name):
    terms = Terms(forces=(FORCES[name](),))
    expected, _ = reference(NORMAL, 0.005, record, terms)
    y = simulate_record(NORMAL, 0.005, record, terms)
    linear = simulate_record(NORMAL, 0.005, record)
    assert _rel(y, expected) < 1e-10
    assert _rel(y, linear) > 1e-4, "the force must change the motion, else the test shows nothing"


@pytest.mark.parametrize(("channel", "through_tire", "midpoint"), [
    (WHEEL, False, False), (WHEEL, True, False), (WHEEL, False, True), (WHEEL, True, True),
    (STRUT, True, False), (STRUT, True, True), (STRUT, False, True),
])
def test_every_way_a_force_enters_the_step_under_a_contact(record, channel, through_tire, midpoint):
    """Held or at the midpoint, on the wheel or in the strut, vanishing in flight or not; with a
    second force of the other kind and a wheel that lifts off (the split steps)."""
    p = NORMAL
    forces = (_with_flags(StrutFriction(200.0, 1e-3, 2), channel, through_tire, midpoint),
              _with_flags(BumpStop(0.003, 0.003, 10.0), channel, through_tire, midpoint),
              ProgressiveTireForce(0.4, 0.0))
    terms = Terms(forces=forces, contact=Contact(0.3 * (p.m1 + p.m2) * G, 5))
    expected, changes = reference(p, 0.005, record, terms)
    assert changes > 10, "the wheel must lift off and land several times"
    assert _rel(simulate_record(p, 0.005, record, terms), expected) < 1e-10


@pytest.mark.parametrize("delay", [0.0123, -0.0171, 0.01, -0.015, 0.0])
def test_segments_contact_and_delays_of_either_sign(record, delay):
    """Coefficient segments (c1, k1 per segment), the contact, all four law kinds at once, and the
    sensor delay (fractional and whole steps, lag and lead) read from each step's own constants."""
    n = len(record)
    rng = np.random.default_rng(5)
    coefficients = Coefficients((0, 130, 410, 415, 600), rng.uniform(0.7, 1.4, n), rng.uniform(0.5, 1.8, n))
    forces = tuple(make() for make in FORCES.values())
    terms = Terms(coefficients, forces=forces, contact=Contact(2000.0, 8), outputs=(OutputDelay(delay),))
    expected, changes = reference(NORMAL, 0.005, record, terms)
    assert changes > 10
    assert _rel(simulate_record(NORMAL, 0.005, record, terms), expected) < 1e-10


def test_contact_alone_at_one_khz(record):
    """The contact without a force (no substeps), the fast rate the node runs at."""
    u = np.repeat(record[:300], 5, axis=0)
    terms = Terms(contact=Contact(1500.0, 8), outputs=(OutputDelay(-0.0042),))
    expected, changes = reference(NORMAL, 0.001, u, terms)
    assert changes > 4
    assert _rel(simulate_record(NORMAL, 0.001, u, terms), expected) < 1e-10


class PythonSpring(StateForce):
    """A law with no compiled form: a strut spring c·(x1 − x2) at the midpoint, in Python only."""

    channel = STRUT
    midpoint = True

    def law(self, params, h):
        c = 0.5 * params.c2
        return lambda x1, v1, x2, v2, zr: c * (x1 - x2)


def test_a_law_in_python_only_runs_the_same_loop(record):
    """The plain-Python run of the loop (with a compiled-law force beside it) equals the reference."""
    terms = Terms(Coefficients((0, 300), np.full(len(record), 1.2)),
                  forces=(PythonSpring(), StrutFriction(200.0, 1e-3, 2)), contact=Contact(2000.0),
                  outputs=(OutputDelay(0.007),))
    expected, changes = reference(NORMAL, 0.005, record, terms)
    assert changes > 4
    assert _rel(simulate_record(NORMAL, 0.005, record, terms), expected) < 1e-10


@pytest.mark.parametrize("name", list(FORCES))
def test_each_compiled_formula_is_the_documented_law(name):
    force, h = FORCES[name](), 0.0025
    law, expected = law_of(force.compiled(NORMAL, h)), reference_law(force, NORMAL, h)
    rng = np.random.default_rng(1)
    for state in rng.normal(0.0, [0.01, 0.3, 0.01, 0.3, 0.01], (200, 5)):
        assert law(*state) == pytest.approx(expected(*state), rel=1e-12, abs=1e-9)


def test_library_forces_run_compiled(record, monkeypatch):
    """The library's laws all have a compiled form: the plain-Python run of the loop is not used."""
    from tire_start_ros.model import compiled_loop

    def refuse(laws):
        raise AssertionError("the plain-Python loop ran for compiled laws")

    monkeypatch.setattr(compiled_loop, "python_loop", refuse)
    forces = tuple(make() for make in FORCES.values())
    y = simulate_record(NORMAL, 0.005, record, Terms(forces=forces, contact=Contact(2000.0)))
    assert np.all(np.isfinite(y)) and compiled_loop.run.signatures
