"""Synthetic bags for tests, benchmarks, ``tire-start synth`` and the bundled bags: one writer.

A test oracle (see :mod:`tire_start_ros.testing`): it writes through the bag layer's writer and
CDR encoders only. :func:`write_bag` writes a :class:`Dataset` as contract §2 topics, stamped from
:data:`START_NS` (or a given start); :func:`write_input_bag` is the replay's input-only bag built on
it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.bags import cdr
from tire_start_ros.bags.writer import BagWriter

START_NS = 1_800_000_000 * 10**9  # 2027-01-15T08:00:00Z: the first sample of every synthetic bag


def write_bag(
    data: Dataset,
    path: str | Path,
    *,
    start_ns: int = START_NS,
    frame_id: str = "",
    road_every: int | None = 1,
) -> Path:
    """``data`` as a bag, stamped ``start_ns`` + (t − t[0]) (header.stamp = log time).

    Topics: wheel/force at every sample; road/height every ``road_every`` samples (the value held
    in between, None: no road/height topic); suspension/actuator_force when not all zero;
    ambient/temperature at 1 Hz and vehicle/speed at 10 Hz when present; measured/x1, measured/x2
    at every sample and measured/tire_temperature, measured/tire_pressure at 1 Hz when present.
    At equal stamps the slow inputs come first, then the road before the force (it holds from this
    sample on), then the outputs. ``frame_id`` goes into every header.
    """
    path = Path(path)
    rate = 1.0 / data.dt
    every_1hz = max(1, int(round(rate)))
    every_10hz = max(1, int(round(rate / 10.0)))
    stamps = start_ns + np.round((data.t - data.t[0]) * 1e9).astype(np.int64)
    actuator = bool(np.any(data.actuator_force != 0.0))
    outs = data.outputs
    tpms = data.tire_temperature_c is not None and data.tire_pressure_pa is not None
    with BagWriter(path, wall_clock=False) as w:
        w.add_topic("wheel/force", "geometry_msgs/msg/WrenchStamped")
        if road_every is not None:
            w.add_topic("road/height", "std_msgs/msg/Float64")
        if data.ambient_c is not None:
            w.add_topic("ambient/temperature", "sensor_msgs/msg/Temperature")
        if data.speed is not None:
            w.add_topic("vehicle/speed", "std_msgs/msg/Float64")
        if actuator:
            w.add_topic("suspension/actuator_force", "std_msgs/msg/Float64")
        for name in outs:
            w.add_topic(f"measured/{name}", "std_msgs/msg/Float64")
        if tpms:
            w.add_topic("measured/tire_temperature", "sensor_msgs/msg/Temperature")
            w.add_topic("measured/tire_pressure", "sensor_msgs/msg/FluidPressure")
        for k in range(data.n):
            s = int(stamps[k])
            msgs: list[tuple[str, bytes]] = []
            if k % every_1hz == 0 and data.ambient_c is not None:
                msgs.append(("ambient/temperature", cdr.temperature(s, float(data.ambient_c[k]), frame_id)))
            if k % every_1hz == 0 and tpms:
                msgs.append(("measured/tire_temperature",
                             cdr.temperature(s, float(data.tire_temperature_c[k]), frame_id)))
                msgs.append(("measured/tire_pressure",
                             cdr.fluid_pressure(s, float(data.tire_pressure_pa[k]), frame_id)))
            if k % every_10hz == 0 and data.speed is not None:
                msgs.append(("vehicle/speed", cdr.float64(float(data.speed[k]))))
            if road_every is not None and k % road_every == 0:
                msgs.append(("road/height", cdr.float64(float(data.road_height[k]))))
            if actuator:
                msgs.append(("suspension/actuator_force", cdr.float64(float(data.actuator_force[k]))))
            msgs.append(("wheel/force", cdr.wrench_stamped(s, float(data.force[k]), frame_id)))
            for name, y in outs.items():
                msgs.append((f"measured/{name}", cdr.float64(float(y[k]))))
            for topic, payload in msgs:
                w.write(topic, payload, s)
    return path


def input_record(seconds: float = 5.0, rate_hz: int = 1000, seed: int = 3) -> Dataset:
    """Random force at rate_hz (400 N RMS), road height held 10 samples (4 mm RMS), ambient −30 °C,
    speed ramping 0.01 m/s per sample up to 25 m/s; no measured outputs."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz)
    force = rng.normal(0.0, 400.0, n)
    road = np.repeat(rng.normal(0.0, 0.004, n // 10 + 1), 10)[:n]
    step_ns = 10**9 // rate_hz
    t = np.arange(n) * step_ns * 1e-9
    speed = np.minimum(25.0, 0.01 * np.arange(n))
    return Dataset(t, force, road, np.zeros(n), None, None, np.full(n, -30.0), speed, source="input record")


def write_input_bag(path: Path, seconds: float = 5.0, rate_hz: int = 1000,
                    seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The replay's input bag (:func:`input_record`: force, road written every 10 samples, ambient
    at 1 Hz, speed at 10 Hz), from :data:`START_NS`. Returns (force, road)."""
    data = input_record(seconds, rate_hz, seed)
    write_bag(data, path, road_every=10)
    return data.force, data.road_height
