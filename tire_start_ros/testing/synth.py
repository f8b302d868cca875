"""Ground truth for the diagnosis: measured-style data from a quarter car with hidden effects.

A test oracle (see :mod:`tire_start_ros.testing`). ``generate(effect, strength, seed, ...)``
returns a :class:`Synthetic` (a :class:`Dataset` the diagnosis sees, and a ``truth`` dict kept
apart from it); :func:`tire_start_ros.testing.input_bags.write_bag` writes the Dataset as a bag of
contract §2 topics. The outputs are simulated by :func:`tire_start_ros.testing.truth.truth_simulate`
(classical RK4 on the physical equations with substeps, the effect's force inside the
derivative), not by the model or the effects' fitting formulations, so the tests are no inverse
crime. Shared with the product on purpose: the warm-up laws of ``tire/`` (the truth of a tire
warm-up follows them, through the analysis's warm-up trajectory), the flat-spot road profile of
tire/ (the default ``flat_spot`` shape only) and the tire's rolling radius; the linear model's
states are used only to size a strength (the RMS tire or strut force), never as the truth. The new
effects (damper_asymmetry, bump_stop, input_gain, sensor_gain, the edge shapes and the
out-of-library cases) use none of the product's code beyond the parameters and the Dataset.

Drive cycle: the bundled cold-start drive's profile (parked, town 14 m/s, highway 25 m/s, slowing,
stop) stretched to the duration, at −30 °C ambient after a 10 h soak. Speed is held at 10 Hz as a
logged speed would be. Inputs: a wheel force (white noise low-passed at 15 Hz, RMS 20 N +
300 N·v/25 m/s, as bags/make_bags.py) and a road height, an ISO 8608 class A profile
(G_d(n0) = 16e-6 m³ at n0 = 0.1 cycle/m, waviness 2, high-passed below 0.02 cycle/m) passed at the
current speed. ``actuator`` (an RMS in N, or True for 200 N) adds an actuator force between body
and wheel: white noise band-passed 0.2–5 Hz (a slow active-suspension actuator; an assumption),
drawn from its own random stream so the other signals stay those of the same seed without it. It
is off by default and switched on by ``input_gain`` on ``actuator_force``. Sensor noise: white, 1 %
of each output's RMS (``noise`` to change it), added after any sensor gain (the noise level is the
sensor's, sized on the true output).

Strength (dimensionless; 1 = "moderate", what the tests require to be found):

* none: the linear model.
* parameter_mismatch: one of m1, m2, c1, c2, k2 off by ±20·s % (k1 = 10 N·s/m has no measurable
  effect on this car, so it is not drawn).
* tire_warmup: c1, k1 = nominal·(1 + s·Δ(T, p)), Δ the laws of tire/ (s = 1: the laws exactly).
  Time-lapse: the heat capacity is scaled so the warm-up time constant at 20 m/s is a third of the
  record (a real warm-up takes ~10 min; a test record is 1 min).
* speed_damping: k1 = 10 + s·500·(V/15 m/s)^−0.778 N·s/m (formula (1)'s shape; 500 N·s/m ≈ 4 % of the
  wheel's critical damping on the tire).
* progressive_stiffness: tire force c1·q·(1 + 0.25·s·q/q_s), i.e. F ∝ Q^(1 + 0.5 s) about the static
  compression q_s.
* tire_liftoff: static load = 1.5/s × the RMS dynamic tire force: the tire lifts off ≈ 7 % of the time
  at s = 1 (a rough road for this car; scaling the load, not the road, is equivalent here).
* flat_spot: dip depth 0.5·s mm (tire/'s default), fading over a 10 K rise, real warm-up speed.
* sensor_delay: x1, x2 measured τ = 2.5·s ms late (10 % of the wheel-hop period of the normal car).
* damper_friction: Coulomb friction 0.1·s × the RMS strut force (smoothed over 0.01 m/s).
* damper_asymmetry: rebound / compression damping ratio 1 + s (2 at s = 1; road cars run 2–4),
  their mean kept at k2 (compression: v1 − v2 > 0, the wheel moving up towards the body).
* bump_stop: a linear stop of 5·s × c2 beyond the compression x1 − x2 that the linear car exceeds
  10 % of the time (a polyurethane stop is 5–20 × the spring rate once touched).
* input_gain: the road height acting is (1 − 0.1·s) × the one recorded (a 10 % calibration error of
  the road sensor). The wheel force barely moves the outputs of this car (a 25 % error of it changes
  the fit by < 1 %), so it is not the default; choose it, or the actuator, with ``effect_params``.
* sensor_gain: x2 measured as (1 − 0.08·s) × the truth + 0.1·s × its RMS (an 8 % scale error and a
  zero offset).

Out of the library (the truth names them, ``out_of_library: True``, ``cause: "unexplained"``):

* unmeasured_road: the car rolls over s × the road, the Dataset's road height is all zero (write
  the bag with ``write_bag(..., road_every=None)`` to drop the topic).
* third_mass: an engine-like mass of 0.1·s × m2 on the body (10 Hz, damping ratio 0.1), the body
  lightened by as much (the sprung mass is unchanged; a mode the two-mass model lacks).
* sensor_gain_drift: x2's gain drifts linearly from 1 to 1 − 0.1·s over the record.
* coloured_sensor_noise: no effect (``cause: "none"``, ``out_of_library: False``) but AR(1) noise of
  2·s % of each output's RMS with a 2 Hz corner on top of the white noise (drift and vibration
  pick-up of a displacement sensor; the level is an assumption).

``effect_params`` sets an effect by physical values instead of the strength (see
:data:`EDGE_CASES` for the edges of the physical ranges, and each ``_apply_*`` for the keys);
``effects=[(id, strength), (id, strength, params), ...]`` hides several at once (applied in order;
the truth's ``causes`` lists the library ones). Every truth has ``effect``, ``strength``, ``seed``,
``nominal``, ``true_params``, ``noise_sd``, ``effects`` (id, strength and physical values of each),
``causes``, ``cause``, ``out_of_library`` and ``name``; a single effect's physical values are also at
the top level, as before.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import signal

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.effects import (
    SPEED_EXPONENT,
    G,
    flat_spot_profile,
    linear_states,
    strut_force,
    tire_force,
    warmup_trajectory,
)
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.testing.truth import truth_simulate
from tire_start_ros.tire.warmup import TireWarmup, WarmupParams

AMBIENT_C = -30.0
DRIVE_CYCLE = [
    (0, 0.0),
    (8, 0.0),
    (25, 14.0),
    (45, 14.0),
    (58, 25.0),
    (90, 25.0),
    (102, 8.0),
    (112, 8.0),
    (118, 0.0),
    (120, 0.0),
]  # the bundled cold-start drive's (bags/make_bags.py), over 120 s
MISMATCH_NAMES = ("wheel_mass", "body_mass", "tire_stiffness", "suspension_stiffness", "suspension_damping")
LIBRARY_EFFECTS = (
    "none", "parameter_mismatch", "tire_warmup", "speed_damping", "progressive_stiffness", "tire_liftoff",
    "flat_spot", "sensor_delay", "damper_friction", "damper_asymmetry", "bump_stop", "input_gain",
    "sensor_gain",
)  # contract §5 ids the generator can hide
OUT_OF_LIBRARY = ("unmeasured_road", "coloured_sensor_noise", "third_mass", "sensor_gain_drift")
GENERATOR_EFFECTS = LIBRARY_EFFECTS + OUT_OF_LIBRARY
INPUT_COLUMNS = {"wheel_force": 0, "road_height": 1, "actuator_force": 2}
OUTPUT_COLUMNS = {"x1": 0, "x2": 1}
DEFAULT_ACTUATOR_RMS = 200.0  # N

# Effects at the edges of the physical ranges (issue 13), by physical values: name -> (id, params).
EDGE_CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "sensor_delay_+24ms": ("sensor_delay", {"delay": 0.024}),  # a slow filter or a CAN-bus hop
    "sensor_delay_-30ms": ("sensor_delay", {"delay": -0.030}),  # inputs logged 30 ms late
    "sensor_delay_+90ms": ("sensor_delay", {"delay": 0.090}),  # near the contract's 100 ms bound
    "damper_friction_coulomb": ("damper_friction", {"friction_factor": 0.1, "v0": 1e-4}),
    "damper_friction_stribeck": ("damper_friction", {"friction_factor": 0.08, "static_ratio": 1.5,
                                                     "stribeck_velocity": 0.01, "v0": 1e-3}),
    "flat_spot_cosine_dip": ("flat_spot", {"shape": "cosine_dip", "depth": 0.6e-3, "width": 0.03,
                                           "fading": "exponential"}),
    "flat_spot_harmonic": ("flat_spot", {"shape": "harmonic", "depth": 0.3e-3, "harmonic": 1,
                                         "fading": "exponential"}),
    "progressive_power_1.5": ("progressive_stiffness", {"exponent": 1.5}),
    "progressive_doubling": ("progressive_stiffness", {"quadratic": 1.0, "one_sided": True}),
    "tire_liftoff_small_load": ("tire_liftoff", {"static_load_factor": 0.8}),
    "tire_liftoff_large_load": ("tire_liftoff", {"static_load_factor": 2.5}),
    "damper_asymmetry_ratio_3": ("damper_asymmetry", {"ratio": 3.0}),
    "bump_stop_5_percent": ("bump_stop", {"exceed_fraction": 0.05, "stiffness_factor": 10.0}),
    "input_gain_actuator_sign": ("input_gain", {"input": "actuator_force", "gain": -1.0}),
    "input_gain_wheel_force": ("input_gain", {"input": "wheel_force", "gain": 0.8}),
    "sensor_gain_x1_8_percent": ("sensor_gain", {"output": "x1", "gain": 0.92, "offset_factor": 0.0}),
}
# Pairs the sweep hides together (both must be named).
PAIRS: tuple[tuple[str, str], ...] = (
    ("sensor_delay", "damper_friction"),
    ("tire_warmup", "sensor_delay"),
    ("progressive_stiffness", "damper_asymmetry"),
    ("flat_spot", "sensor_gain"),
    ("speed_damping", "bump_stop"),
    ("tire_liftoff", "input_gain"),
)


@dataclass
class Synthetic:
    data: Dataset
    truth: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Record:
    """What the effects act on while a record is built (acting inputs, truth's settings, sensors)."""

    nominal: QuarterCarParams
    rng: np.random.Generator
    seed: int
    t: np.ndarray
    duration: float
    speed: np.ndarray
    u: np.ndarray  # the inputs as recorded (force, road, actuator)
    base: Dataset
    true_p: QuarterCarParams
    acting: np.ndarray  # the inputs acting on the truth
    eff: dict[str, Any] = field(default_factory=dict)
    kw: dict[str, Any] = field(default_factory=dict)
    heat: float = 1.0
    sensors: list[Callable[[np.ndarray, np.ndarray], np.ndarray]] = field(default_factory=list)
    noises: list[Callable[[np.ndarray, np.ndarray], np.ndarray]] = field(default_factory=list)
    road_recorded: bool = True

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def n(self) -> int:
        return self.t.size


def speed_profile(t: np.ndarray, duration: float) -> np.ndarray:
    ts, vs = zip(*DRIVE_CYCLE, strict=True)
    held = np.floor(t * 10.0) / 10.0  # logged at 10 Hz, held
    return np.round(np.interp(held * 120.0 / duration, ts, vs), 3)


def wheel_force(t: np.ndarray, speed: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    fs = 1.0 / (t[1] - t[0])
    b, a = signal.butter(4, min(15.0, 0.4 * fs), fs=fs)
    noise = signal.lfilter(b, a, rng.standard_normal(t.size))
    return noise / np.std(noise) * (20.0 + 300.0 * speed / 25.0)


def actuator_force(t: np.ndarray, rms: float, seed: int) -> np.ndarray:
    """A band-limited random actuator force (0.2–5 Hz, ``rms`` N), from its own random stream."""
    fs = 1.0 / (t[1] - t[0])
    rng = np.random.default_rng([int(seed), 0xAC7])
    b, a = signal.butter(2, [0.2, min(5.0, 0.4 * fs)], btype="bandpass", fs=fs)
    x = signal.lfilter(b, a, rng.standard_normal(t.size))
    return np.round(x / np.std(x) * rms, 1)


def road_profile(
    t: np.ndarray, speed: np.ndarray, rng: np.random.Generator, gd0: float = 16e-6
) -> np.ndarray:
    """ISO 8608 profile (waviness 2: a random walk in distance) passed at the current speed."""
    dt = t[1] - t[0]
    ds = speed * dt
    n0 = 0.1
    # Spatial PSD G(n) = gd0 (n/n0)^-2 is that of dz/ds white with intensity (2π n0)² gd0.
    dz = 2.0 * math.pi * n0 * math.sqrt(gd0) * np.sqrt(ds) * rng.standard_normal(t.size)
    z = np.empty(t.size)
    acc = 0.0
    leak = 2.0 * math.pi * 0.02  # high-pass below 0.02 cycle/m (1/m)
    for k in range(t.size):
        acc = acc * math.exp(-leak * ds[k]) + dz[k]
        z[k] = acc
    return z


# --- the effects: each sets the truth's terms from a strength s or physical values prm -------------


def _linear_travel(r: _Record) -> np.ndarray:
    """x1 − x2 of the nominal linear car under the acting inputs (RK4 truth, to size a stop)."""
    st = truth_simulate(r.nominal, r.dt, r.acting, {}, return_states=True)
    return st[:, 0] - st[:, 2]


def _apply_parameter_mismatch(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``parameter`` (a constant's name), ``change_percent``."""
    name = prm.get("parameter") or MISMATCH_NAMES[int(r.rng.integers(len(MISMATCH_NAMES)))]
    if "change_percent" in prm:
        change = float(prm["change_percent"])
        factor = 1.0 + change / 100.0
    else:
        sign = 1.0 if r.rng.random() < 0.5 else -1.0
        change, factor = sign * 20.0 * s, 1.0 + sign * 0.2 * s
    value = getattr(r.nominal, name) * factor
    r.true_p = replace(r.true_p, **{name: value})
    return {"parameter": name, "change_percent": change}


def _apply_tire_warmup(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``scale`` (of the laws' change), ``heat_capacity_factor``."""
    scale = float(prm.get("scale", s))
    r.heat = float(prm.get("heat_capacity_factor", (r.duration / 3.0) * (8.42 + 2.25 * 20.0) / 3.03e4))
    tr = warmup_trajectory(r.base, r.heat)
    r.kw["c1"] = r.nominal.c1 * (1.0 + scale * tr["dc1"])
    r.kw["k1"] = r.kw.get("k1", r.nominal.k1) * np.maximum(1.0 + scale * tr["dk1"], 0.0)
    return {"scale": scale, "heat_capacity_factor": r.heat}


def _apply_speed_damping(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``k1_at_15_mps_extra`` (N·s/m added at 15 m/s), ``exponent``."""
    extra = float(prm.get("k1_at_15_mps_extra", s * 500.0))
    exponent = float(prm.get("exponent", SPEED_EXPONENT))
    v = np.clip(r.speed, 1.0, 25.0)
    r.kw["k1"] = r.kw.get("k1", r.nominal.k1) + extra * (v / 15.0) ** exponent
    return {"tire_damping_at_15_mps": r.nominal.k1 + extra, "exponent": exponent}


def _apply_progressive_stiffness(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``quadratic`` (b2: 1 doubles the force at a dynamic compression of q_s; ``one_sided``:
    in compression only, the tire lifting off at zero load) or ``exponent`` (a power law of the
    total compression, tangent stiffness c1 at rest)."""
    load = (r.nominal.m1 + r.nominal.m2) * G
    if "exponent" in prm:
        n = float(prm["exponent"])
        r.eff.update(power_n=n, power_w=load, power_qs=n * load / r.nominal.c1)
        return {"exponent": n, "static_load": load, "static_compression": n * load / r.nominal.c1}
    b2 = float(prm.get("quadratic", 0.25 * s))
    r.eff.update(b2=b2, qs=load / r.nominal.c1)
    if prm.get("one_sided"):  # physical at large b2: progressive in compression, lifts off at zero load
        r.eff.update(b2_one_sided=1.0, static_load=load, extra_stiffness=2.0 * b2 * r.nominal.c1)
        return {"quadratic": b2, "one_sided": True, "static_load": load}
    return {"quadratic": b2}


def _apply_tire_liftoff(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``static_load`` (N) or ``static_load_factor`` (× the RMS dynamic tire force)."""
    if "static_load" in prm:
        load = float(prm["static_load"])
    else:
        z = linear_states(r.nominal, r.dt, r.u)
        sigma = float(np.std(tire_force(r.nominal, z, r.u[:, 1])))
        load = float(prm.get("static_load_factor", 1.5 / max(s, 1e-9))) * sigma
    r.eff["static_load"] = load
    return {"static_load": load}


def _apply_damper_friction(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``friction`` (N) or ``friction_factor`` (× RMS strut force), ``v0`` (m/s, the tanh
    smoothing), ``static_ratio`` and ``stribeck_velocity`` (Stribeck: static = ratio × kinetic)."""
    if "friction" in prm:
        ff = float(prm["friction"])
    else:
        z = linear_states(r.nominal, r.dt, r.u)
        ff = float(prm.get("friction_factor", 0.1 * s)) * float(np.std(strut_force(r.nominal, z, r.u[:, 1])))
    r.eff.update(friction=ff, v0=float(prm.get("v0", 0.01)))
    out: dict[str, Any] = {"friction_force": ff, "v0": r.eff["v0"]}
    if "static_ratio" in prm:
        r.eff.update(static_friction=ff * float(prm["static_ratio"]),
                     stribeck_v=float(prm.get("stribeck_velocity", 0.01)))
        out.update(static_friction_force=r.eff["static_friction"], stribeck_velocity=r.eff["stribeck_v"])
    return out


def _apply_flat_spot(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``shape`` ("tire": tire/'s profile; "cosine_dip" of ``width`` × the circumference;
    "harmonic": −depth·cos(k·ψ), k = ``harmonic``), ``depth`` (m), ``fading`` ("warmup": linear in
    the temperature rise over ``recovery_rise`` K; "exponential": exp(−t/``time_constant``),
    default a third of the record)."""
    nominal, n, dt = r.nominal, r.n, r.dt
    sub = max(8, int(math.ceil(dt * math.sqrt((nominal.c1 + nominal.c2) / nominal.m1) / 0.15)))
    shape = prm.get("shape", "tire")
    depth = float(prm.get("depth", 0.5e-3 * s))
    fading = prm.get("fading", "warmup")
    rise = warmup_trajectory(r.base)["rise"]
    out: dict[str, Any] = {"amplitude": depth, "shape": shape, "fading": fading}
    if shape == "tire" and fading == "warmup":
        fine = Dataset(
            np.arange(n * sub) * dt / sub, np.zeros(n * sub), np.zeros(n * sub), np.zeros(n * sub),
            None, None, np.repeat(r.base.ambient_c, sub), np.repeat(r.speed, sub),
        )
        recovery = float(prm.get("recovery_rise", 10.0))
        dip = flat_spot_profile(fine, np.repeat(rise, sub), depth, recovery, oversample=1)
        out["recovery_rise"] = recovery
    else:
        if shape == "tire":
            raise ValueError("the tire/ flat-spot shape fades with the warm-up only")
        radius = TireWarmup(WarmupParams.from_values()).rolling_radius
        h = dt / sub
        v = np.repeat(r.speed, sub)
        psi = np.cumsum(v * h) / radius - 0.5 * v * h / radius  # mid-substep angle, 0: parked on it
        wrapped = (psi + math.pi) % (2.0 * math.pi) - math.pi
        if shape == "cosine_dip":
            half = math.pi * float(prm.get("width", 0.03))
            dip = -depth * np.where(np.abs(wrapped) < half, 0.5 * (1.0 + np.cos(np.pi * wrapped / half)), 0.0)
            out["width_fraction"] = float(prm.get("width", 0.03))
        elif shape == "harmonic":
            k = int(prm.get("harmonic", 1))
            dip = -depth * np.cos(k * psi)
            out["harmonic"] = k
        else:
            raise ValueError(f"unknown flat-spot shape {shape!r} (tire, cosine_dip, harmonic)")
        tsub = np.arange(n * sub) * h
        if fading == "exponential":
            tau = float(prm.get("time_constant", r.duration / 3.0))
            dip = dip * np.exp(-tsub / tau)
            out["time_constant"] = tau
        elif fading == "warmup":
            recovery = float(prm.get("recovery_rise", 10.0))
            dip = dip * np.clip(1.0 - np.repeat(rise, sub) / recovery, 0.0, 1.0)
            out["recovery_rise"] = recovery
        elif fading != "none":
            raise ValueError(f"unknown fading {fading!r} (warmup, exponential, none)")
        out["rolling_radius"] = radius
    r.kw["road_sub"] = dip.reshape(n, sub)
    r.kw["sub"] = sub
    return out


def _apply_sensor_delay(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``delay`` (s; negative: the measurements lead, i.e. the inputs were logged late)."""
    r.kw["delay"] = float(prm.get("delay", 2.5e-3 * s))
    return {"delay": r.kw["delay"]}


def _apply_damper_asymmetry(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``ratio`` (rebound / compression, mean kept at k2) or ``compression`` and ``rebound``."""
    if "compression" in prm:
        kc, kr = float(prm["compression"]), float(prm["rebound"])
    else:
        ratio = float(prm.get("ratio", 1.0 + s))
        kc = 2.0 * r.true_p.k2 / (1.0 + ratio)
        kr = ratio * kc
    r.eff.update(k2_compression=kc, k2_rebound=kr)
    return {"compression_damping": kc, "rebound_damping": kr, "ratio": kr / kc}


def _apply_bump_stop(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``clearance`` (m) or ``exceed_fraction`` (of the linear car's time beyond it),
    ``stiffness`` (N/m^exponent) or ``stiffness_factor`` (× c2), ``exponent``, ``rebound`` (a
    rebound stop at the same clearance too)."""
    travel = _linear_travel(r)
    fraction = float(prm.get("exceed_fraction", 0.10))
    clearance = float(prm["clearance"]) if "clearance" in prm else float(np.quantile(travel, 1.0 - fraction))
    exponent = float(prm.get("exponent", 1.0))
    factor = float(prm.get("stiffness_factor", 5.0 * s))
    k = float(prm["stiffness"]) if "stiffness" in prm else factor * r.nominal.c2
    over = max(float(np.max(np.abs(travel))) - clearance, 1e-6)
    r.eff.update(bump_clearance=clearance, bump_stiffness=k, bump_exponent=exponent,
                 extra_stiffness=k * exponent * over ** (exponent - 1.0))
    if prm.get("rebound"):
        r.eff["rebound_clearance"] = clearance
    return {"clearance": clearance, "stiffness": k, "exponent": exponent,
            "linear_exceed_fraction": float(np.mean(travel > clearance)), "rebound": bool(prm.get("rebound"))}


def _apply_input_gain(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``input`` (wheel_force, road_height, actuator_force), ``gain`` (acting / recorded)."""
    name = prm.get("input", "road_height")
    if name not in INPUT_COLUMNS:
        raise ValueError(f"unknown input {name!r} (choose from {', '.join(INPUT_COLUMNS)})")
    gain = float(prm.get("gain", 1.0 - 0.1 * s))
    col = INPUT_COLUMNS[name]
    if name == "actuator_force" and not np.any(r.u[:, 2]):
        raise ValueError("input_gain on actuator_force needs an actuator (generate(..., actuator=...))")
    r.acting[:, col] = gain * r.u[:, col]
    return {"input": name, "gain": gain}


def _apply_sensor_gain(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``output`` (x1, x2), ``gain``, ``offset`` (m) or ``offset_factor`` (× the true RMS)."""
    name = prm.get("output", "x2")
    col = OUTPUT_COLUMNS[name]
    gain = float(prm.get("gain", 1.0 - 0.08 * s))
    info: dict[str, Any] = {"output": name, "gain": gain}

    def scale(y: np.ndarray, t: np.ndarray) -> np.ndarray:
        off = float(prm["offset"]) if "offset" in prm else \
            float(prm.get("offset_factor", 0.1 * s)) * float(np.sqrt(np.mean(y[:, col] ** 2)))
        info["offset"] = off
        y = y.copy()
        y[:, col] = gain * y[:, col] + off
        return y

    r.sensors.append(scale)
    return info


def _apply_unmeasured_road(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``scale`` of the road acting (the record has none)."""
    scale = float(prm.get("scale", s))
    r.acting[:, 1] = scale * r.u[:, 1]
    r.road_recorded = False
    return {"road_scale": scale, "road_rms": float(np.std(r.acting[:, 1]))}


def _apply_third_mass(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``mass`` (kg) or ``mass_fraction`` (of m2), ``frequency_hz``, ``damping_ratio``."""
    m3 = float(prm["mass"]) if "mass" in prm else float(prm.get("mass_fraction", 0.1 * s)) * r.nominal.m2
    f3, zeta = float(prm.get("frequency_hz", 10.0)), float(prm.get("damping_ratio", 0.1))
    c3 = m3 * (2.0 * math.pi * f3) ** 2
    r.eff.update(m3=m3, c3=c3, k3=2.0 * zeta * math.sqrt(c3 * m3))
    r.true_p = replace(r.true_p, body_mass=r.true_p.body_mass - m3)
    return {"mass": m3, "frequency_hz": f3, "damping_ratio": zeta, "stiffness": c3, "damping": r.eff["k3"]}


def _apply_sensor_gain_drift(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``output``, ``gain_end`` (the gain at the end; 1 at the start, linear in time)."""
    name = prm.get("output", "x2")
    col = OUTPUT_COLUMNS[name]
    end = float(prm.get("gain_end", 1.0 - 0.1 * s))

    def drift(y: np.ndarray, t: np.ndarray) -> np.ndarray:
        y = y.copy()
        y[:, col] *= 1.0 + (end - 1.0) * (t - t[0]) / max(t[-1] - t[0], 1e-12)
        return y

    r.sensors.append(drift)
    return {"output": name, "gain_start": 1.0, "gain_end": end}


def _apply_coloured_sensor_noise(r: _Record, s: float, prm: dict[str, Any]) -> dict[str, Any]:
    """prm: ``level`` (stationary sd as a fraction of each output's RMS), ``corner_hz`` (AR(1))."""
    level = float(prm.get("level", 0.02 * s))
    corner = float(prm.get("corner_hz", 2.0))
    a = math.exp(-2.0 * math.pi * corner * r.dt)
    rng = np.random.default_rng([int(r.seed), 0xC010])
    info: dict[str, Any] = {"level": level, "corner_hz": corner, "ar1": a}

    def coloured(y: np.ndarray, t: np.ndarray) -> np.ndarray:
        sd = level * np.sqrt(np.mean(y**2, axis=0))
        w = rng.standard_normal(y.shape) * sd * math.sqrt(1.0 - a * a)
        w[0] = rng.standard_normal(2) * sd  # start in the stationary distribution
        e = signal.lfilter([1.0], [1.0, -a], w, axis=0, zi=(a * w[0])[None, :])[0]
        info["sd"] = {"x1": float(sd[0]), "x2": float(sd[1])}
        return y + e

    r.noises.append(coloured)
    return info


_APPLY: dict[str, Callable[[_Record, float, dict[str, Any]], dict[str, Any]]] = {
    "none": lambda r, s, prm: {},
    "parameter_mismatch": _apply_parameter_mismatch,
    "tire_warmup": _apply_tire_warmup,
    "speed_damping": _apply_speed_damping,
    "progressive_stiffness": _apply_progressive_stiffness,
    "tire_liftoff": _apply_tire_liftoff,
    "flat_spot": _apply_flat_spot,
    "sensor_delay": _apply_sensor_delay,
    "damper_friction": _apply_damper_friction,
    "damper_asymmetry": _apply_damper_asymmetry,
    "bump_stop": _apply_bump_stop,
    "input_gain": _apply_input_gain,
    "sensor_gain": _apply_sensor_gain,
    "unmeasured_road": _apply_unmeasured_road,
    "third_mass": _apply_third_mass,
    "sensor_gain_drift": _apply_sensor_gain_drift,
    "coloured_sensor_noise": _apply_coloured_sensor_noise,
}


def _effect_list(effect: str, strength: float, effect_params: dict[str, Any] | None,
                 effects: Sequence[tuple] | None) -> list[tuple[str, float, dict[str, Any]]]:
    if effects is None:
        items = [(effect, float(strength), dict(effect_params or {}))]
    else:
        if effect != "none" or effect_params:
            raise ValueError("give either effect/effect_params or effects=[...], not both")
        items = []
        for item in effects:
            if not 2 <= len(item) <= 3:
                raise ValueError(f"an effect is (id, strength) or (id, strength, params), not {item!r}")
            items.append((str(item[0]), float(item[1]), dict(item[2]) if len(item) == 3 else {}))
    ids = [i for i, _, _ in items]
    for eid, s, _ in items:
        if eid not in GENERATOR_EFFECTS:
            raise ValueError(f"unknown effect {eid!r} (choose from {', '.join(GENERATOR_EFFECTS)})")
        if not (math.isfinite(s) and s >= 0):
            raise ValueError(f"the strength of {eid} must be a finite number >= 0")
    if len(set(ids)) != len(ids):
        raise ValueError(f"an effect appears twice in {ids}")
    return items


def generate(
    effect: str = "none",
    strength: float = 1.0,
    seed: int = 0,
    duration: float = 60.0,
    rate: float = 200.0,
    params: QuarterCarParams | str = "normal",
    tpms: bool = False,
    noise: float = 0.01,
    *,
    effect_params: dict[str, Any] | None = None,
    effects: Sequence[tuple] | None = None,
    actuator: float | bool = False,
) -> Synthetic:
    """Measured-style data with hidden effects (see the module docstring for the strengths).

    ``effect_params`` overrides the strength by physical values (keys: the ``_apply_*`` docs);
    ``effects=[(id, s), (id, s, params), ...]`` hides several; ``actuator`` adds an actuator force
    of that RMS (N; True: 200 N; added anyway for ``input_gain`` on ``actuator_force``).
    """
    items = _effect_list(effect, strength, effect_params, effects)
    if not (duration > 0 and rate > 0):
        raise ValueError("duration, rate must be > 0 and strength >= 0")
    nominal = load_model_params(params) if isinstance(params, str) else params
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    n = int(round(duration * rate))
    t = np.arange(n) * dt
    speed = speed_profile(t, duration)
    force = np.round(wheel_force(t, speed, rng), 1)
    road = road_profile(t, speed, rng)
    needs_actuator = any(e == "input_gain" and p.get("input") == "actuator_force" for e, _, p in items)
    rms = DEFAULT_ACTUATOR_RMS if actuator is True or (needs_actuator and not actuator) else float(actuator)
    fa = actuator_force(t, rms, seed) if rms > 0 else np.zeros(n)
    u = np.column_stack([force, road, fa])
    ambient = np.full(n, AMBIENT_C)
    base = Dataset(t, force, road, np.zeros(n), None, None, ambient, speed)
    label = items[0][0] if len(items) == 1 else "+".join(e for e, _, _ in items)
    truth: dict[str, Any] = {
        "effect": label,
        "strength": float(items[0][1]) if len(items) == 1 else [s for _, s, _ in items],
        "seed": int(seed),
        "nominal": nominal.as_dict(),
    }
    r = _Record(nominal, rng, int(seed), t, float(duration), speed, u, base, nominal, u.copy())
    infos = [_APPLY[eid](r, s, prm) for eid, s, prm in items]  # sensor entries fill in when applied
    y = truth_simulate(r.true_p, dt, r.acting, r.eff, **r.kw)
    keep = n
    if r.kw.get("delay", 0.0) < 0.0:  # the measurements lead: drop what would need inputs beyond the end
        keep = n - int(math.ceil(-r.kw["delay"] / dt))
        if keep < 2:
            raise ValueError("the record is shorter than the negative delay")
        y = y[:keep]
    sd = noise * np.sqrt(np.mean(y**2, axis=0))
    e = rng.standard_normal(y.shape) * sd
    tk = t[:keep]
    for sensor in r.sensors:
        y = sensor(y, tk)
    y = y + e
    for extra in r.noises:
        y = extra(y, tk)
    details = [{"effect": eid, "strength": s, **({"params": prm} if prm else {}), **info}
               for (eid, s, prm), info in zip(items, infos, strict=True)]
    if len(items) == 1:
        truth.update(infos[0])
    truth["noise_sd"] = {"x1": float(sd[0]), "x2": float(sd[1])}
    truth["true_params"] = r.true_p.as_dict()
    ool = [e for e, _, _ in items if e in OUT_OF_LIBRARY and e != "coloured_sensor_noise"]
    causes = [e for e, _, _ in items if e in LIBRARY_EFFECTS and e != "none"]
    truth.update(
        effects=details,
        causes=causes,
        cause="unexplained" if ool else (causes[0] if causes else "none"),
        out_of_library=bool(ool),
        name=label,
        actuator_rms=rms,
        road_recorded=r.road_recorded,
        samples=keep,
    )
    src = f"synth {label} strength {truth['strength']} seed {seed}" if len(items) > 1 else \
        f"synth {label} strength {items[0][1]:g} seed {seed}"
    data = Dataset(
        tk,
        force[:keep],
        road[:keep] if r.road_recorded else np.zeros(keep),
        fa[:keep],
        y[:, 0],
        y[:, 1],
        ambient[:keep],
        speed[:keep],
        source=src,
    )
    if tpms:
        tr = warmup_trajectory(base, r.heat)
        step = max(1, int(round(rate)))
        idx = (np.arange(keep) // step) * step
        data.tire_temperature_c = np.round(tr["temperature"][idx], 2)
        data.tire_pressure_pa = np.round(tr["pressure"][idx], 0)
    return Synthetic(data, truth)
