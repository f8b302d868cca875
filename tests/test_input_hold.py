"""Inputs sampled at points: the first-order hold in the model core and its choice by the diagnosis.

Found from outside (session 7) and measured again in session 11: clean data of a quarter car whose
inputs are smooth signals sampled at points (scipy's lsim, inputs linear between samples) was named
``sensor_delay`` of −dt/2 (−2.6 ms at 200 Hz, −0.50 ms at 1 kHz), because the model held each
sample over its step. The truth here is scipy.signal.lsim, not this package's simulator.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace

import numpy as np
import pytest
from scipy import signal
from scipy.linalg import expm
from test_outside_bags import _types, write_rosbags

from tire_start_ros.analysis.diagnosis import choose, diagnose
from tire_start_ros.analysis.diagnosis.prepare import decimate
from tire_start_ros.analysis.diagnosis.result import InputHold
from tire_start_ros.analysis.diagnosis.run import _hold_note
from tire_start_ros.analysis.effects.nonlinear import StrutFriction
from tire_start_ros.analysis.stats import fit_percent
from tire_start_ros.bags.topics import FLOAT64, TEMPERATURE, WRENCH
from tire_start_ros.cli.main import main as cli_main
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.simulator import FIRST_ORDER, MIDPOINT, ZERO_ORDER, linear_outputs, simulate_record
from tire_start_ros.model.state_space import discretize, discretize_first_order, state_matrices
from tire_start_ros.model.terms import OutputDelay, Terms
from tire_start_ros.testing import synth

NORMAL = load_model_params("normal")
FINE = 20  # lsim's grid per sample for a lag that is not a whole number of samples


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.std(b, axis=0)))


def _lsim(u: np.ndarray, t: np.ndarray, interp: bool) -> np.ndarray:
    A, B, C = state_matrices(NORMAL)
    return signal.lsim((A, B, C, np.zeros((2, 3))), u, t, interp=interp)[1]


def point_sampled(seed: int, rate: float, duration: float, lag_fine: int = 0, ar: float = 0.0,
                  noise: float = 0.01) -> synth.Synthetic:
    """The generator's inputs taken as point samples of signals linear between them, the outputs
    from lsim on a grid FINE times finer, lagging by lag_fine fine steps; noise of ``noise`` × the
    outputs' RMS, white or (``ar`` > 0) first-order autoregressive: coloured."""
    syn = synth.generate("none", 0.0, seed, duration, rate, NORMAL)
    d = syn.data
    t = d.t - d.t[0]
    tf = np.arange((len(t) - 1) * FINE + 1) * (d.dt / FINE)
    y = _lsim(np.column_stack([np.interp(tf, t, d.inputs[:, k]) for k in range(3)]), tf, True)
    idx = np.arange(len(t)) * FINE - lag_fine
    ok = np.flatnonzero((idx >= 0) & (idx < len(y)))
    y = y[idx[ok]]
    w = np.random.default_rng(seed + 100).standard_normal(y.shape)
    if ar:
        w = signal.lfilter([1.0], [1.0, -ar], w, axis=0)
        w /= np.std(w, axis=0)
    y = y + w * noise * np.sqrt(np.mean(y**2, axis=0))
    data = d.slice(int(ok[0]), int(ok[-1]) + 1)
    return replace(syn, data=replace(data, x1=y[:, 0], x2=y[:, 1]))


@pytest.fixture(scope="module")
def record() -> tuple[np.ndarray, np.ndarray, float]:
    d = synth.generate("none", 0.0, 1, 20.0, 200.0, NORMAL).data
    return d.inputs, d.t - d.t[0], d.dt


