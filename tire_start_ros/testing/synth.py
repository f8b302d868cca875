"""Ground truth for the diagnosis: measured-style data from a quarter car with one hidden effect.

A test oracle (see :mod:`tire_start_ros.testing`). ``generate(effect, strength, seed, ...)``
returns a :class:`Synthetic` (a :class:`Dataset` the diagnosis sees, and a ``truth`` dict kept
apart from it); :func:`tire_start_ros.testing.input_bags.write_bag` writes the Dataset as a bag of
contract §2 topics. The outputs are simulated by :func:`tire_start_ros.testing.truth.truth_simulate`
(classical RK4 on the physical equations with substeps, the effect's force inside the
derivative), not by the model or the effects' fitting formulations, so the tests are no inverse
crime. Shared with the product on purpose: the warm-up laws of ``tire/`` (the truth of a tire
warm-up follows them, through the analysis's warm-up trajectory) and the flat-spot road profile;
the linear model's states are used only to size a strength (the RMS tire or strut force), never as
the truth.

Drive cycle: the bundled cold-start drive's profile (parked, town 14 m/s, highway 25 m/s, slowing,
stop) stretched to the duration, at −30 °C ambient after a 10 h soak. Speed is held at 10 Hz as a
logged speed would be. Inputs: a wheel force (white noise low-passed at 15 Hz, RMS 20 N +
300 N·v/25 m/s, as bags/make_bags.py) and a road height, an ISO 8608 class A profile
(G_d(n0) = 16e-6 m³ at n0 = 0.1 cycle/m, waviness 2, high-passed below 0.02 cycle/m) passed at the
current speed. Sensor noise: white, 1 % of each output's RMS (``noise`` to change it).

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import signal

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.effects import (
    ALL_CAUSES,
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


@dataclass
class Synthetic:
    data: Dataset
    truth: dict[str, Any] = field(default_factory=dict)


def speed_profile(t: np.ndarray, duration: float) -> np.ndarray:
    ts, vs = zip(*DRIVE_CYCLE, strict=True)
    held = np.floor(t * 10.0) / 10.0  # logged at 10 Hz, held
    return np.round(np.interp(held * 120.0 / duration, ts, vs), 3)


def wheel_force(t: np.ndarray, speed: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    fs = 1.0 / (t[1] - t[0])
    b, a = signal.butter(4, min(15.0, 0.4 * fs), fs=fs)
    noise = signal.lfilter(b, a, rng.standard_normal(t.size))
    return noise / np.std(noise) * (20.0 + 300.0 * speed / 25.0)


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


def generate(
    effect: str = "none",
    strength: float = 1.0,
    seed: int = 0,
    duration: float = 60.0,
    rate: float = 200.0,
    params: QuarterCarParams | str = "normal",
    tpms: bool = False,
    noise: float = 0.01,
) -> Synthetic:
    """Measured-style data with one hidden effect (see the module docstring for the strengths)."""
    if effect not in ALL_CAUSES:
        raise ValueError(f"unknown effect {effect!r} (choose from {', '.join(ALL_CAUSES)})")
    if not (duration > 0 and rate > 0 and strength >= 0):
        raise ValueError("duration, rate must be > 0 and strength >= 0")
    nominal = load_model_params(params) if isinstance(params, str) else params
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    n = int(round(duration * rate))
    t = np.arange(n) * dt
    speed = speed_profile(t, duration)
    force = np.round(wheel_force(t, speed, rng), 1)
    road = road_profile(t, speed, rng)
    u = np.column_stack([force, road, np.zeros(n)])
    ambient = np.full(n, AMBIENT_C)
    base = Dataset(t, force, road, np.zeros(n), None, None, ambient, speed)
    truth: dict[str, Any] = {
        "effect": effect,
        "strength": float(strength),
        "seed": int(seed),
        "nominal": nominal.as_dict(),
    }
    true_p = nominal
    eff: dict[str, Any] = {}
    kw: dict[str, Any] = {}
    heat = 1.0
    if effect == "parameter_mismatch":
        name = MISMATCH_NAMES[int(rng.integers(len(MISMATCH_NAMES)))]
        sign = 1.0 if rng.random() < 0.5 else -1.0
        value = getattr(nominal, name) * (1.0 + sign * 0.2 * strength)
        true_p = replace(nominal, **{name: value})
        truth.update(parameter=name, change_percent=sign * 20.0 * strength)
    elif effect == "tire_warmup":
        heat = (duration / 3.0) * (8.42 + 2.25 * 20.0) / 3.03e4
        tr = warmup_trajectory(base, heat)
        kw["c1"] = nominal.c1 * (1.0 + strength * tr["dc1"])
        kw["k1"] = nominal.k1 * np.maximum(1.0 + strength * tr["dk1"], 0.0)
        truth.update(scale=strength, heat_capacity_factor=heat)
    elif effect == "speed_damping":
        v = np.clip(speed, 1.0, 25.0)
        kw["k1"] = nominal.k1 + strength * 500.0 * (v / 15.0) ** SPEED_EXPONENT
        truth.update(tire_damping_at_15_mps=nominal.k1 + strength * 500.0)
    elif effect == "progressive_stiffness":
        eff = {"b2": 0.25 * strength, "qs": (nominal.m1 + nominal.m2) * G / nominal.c1}
        truth.update(quadratic=0.25 * strength)
    elif effect == "tire_liftoff":
        z = linear_states(nominal, dt, u)
        sigma = float(np.std(tire_force(nominal, z, road)))
        eff = {"static_load": 1.5 * sigma / max(strength, 1e-9)}
        truth.update(static_load=eff["static_load"])
    elif effect == "damper_friction":
        z = linear_states(nominal, dt, u)
        eff = {"friction": 0.1 * strength * float(np.std(strut_force(nominal, z, road))), "v0": 0.01}
        truth.update(friction_force=eff["friction"])
    elif effect == "flat_spot":
        rise = warmup_trajectory(base)["rise"]
        sub = max(8, int(math.ceil(dt * math.sqrt((nominal.c1 + nominal.c2) / nominal.m1) / 0.15)))
        fine = Dataset(
            np.arange(n * sub) * dt / sub,
            np.zeros(n * sub),
            np.zeros(n * sub),
            np.zeros(n * sub),
            None,
            None,
            np.repeat(ambient, sub),
            np.repeat(speed, sub),
        )
        dip = flat_spot_profile(fine, np.repeat(rise, sub), 0.5e-3 * strength, 10.0, oversample=1)
        kw["road_sub"] = dip.reshape(n, sub)
        kw["sub"] = sub
        truth.update(amplitude=0.5e-3 * strength, recovery_rise=10.0)
    elif effect == "sensor_delay":
        kw["delay"] = 2.5e-3 * strength
        truth.update(delay=kw["delay"])
    y = truth_simulate(true_p, dt, u, eff, **kw)
    sd = noise * np.sqrt(np.mean(y**2, axis=0))
    y = y + rng.standard_normal(y.shape) * sd
    truth["noise_sd"] = {"x1": float(sd[0]), "x2": float(sd[1])}
    truth["true_params"] = true_p.as_dict()
    data = Dataset(
        t,
        force,
        road,
        np.zeros(n),
        y[:, 0],
        y[:, 1],
        ambient,
        speed,
        source=f"synth {effect} strength {strength:g} seed {seed}",
    )
    if tpms:
        tr = warmup_trajectory(base, heat)
        step = max(1, int(round(rate)))
        idx = (np.arange(n) // step) * step
        data.tire_temperature_c = np.round(tr["temperature"][idx], 2)
        data.tire_pressure_pa = np.round(tr["pressure"][idx], 0)
    return Synthetic(data, truth)
