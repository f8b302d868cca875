"""Ground truth for the diagnosis: measured-style data from a quarter car with one hidden effect.

``generate(effect, strength, seed, ...)`` returns a :class:`Synthetic` (a :class:`Dataset` the
diagnosis sees, and a ``truth`` dict kept apart from it); ``write_bag`` writes the Dataset as a bag
of contract §2 topics. The truth is simulated by its own per-sample integrator (classical RK4 on
the physical equations of contract §1 with substeps, the effect's force added inside the
derivative), not by the fitting formulation of effects.py, so the tests are no inverse crime.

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
from pathlib import Path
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
]  # bags/make_bags.py, over 120 s
MISMATCH_NAMES = ("wheel_mass", "body_mass", "tire_stiffness", "suspension_stiffness", "suspension_damping")
START_NS = 1_800_000_000 * 10**9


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


def _deriv(
    x1: float,
    v1: float,
    x2: float,
    v2: float,
    zr: float,
    f: float,
    fa: float,
    c1: float,
    k1: float,
    p: QuarterCarParams,
    eff: dict[str, float],
) -> tuple[float, float, float, float]:
    ft = c1 * (zr - x1) - k1 * v1
    if "b2" in eff:
        q = (zr - x1) / eff["qs"]
        ft += c1 * eff["qs"] * eff["b2"] * q * q
    if "static_load" in eff and ft < -eff["static_load"]:
        ft = -eff["static_load"]
    fs_ = p.c2 * (x1 - x2) + p.k2 * (v1 - v2)
    fr = eff["friction"] * math.tanh((v1 - v2) / eff["v0"]) if "friction" in eff else 0.0
    return v1, (ft - fs_ + f - fa - fr) / p.m1, v2, (fs_ + fa + fr) / p.m2


def truth_simulate(
    p: QuarterCarParams,
    dt: float,
    u: np.ndarray,
    eff: dict[str, Any],
    c1: np.ndarray | None = None,
    k1: np.ndarray | None = None,
    road_sub: np.ndarray | None = None,
    sub: int | None = None,
    delay: float = 0.0,
) -> np.ndarray:
    """Per-sample reference: RK4 with ``sub`` substeps per sample, inputs held per sample.

    ``road_sub`` (N, sub) overrides the road height per substep (the flat spot); a change of the road
    height makes v1 jump by k1·Δzr/m1 while in contact (the impulse of k1·zr'), as contract §1.
    Returns [x1, x2] at t_n (or at t_n − delay, by linear interpolation of the substep grid).
    """
    n = len(u)
    wmax = math.sqrt((p.c1 + p.c2) / p.m1 * 1.3)
    if sub is None:
        stiff = eff.get("friction", 0.0) / eff.get("v0", 1.0) * (1.0 / p.m1 + 1.0 / p.m2)
        sub = max(2, int(math.ceil(dt * max(wmax / 0.15, stiff / 1.0))))
    h = dt / sub
    c1 = np.full(n, p.c1) if c1 is None else c1
    k1 = np.full(n, p.k1) if k1 is None else k1
    fine = np.empty((n * sub + 1, 2))
    x1 = v1 = x2 = v2 = 0.0
    zr_prev = 0.0
    j = 0
    for i in range(n):
        f, zr0, fa = float(u[i, 0]), float(u[i, 1]), float(u[i, 2])
        c, k = float(c1[i]), float(k1[i])
        for s in range(sub):
            fine[j, 0], fine[j, 1] = x1, x2
            j += 1
            zr = zr0 + (float(road_sub[i, s]) if road_sub is not None else 0.0)
            if zr != zr_prev:
                contact = ("static_load" not in eff) or (
                    eff["static_load"] + c * (zr_prev - x1) - k * v1 > 0.0
                )
                if contact:
                    v1 += k / p.m1 * (zr - zr_prev)
                zr_prev = zr
            a = _deriv(x1, v1, x2, v2, zr, f, fa, c, k, p, eff)
            b = _deriv(x1 + 0.5 * h * a[0], v1 + 0.5 * h * a[1], x2 + 0.5 * h * a[2], v2 + 0.5 * h * a[3],
                       zr, f, fa, c, k, p, eff)
            cc = _deriv(x1 + 0.5 * h * b[0], v1 + 0.5 * h * b[1], x2 + 0.5 * h * b[2], v2 + 0.5 * h * b[3],
                        zr, f, fa, c, k, p, eff)
            d = _deriv(x1 + h * cc[0], v1 + h * cc[1], x2 + h * cc[2], v2 + h * cc[3],
                       zr, f, fa, c, k, p, eff)
            x1 += h / 6.0 * (a[0] + 2 * b[0] + 2 * cc[0] + d[0])
            v1 += h / 6.0 * (a[1] + 2 * b[1] + 2 * cc[1] + d[1])
            x2 += h / 6.0 * (a[2] + 2 * b[2] + 2 * cc[2] + d[2])
            v2 += h / 6.0 * (a[3] + 2 * b[3] + 2 * cc[3] + d[3])
    fine[j] = x1, x2
    tf = np.arange(n * sub + 1) * h
    tn = np.arange(n) * dt - delay
    return np.column_stack([np.interp(tn, tf, fine[:, 0], left=0.0), np.interp(tn, tf, fine[:, 1], left=0.0)])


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


def write_bag(data: Dataset, path: str | Path) -> Path:
    """The Dataset as a bag: wheel/force, road/height, ambient/temperature (1 Hz), vehicle/speed
    (10 Hz), measured/x1, measured/x2 and, when present, measured/tire_temperature/pressure (1 Hz)."""
    from tire_start_ros.bags import cdr
    from tire_start_ros.bags.writer import BagWriter

    path = Path(path)
    rate = 1.0 / data.dt
    every_1hz = max(1, int(round(rate)))
    every_10hz = max(1, int(round(rate / 10.0)))
    stamps = START_NS + np.round((data.t - data.t[0]) * 1e9).astype(np.int64)
    with BagWriter(path, wall_clock=False) as w:
        w.add_topic("wheel/force", "geometry_msgs/msg/WrenchStamped")
        w.add_topic("road/height", "std_msgs/msg/Float64")
        if data.ambient_c is not None:
            w.add_topic("ambient/temperature", "sensor_msgs/msg/Temperature")
        if data.speed is not None:
            w.add_topic("vehicle/speed", "std_msgs/msg/Float64")
        if np.any(data.actuator_force != 0.0):
            w.add_topic("suspension/actuator_force", "std_msgs/msg/Float64")
        outs = data.outputs
        actuator = bool(np.any(data.actuator_force != 0.0))
        for name in outs:
            w.add_topic(f"measured/{name}", "std_msgs/msg/Float64")
        tpms = data.tire_temperature_c is not None and data.tire_pressure_pa is not None
        if tpms:
            w.add_topic("measured/tire_temperature", "sensor_msgs/msg/Temperature")
            w.add_topic("measured/tire_pressure", "sensor_msgs/msg/FluidPressure")
        for k in range(data.n):
            s = int(stamps[k])
            msgs: list[tuple[str, bytes]] = []
            if k % every_1hz == 0 and data.ambient_c is not None:
                msgs.append(("ambient/temperature", cdr.temperature(s, float(data.ambient_c[k]))))
            if k % every_1hz == 0 and tpms:
                msgs.append(
                    ("measured/tire_temperature", cdr.temperature(s, float(data.tire_temperature_c[k])))
                )
                msgs.append(
                    ("measured/tire_pressure", cdr.fluid_pressure(s, float(data.tire_pressure_pa[k])))
                )
            if k % every_10hz == 0 and data.speed is not None:
                msgs.append(("vehicle/speed", cdr.float64(float(data.speed[k]))))
            msgs.append(("road/height", cdr.float64(float(data.road_height[k]))))
            if actuator:
                msgs.append(("suspension/actuator_force", cdr.float64(float(data.actuator_force[k]))))
            msgs.append(("wheel/force", cdr.wrench_stamped(s, float(data.force[k]))))
            for name, y in outs.items():
                msgs.append((f"measured/{name}", cdr.float64(float(y[k]))))
            for topic, payload in msgs:
                w.write(topic, payload, s)
    return path