def test_the_first_order_hold_is_lsims_linear_interpolation(record):
    u, t, dt = record
    assert _rel(linear_outputs(NORMAL, dt, u, FIRST_ORDER), _lsim(u, t, True)) < 1e-9
    assert _rel(linear_outputs(NORMAL, dt, u, ZERO_ORDER), _lsim(u, t, False)) < 1e-9  # as before
    assert _rel(linear_outputs(NORMAL, dt, u, ZERO_ORDER), _lsim(u, t, True)) > 0.1  # the two differ
    Phi, Gamma0, Gamma1 = discretize_first_order(NORMAL, dt)
    Phi_z, Gamma = discretize(NORMAL, dt)
    np.testing.assert_allclose(Phi, Phi_z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Gamma0 + Gamma1, Gamma, rtol=1e-10, atol=1e-16)
    # against Van Loan's block exponential, written here: Gamma1 = ∫₀^dt e^{A(dt−s)} B s/dt ds
    A, B, _ = state_matrices(NORMAL)
    M = np.zeros((10, 10))
    M[:4, :4], M[:4, 4:7], M[4:7, 7:] = A * dt, B * dt, np.eye(3)
    E = expm(M)
    np.testing.assert_allclose(Gamma1, E[:4, 7:], rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(Gamma0, E[:4, 4:7] - E[:4, 7:], rtol=1e-8, atol=1e-14)
    with pytest.raises(ValueError, match="hold must be"):
        linear_outputs(NORMAL, dt, u, "cubic")


def test_a_delay_and_the_per_sample_loop_under_the_first_order_hold(record):
    u, t, dt = record
    tf = np.arange((len(t) - 1) * FINE + 1) * (dt / FINE)
    fine = _lsim(np.column_stack([np.interp(tf, t, u[:, k]) for k in range(3)]), tf, True)
    lag = 49  # 2.45 samples
    lagged = np.where((np.arange(len(t)) * FINE - lag >= 0)[:, None],
                      fine[np.clip(np.arange(len(t)) * FINE - lag, 0, None)], 0.0)
    delayed = simulate_record(NORMAL, dt, u, Terms(outputs=(OutputDelay(lag * dt / FINE),)), FIRST_ORDER)
    assert _rel(delayed, lagged) < 1e-9
    led = fine[np.clip(np.arange(len(t)) * FINE + lag, 0, len(fine) - 1)]
    advanced = simulate_record(NORMAL, dt, u, Terms(outputs=(OutputDelay(-lag * dt / FINE),)), FIRST_ORDER)
    assert _rel(advanced[:-5], led[:-5]) < 1e-9
    # the loop (a vanishing friction sends the record through it) takes substeps of the linear input
    loop = simulate_record(NORMAL, dt, u, Terms(forces=(StrutFriction(1e-6, 0.01),)), FIRST_ORDER)
    assert _rel(loop, fine[:: FINE]) < 0.01  # 0.44 % at 200 Hz, against 36 % held
    held_loop = simulate_record(NORMAL, dt, u, Terms(forces=(StrutFriction(1e-6, 0.01),)))
    assert _rel(held_loop, _lsim(u, t, False)) < 1e-6  # the held loop as before


def test_clean_point_sampled_data_in_a_rosbags_bag_is_none_and_says_so(tmp_path, capsys):
    """Written as an outside logger would: rosbags' writer, header stamps from float seconds, the
    measurements (Float64, no header) at jittered log times; through `tire-start diagnose --json`."""
    header, stamp_t, float64, vector3, wrench, wrench_stamped, temperature = _types()
    d = point_sampled(3, 200.0, 20.0).data
    rng = np.random.default_rng(9)
    events = []
    for k in range(d.n):
        ns = int((1_700_000_000.123 + k / 200.0) * 1e9)  # a float-second clock's rounding
        stamp = stamp_t(ns // 10**9, ns % 10**9)
        log = ns + int(rng.integers(100_000, 900_000))
        force = wrench(vector3(0.0, 0.0, float(d.force[k])), vector3(0.0, 0.0, 0.0))
        events += [("/wheel/force", log, WRENCH, wrench_stamped(header(stamp, "wheel"), force)),
                   ("/road/height", log + 1000, FLOAT64, float64(float(d.road_height[k]))),
                   ("/measured/x1", log + 2000, FLOAT64, float64(float(d.x1[k]))),
                   ("/measured/x2", log + 2000, FLOAT64, float64(float(d.x2[k])))]
        if k % 20 == 0:
            events.append(("/vehicle/speed", log + 3000, FLOAT64, float64(float(d.speed[k]))))
        if k % 200 == 0:
            events.append(("/ambient/temperature", log + 3000, TEMPERATURE,
                           temperature(header(stamp, "wheel"), float(d.ambient_c[k]), 0.0)))
    bag = write_rosbags(tmp_path / "logger", events)
    capsys.readouterr()
    assert cli_main(["diagnose", str(bag), "--params", "normal", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["cause"] == "none", (doc["cause"], doc["detail"])  # held: sensor_delay of -2.6 ms
    assert doc["input_hold"]["hold"] == FIRST_ORDER and doc["input_hold"]["delta_criterion_with_causes"] < -10
    assert any("linear between their samples" in n for n in doc["notes"])


def test_coloured_noise_on_point_sampled_inputs_is_not_a_delay_of_minus_half_a_sample():
    """Clean point-sampled data at 400 Hz under 2 % low-pass (AR(1), 0.95) sensor noise: the noise
    hides most of the holds' difference, and held, a sensor delay of −dt/2 was named (an outside
    simulator's record, session 14: −1.27 ms at 400 Hz, the linear hold 7.5 lower, not 10). A held
    model that needs minus half a sample of delay is the midpoint hold with a parameter more, so
    that is tried against the linear one, and the lower criterion decides (these inputs are linear
    between their samples: the linear hold is the truth)."""
    d = diagnose(point_sampled(14, 400.0, 10.0, ar=0.95, noise=0.02).data, NORMAL)  # 10 s: was -1.26 ms
    assert "sensor_delay" not in d.causes, (d.causes, d.detail)
    assert d.input_hold.hold == FIRST_ORDER, d.input_hold
    assert any("minus half a sample: how inputs sampled at points look held" in n for n in d.notes), d.notes


def smooth_inputs(rng: np.random.Generator, duration: float, road: bool = True):
    """Splines of a band-limited wheel force (0.2-20 Hz, 600 N RMS) and road (0.3-3 Hz, 8 mm, and
    3-15 Hz, 2 mm; zero with ``road`` False) through 1 kHz knots, ramped in over 2 s."""
    from scipy.interpolate import CubicSpline

    n = int(duration * 1000) + 1
    tk = np.arange(n) / 1000.0
    ramp = np.clip(tk / 2.0, 0, 1) ** 2

    def band(lo: float, hi: float, rms: float) -> np.ndarray:
        sos = signal.butter(4, [lo, hi], btype="band", fs=1000.0, output="sos")
        y = signal.sosfiltfilt(sos, rng.standard_normal(n + 4000))[2000:-2000]
        return y * rms / np.std(y) * ramp

    force = CubicSpline(tk, band(0.2, 20.0, 600.0))
    height = band(0.3, 3.0, 0.008) + band(3.0, 15.0, 0.002)
    return force, CubicSpline(tk, height if road else 0.0 * height)


def lsim_points(truth, force, road, m: int, rate: float, fine: int = 16, force_gain: float = 1.0,
                actuator=None):
    """x1, x2 (m, 2) of ``truth`` under the splines, by lsim on a grid ``fine`` times finer."""
    tf = np.arange((m - 1) * fine + 1) / (rate * fine)
    A, B, C = state_matrices(truth)
    act = np.zeros_like(tf) if actuator is None else actuator(tf)
    u = np.column_stack([force_gain * force(tf), road(tf), act])
    return signal.lsim((A, B, C, np.zeros((2, 3))), u, tf, interp=True)[1][::fine]


def smooth_actuator(rng: np.random.Generator, duration: float):
    """A spline of a band-limited actuator force (0.5-8 Hz, 300 N RMS) through 1 kHz knots."""
    from scipy.interpolate import CubicSpline

    n = int(duration * 1000) + 1
    sos = signal.butter(4, [0.5, 8.0], btype="band", fs=1000.0, output="sos")
    y = signal.sosfiltfilt(sos, rng.standard_normal(n + 4000))[2000:-2000]
    ramp = np.clip(np.arange(n) / 2000.0, 0, 1) ** 2
    return CubicSpline(np.arange(n) / 1000.0, y * 300.0 / np.std(y) * ramp)


def smooth_record(seed: int, duration: float, truth, rate: float = 500.0, fine: int = 16, ar: float = 0.0,
                  force_gain: float = 1.0, road: bool = True, actuator: bool = False):
    """An outside simulator's kind of record (session 22): :func:`smooth_inputs` sampled at
    ``rate``, x1 and x2 of ``truth`` (:func:`lsim_points`) under the force times ``force_gain``
    (the record holds the force itself) and, with ``actuator``, an actuator force
    (:func:`smooth_actuator`, recorded as it acts); noise of 1 % of RMS, white, or of 2 % and
    first-order autoregressive (``ar`` > 0: coloured)."""
    from tire_start_ros.analysis.dataset import Dataset

    rng = np.random.default_rng(seed)
    force, road_height = smooth_inputs(rng, duration, road)
    act = smooth_actuator(rng, duration) if actuator else None
    m = int(duration * rate)
    t = np.arange(m) / rate
    y = lsim_points(truth, force, road_height, m, rate, fine, force_gain, act)
    w = rng.standard_normal(y.shape)
    if ar:
        w = signal.lfilter([1.0], [1.0, -ar], w, axis=0)
        w /= np.std(w, axis=0)
    y = y + w * (0.02 if ar else 0.01) * np.sqrt(np.mean(y**2, axis=0))
    return Dataset(t, force(t), road_height(t), np.zeros(m) if act is None else act(t), y[:, 0], y[:, 1])


def test_a_heavier_body_under_smooth_point_sampled_inputs_is_a_mismatch_not_a_delay():
    """Found from outside (session 22): held, the model needed minus half a sample of delay; the
    linear hold was 11.3 lower on the validation record, but its raw error on the fit data was a
    little higher, as it always is against a held model with that one parameter more, so the
    answer stayed ``sensor_delay`` of -0.99 ms (clean, +35 % body mass and a 0.7 force gain of an
    outside RK4 simulator alike). Now that half sample is the midpoint hold, no parameter: the
    cause is the body alone, under the midpoint or the linear hold, whichever fits (smooth splines
    sampled at points: the two within a point of the criterion here)."""
    truth = replace(NORMAL, body_mass=NORMAL.body_mass * 1.35)
    d = diagnose(smooth_record(3, 20.0, truth), NORMAL, smooth_record(4, 12.0, truth))
    assert d.cause == "parameter_mismatch" and "sensor_delay" not in d.causes, (d.cause, d.causes)
    assert d.input_hold.hold in (MIDPOINT, FIRST_ORDER), d.input_hold
    assert d.input_hold.delta_criterion_first_order < 0  # -9.0 here, 20 s and 12 s of data
    delay_note = re.compile(r"a sensor delay of -(0\.9|1\.0)\d ms, minus half a sample")
    assert any(delay_note.search(n) for n in d.notes), d.notes
    moved = d.detail.to_json()["moved"]
    assert "body_mass" in moved, moved
    assert d.recalibrated.params.body_mass == pytest.approx(truth.body_mass, rel=0.03)


OUTSIDE_SESSION_22 = """Found from outside (session 22): an RK4 simulator's smooth inputs at 500 Hz
under 2 % AR(1) noise of 0.98 (no effect), and a force gain of 0.7 with no road, were named
``sensor_delay`` -0.95 and -0.98 ms: held, the model needed minus half a sample, and neither the
linear hold nor BIC's penalty moved it. The midpoint hold is that model with no parameter for it."""


def test_outside_coloured_noise_on_smooth_inputs_is_none():
    coloured = diagnose(smooth_record(5, 15.0, NORMAL, ar=0.98), NORMAL,
                        smooth_record(6, 10.0, NORMAL, ar=0.98))
    assert coloured.cause == "none", (coloured.cause, coloured.causes, coloured.detail)
    assert coloured.input_hold.hold in (MIDPOINT, FIRST_ORDER), coloured.input_hold


test_outside_coloured_noise_on_smooth_inputs_is_none.__doc__ = OUTSIDE_SESSION_22


def test_outside_force_gain_alone_is_the_constants_scaled_not_a_delay():
    """With a force the only input, its gain of 0.7 is the same model as every constant scaled by
    1/0.7: the recalibration finds that (which of the two it is, the data cannot say)."""
    gain = diagnose(smooth_record(7, 15.0, NORMAL, force_gain=0.7, road=False), NORMAL,
                    smooth_record(8, 10.0, NORMAL, force_gain=0.7, road=False))
    assert "sensor_delay" not in gain.causes and gain.cause != "sensor_delay", (gain.cause, gain.causes)
    assert gain.input_hold.hold in (MIDPOINT, FIRST_ORDER), gain.input_hold
    scale = gain.extended.constants.body_mass / NORMAL.body_mass
    assert scale == pytest.approx(1 / 0.7, rel=0.03) or gain.causes == ["input_gain"], (scale, gain.causes)
    scale_note = re.compile(r"that is what a gain of ([\d.]+) on force")
    said = [float(m.group(1)) for n in gain.notes if (m := scale_note.search(n))]
    assert gain.causes or said and said[0] == pytest.approx(0.7, abs=0.005), gain.notes


def test_the_midpoint_hold_has_half_the_linear_holds_error_on_smooth_inputs():
    """Point samples of a smooth force and road (outside-simulator style) at 500 Hz, against lsim
    on a grid 16 times finer: held over the half steps around each sample, the error is about half
    that of linear interpolation between samples (the midpoint rule against the trapezoid), and
    both far below held over each step. Decimated by 2, MIDPOINT data stay MIDPOINT (centred block
    means) and fit as well as the undecimated samples."""
    from tire_start_ros.analysis.dataset import Dataset

    rate, m = 500.0, 6000
    force, road = smooth_inputs(np.random.default_rng(2), m / rate)
    t = np.arange(m) / rate
    exact = lsim_points(NORMAL, force, road, m, rate)
    u = np.column_stack([force(t), road(t), np.zeros(m)])
    errors = {hold: float(np.sqrt(np.mean((simulate_record(NORMAL, 1 / rate, u, hold=hold) - exact) ** 2)))
              for hold in (ZERO_ORDER, FIRST_ORDER, MIDPOINT)}
    assert errors[MIDPOINT] < 0.7 * errors[FIRST_ORDER] < 0.1 * errors[ZERO_ORDER], errors
    d = Dataset(t, u[:, 0], u[:, 1], u[:, 2], exact[:, 0], exact[:, 1], hold=MIDPOINT)
    coarse = decimate(d, 2)
    assert coarse.hold == MIDPOINT and coarse.n == m // 2
    j = 3  # the coarse sample's cell: its own sample whole, half of each neighbour
    assert coarse.force[j] == pytest.approx((0.5 * u[5, 0] + u[6, 0] + 0.5 * u[7, 0]) / 2.0, rel=1e-12)
    y = simulate_record(NORMAL, coarse.dt, coarse.inputs, hold=MIDPOINT)
    assert fit_percent(coarse.x2, y[:, 1]) > fit_percent(coarse.x2, simulate_record(
        NORMAL, coarse.dt, coarse.inputs, hold=ZERO_ORDER)[:, 1]) > 90.0
    assert fit_percent(coarse.x2, y[:, 1]) > 99.5


def test_a_lag_of_point_sampled_data_is_measured_whole():
    """A true lag of 2.5 ms at 200 Hz is half a sample: held, it cancels the hold's own half sample
    (was `unexplained`, then a delay of 0 with the hold chosen before the delay)."""
    d = diagnose(point_sampled(1, 200.0, 20.0, lag_fine=10).data, NORMAL)
    assert d.causes == ["sensor_delay"], d.cause
    assert d.input_hold.hold == FIRST_ORDER
    assert d.detail.params["delay"] == pytest.approx(2.5e-3, abs=0.05e-3)


def test_decimated_linear_inputs_keep_what_the_coarse_samples_alone_lose():
    """Decimated by 2, inputs linear between 2 kHz samples are their exact block means, held: the
    nominal model fits x1 as on the undecimated data. Taking every other sample as the coarse
    line (until session 20) dropped the rough road's samples between them: 98.55 % against 99.00 %,
    no better than held inputs."""
    d = point_sampled(1, 2000.0, 12.0).data
    full = linear_outputs(NORMAL, d.dt, d.inputs, FIRST_ORDER)
    coarse = decimate(replace(d, hold=FIRST_ORDER), 2)
    assert coarse.hold == ZERO_ORDER and coarse.n == d.n // 2
    k = np.arange(3)  # the trapezoid rule over each block of two steps
    trapezoid = (0.5 * d.force[2 * k] + d.force[2 * k + 1] + 0.5 * d.force[2 * k + 2]) / 2.0
    np.testing.assert_allclose(coarse.force[:3], trapezoid, rtol=1e-12)
    y = linear_outputs(NORMAL, coarse.dt, coarse.inputs, coarse.hold)
    lost = fit_percent(d.x1, full[:, 0]) - fit_percent(coarse.x1, y[:, 0])
    assert lost < 0.05, lost


def test_clean_point_sampled_data_at_2_khz_is_none():
    """Clean lsim data at 2 kHz (decimated by 2 for the fit), 12 s: `none` with the inputs linear.
    Two faults made it a recalibration: the decimation (previous test; the holds then looked
    ~2000 apart, held better) and, with that fixed, held recalibrations only 1.9 above the linear
    ones, named `parameter_mismatch`, where the linear hold was not tried because no delay was
    named (an outside simulator's clean 2 kHz records, session 19: body mass, spring and damper
    -12 %)."""
    d = diagnose(point_sampled(6, 2000.0, 12.0).data, NORMAL)
    assert d.cause == "none", (d.cause, d.detail)
    assert d.input_hold.hold == FIRST_ORDER, d.input_hold
    assert d.input_hold.delta_criterion_with_causes < -choose.SIGNIFICANCE


def rk4_liftoff(d, static_load: float, sub: int = 8) -> np.ndarray:
    """[x1, x2] of the quarter car in physical states [x1, v1, x2, v2] by classical RK4 with the
    inputs linear between samples and a tire that cannot pull (contact while static_load +
    c1 (zr − x1) > 0, else the dynamic tire force −static_load): written here, not the package's."""
    p = NORMAL
    u, dt = d.inputs, d.dt
    h = dt / sub

    def f(x, F, zr, dzr, Fa):
        x1, v1, x2, v2 = x
        tire = -p.c1 * (x1 - zr) - p.k1 * (v1 - dzr) if static_load + p.c1 * (zr - x1) > 0.0 else -static_load
        strut = p.c2 * (x1 - x2) + p.k2 * (v1 - v2)
        return np.array([v1, (F + tire - strut - Fa) / p.m1, v2, (strut + Fa) / p.m2])

    x, out = np.zeros(4), np.empty((d.n, 2))
    for n in range(d.n):
        out[n] = x[0], x[2]
        if n + 1 == d.n:
            break
        u0, du = u[n], (u[n + 1] - u[n]) / dt
        for s in range(sub):
            ua, ub, uc = (u0 + du * dt * (s + a) / sub for a in (0.0, 0.5, 1.0))
            k1 = f(x, ua[0], ua[1], du[1], ua[2])
            k2 = f(x + 0.5 * h * k1, ub[0], ub[1], du[1], ub[2])
            k3 = f(x + 0.5 * h * k2, ub[0], ub[1], du[1], ub[2])
            k4 = f(x + h * k3, uc[0], uc[1], du[1], uc[2])
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return out


def test_a_lift_off_from_another_simulator_with_point_sampled_inputs():
    """The tire lifting off (static load 2100 N) in an RK4 simulation of its own, 12 s at 200 Hz:
    named alone, with the inputs linear between samples and its load within 2 %. With the inputs
    only held (session 10's code), four such RK4 records (a lift-off and a strut friction, 200 and
    500 Hz, 60 s) all had `sensor_delay` among their causes. This record's recalibrations are only
    4.1 apart under the two holds (the lift-off the recalibration lacks hides their difference), so
    until session 14 the linear hold was not tried and it was named `sensor_delay` (−2.5 ms) and
    `tire_liftoff`; a named delay now tries it too (README, method item 7)."""
    d = synth.generate("tire_liftoff", 1.0, 7, 12.0, 200.0, NORMAL).data  # for its inputs only
    load = 2100.0
    y = rk4_liftoff(d, load)
    y = y + np.random.default_rng(105).standard_normal(y.shape) * 0.01 * np.sqrt(np.mean(y**2, axis=0))
    diag = diagnose(replace(d, x1=y[:, 0], x2=y[:, 1]), NORMAL)
    assert diag.causes == ["tire_liftoff"], diag.causes
    hold = diag.input_hold
    assert hold.hold == FIRST_ORDER and -10 < hold.delta_criterion_first_order < 0  # the new trigger
    assert hold.delta_criterion_with_causes < -10
    assert any("4.1 lower for the recalibrated model" in n for n in diag.notes), diag.notes
    assert diag.detail.params["static_load"] == pytest.approx(load, rel=0.02)


def test_the_generators_held_inputs_stay_held():
    syn = synth.generate("sensor_delay", 1.0, 7, 20.0, 200.0, NORMAL)
    d = diagnose(syn.data, NORMAL)
    assert d.input_hold.hold == ZERO_ORDER and d.input_hold.delta_criterion_first_order > 10
    assert d.causes == ["sensor_delay"]
    assert d.detail.params["delay"] == pytest.approx(syn.truth["delay"], abs=0.1e-3)


def test_the_hold_note_says_why_the_held_inputs_stay():
    """Held kept although the linear hold's criterion is lower with the causes: the note names the
    two passes' causes where they differ (an outside bump stop: the linear pass dropped the stop),
    and the records' disagreement only where the causes are the same."""
    hold = InputHold(ZERO_ORDER, 21.5, -455.0)
    differ = _hold_note(hold, False, ["bump_stop"], [])
    assert "name different causes (held: bump_stop; linear: none)" in differ, differ
    assert "do not agree" not in differ
    same = _hold_note(hold, False, ["bump_stop"], ["bump_stop"])
    assert same.endswith("the fit and validation data do not agree on it"), same
    mid = _hold_note(InputHold(MIDPOINT, -8.0, 30.3), True, [], [], "a sensor delay of -1.00 ms")
    assert "held over the half steps either side of its stamp" in mid, mid
    assert "a sensor delay of -1.00 ms, minus half a sample" in mid, mid
    assert mid.endswith("taken as linear between samples the criterion is 30.3 higher"), mid
    assert _hold_note(InputHold(ZERO_ORDER, 3.0, None), False) is None
    tied = _hold_note(InputHold(ZERO_ORDER, 0.01, 0.02), False)  # found from outside: "0.0 higher, but"
    assert "0.0 higher for the recalibrated model, and with the causes it is 0.0 higher" in tied, tied
    lower = _hold_note(InputHold(ZERO_ORDER, -3.0, 2.0), False)
    assert "3.0 lower for the recalibrated model, but with the causes it is 2.0 higher" in lower, lower


def _two_rate_bag(path, seed: int, out_every_fine: int, lag_fine: int = 0, road_every: int = 1):
    """A rosbags bag of the generator's inputs at 1 kHz (point samples of signals linear between
    them; the road every ``road_every``-th of them) and x1, x2 by lsim every ``out_every_fine``
    steps of its grid FINE times finer (FINE = 20: every 20 is 1 kHz, 100 is 200 Hz, 50 is 400 Hz),
    lagging ``lag_fine`` steps; noise 1 % of RMS."""
    header, stamp_t, float64, vector3, wrench, wrench_stamped, _ = _types()
    d = synth.generate("none", 0.0, seed, 12.0, 1000.0, NORMAL).data
    t = d.t - d.t[0]
    tf = np.arange((len(t) - 1) * FINE + 1) * (d.dt / FINE)
    u = [np.interp(tf, t[::road_every] if k == 1 else t, d.inputs[:: road_every if k == 1 else 1, k])
         for k in range(3)]
    y = _lsim(np.column_stack(u), tf, True)
    y = y + np.random.default_rng(seed + 100).standard_normal(y.shape) * 0.01 * np.sqrt(np.mean(y**2, axis=0))
    t0 = 1_700_000_000_000_000_000
    events = []
    for k in range(d.n):
        ns = t0 + k * 1_000_000
        force = wrench(vector3(0.0, 0.0, float(d.force[k])), vector3(0.0, 0.0, 0.0))
        stamped = wrench_stamped(header(stamp_t(ns // 10**9, ns % 10**9), "wheel"), force)
        events.append(("/wheel/force", ns, WRENCH, stamped))
        if k % road_every == 0:
            events.append(("/road/height", ns, FLOAT64, float64(float(d.road_height[k]))))
    for i in range(lag_fine, len(tf), out_every_fine):
        ns = t0 + i * 1_000_000 // FINE
        events += [("/measured/x1", ns, FLOAT64, float64(float(y[i - lag_fine, 0]))),
                   ("/measured/x2", ns, FLOAT64, float64(float(y[i - lag_fine, 1])))]
    events.sort(key=lambda e: e[1])
    return write_rosbags(path, events)


@pytest.mark.parametrize(("out_every_fine", "every", "dt"), [(40, 2, 1e-3), (100, 5, 1e-3), (50, 5, 5e-4)],
                         ids=["500Hz", "200Hz", "400Hz"])
def test_inputs_logged_faster_than_the_outputs_are_no_delay(tmp_path, out_every_fine, every, dt):
    """Found from outside (session 27): inputs sampled at points at 1 kHz under outputs at 500 Hz,
    clean, were named `sensor_delay` (+0.49 ms; at 200 Hz outputs -0.53 ms, and after that was
    mended `parameter_mismatch`, wheel mass +7 %; this record at 200 Hz: tire damping 61 x nominal):
    held onto the outputs' grid, the inputs lost their samples between (the linear hold had only
    the values at the output instants) and the model ran at 5 samples per period of its 39 Hz
    wheel mode. Now the loader keeps the inputs' grid (Dataset.output_every) and the diagnosis
    simulates there and compares the outputs at their own samples only. Outputs at 400 Hz (2.5
    input samples each; from outside, 300 Hz: wheel mass +2.2 %, 400 Hz: `unexplained`): a grid
    of 2 kHz holds the samples of both."""
    from tire_start_ros.analysis.load import load_bag

    data = load_bag(_two_rate_bag(tmp_path / "two_rates", 5, out_every_fine))
    assert data.output_every == every and data.dt == pytest.approx(dt), (data.output_every, data.dt)
    assert any(f"compared only at those (every {every}{'nd' if every == 2 else 'th'} sample)" in n
               for n in data.notes), data.notes
    assert (data.input_dt is None) == (dt == 1e-3), data.input_dt  # the inputs' own interval, if not dt
    diag = diagnose(data, NORMAL)
    assert diag.cause == "none", (diag.cause, diag.detail, diag.notes)
    step = np.diff(diag.predictions.t)  # compared at the measured samples only
    assert np.allclose(step, every * dt), np.unique(np.round(step, 6))
    assert np.isfinite(diag.predictions.x1_measured).all() and diag.reference.fit_percent["x1"] > 90.0


def test_a_delay_under_outputs_slower_than_the_inputs_is_measured(tmp_path):
    """10 ms late at 200 Hz under 1 kHz inputs: one sensor delay, to within the inputs' half sample
    that the held convention leaves (the truth's inputs are linear between their samples)."""
    from tire_start_ros.analysis.load import load_bag

    diag = diagnose(load_bag(_two_rate_bag(tmp_path / "late", 5, 100, lag_fine=200)), NORMAL)
    assert diag.causes == ["sensor_delay"], (diag.cause, diag.detail, diag.notes)
    assert diag.detail.params["delay"] == pytest.approx(0.010, abs=0.0006), diag.detail.params


def test_inputs_faster_by_no_whole_ratio_take_their_values_at_the_grid_instants(tmp_path):
    """Outputs at 392 Hz under inputs at 1 kHz (2.55 of them a sample; no ratio of whole numbers up
    to loader.MAX_REFINE): a grid 12 times the outputs' rate (4.7 kHz), the inputs held from their
    own stamps onto it (contract §1) and, for the point-sample holds, their values at its instants
    (Dataset.force_at_points); a held delay of minus half the inputs' own sample leads to those
    holds. Found from outside: held onto the outputs' grid, clean records at 300 and 400 Hz were
    `parameter_mismatch` and `unexplained`, and this one `parameter_mismatch`."""
    from tire_start_ros.analysis.load import load_bag

    data = load_bag(_two_rate_bag(tmp_path / "no_whole_ratio", 5, 51))
    assert data.output_every == 12 and data.input_dt == pytest.approx(1e-3), (data.output_every,
                                                                             data.input_dt)
    assert data.force_at_points is not None
    diag = diagnose(data, NORMAL)
    assert diag.cause == "none", (diag.cause, diag.detail, diag.notes)


def test_a_road_logged_at_the_outputs_rate_beside_a_faster_force(tmp_path):
    """The wheel force at 1 kHz, the road height and the outputs at 200 Hz (each input linear
    between its own samples): the grid is the fastest input's, the road held from its stamps onto
    it or linear between its samples as the diagnosis chooses; clean, `none`."""
    from tire_start_ros.analysis.load import load_bag

    data = load_bag(_two_rate_bag(tmp_path / "mixed", 5, 100, road_every=5))
    assert data.output_every == 5 and data.dt == pytest.approx(1e-3)
    assert data.road_height_at_points is not None
    assert any("road/height at 200 Hz, slower than the fastest input" in n for n in data.notes), data.notes
    diag = diagnose(data, NORMAL)
    assert diag.cause == "none", (diag.cause, diag.detail, diag.notes)


def test_a_validation_grid_resampled_keeps_its_measured_samples():
    """A validation record on another grid (inputs at 2 kHz under 200 Hz outputs, against fit data
    at 1 kHz) resampled to the fit data's: its measured outputs, every 10th sample, are every 5th
    there and still the only ones compared; on a grid they do not fall on, every sample is."""
    from tire_start_ros.analysis.dataset import Dataset
    from tire_start_ros.analysis.diagnosis.prepare import resample

    t = np.arange(4001) * 5e-4
    d = replace(Dataset(t, np.sin(t), 0 * t, 0 * t, np.cos(t), np.cos(2 * t)), output_every=10)
    again = resample(d, 1e-3)
    assert again.output_every == 5 and again.x1[again.measured_rows()] == pytest.approx(d.x1[::10])
    assert resample(d, 7.5e-4).output_every == 1
