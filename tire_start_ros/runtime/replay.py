"""Run the node's model over a bag's inputs with no DDS: fast, deterministic, same numbers.

The inputs are fed in log-time order (the order ``tire-start play`` would deliver them) to the
same :class:`~tire_start_ros.runtime.realtime.RealtimeSuspension` the node uses; each wheel-force
sample's outputs are written with log time = the sample stamp. The input messages are copied to
the output bag unchanged, so it holds what the live node would record. The writing goes in
blocks of about 2000 inputs (:class:`_Window`): the outputs encoded with numpy for the whole block
(the same bytes as the node's per-message encoders, zero padding), the block's records merged by
log time, each topic in its own order, in one call (``BagWriter.write_block``); the same bag twice
gives identical bytes.

As in the node: a header.stamp of 0 is unstamped and the message's log time (when the recorder
received it, what the node's clock would have read) takes its place, counted in
``ReplayResult.unstamped``; an input topic stored with another type than the contract's is one the
node's subscription would never receive, so it is left out of the model and of the output bag,
with a warning.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tire_start_ros.bags import cdr
from tire_start_ros.bags.arrays import payload_misfit
from tire_start_ros.bags.reader import BagError, BagReader, relative_topic
from tire_start_ros.bags.schemas import SchemaError, full_type
from tire_start_ros.bags.topics import INPUT_TOPICS, message_value, resolve, stamp_ns
from tire_start_ros.bags.writer import BagWriter
from tire_start_ros.config.settings import Settings
from tire_start_ros.runtime.output_columns import ColumnEncoder
from tire_start_ros.runtime.outputs import OUTPUTS, SAMPLE, OutputSchedule, OutputTopic
from tire_start_ros.runtime.realtime import RealtimeSuspension, SampleOutput

# Kept for the plot: every n-th sample so that at most this many points are drawn.
PLOT_POINTS = 20_000
# Input messages per block written to the output bag (with the outputs of their samples).
WINDOW_MESSAGES = 2048


@dataclass
class ReplayResult:
    """What a replay did, for the command line's summary and --json."""

    inputs: dict[str, int]
    outputs: int
    counters: dict[str, int]
    bag_duration_s: float
    wall_s: float
    warnings: list[str]
    trace: dict[str, list[float]] = field(default_factory=dict)
    # input topic → messages whose header.stamp was 0, given their log time instead (the node's rule)
    unstamped: dict[str, int] = field(default_factory=dict)
    # input topic → its stored type, where that is not the contract's (left out of model and output)
    wrong_type: dict[str, str] = field(default_factory=dict)

    @property
    def realtime_factor(self) -> float:
        return self.bag_duration_s / self.wall_s if self.wall_s > 0 else float("inf")


def replay(
    bag: str | Path,
    settings: Settings,
    out: str | Path,
    compression: str = "zstd",
    frame_id: str | None = None,
    namespace: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ReplayResult:
    """Replay ``bag`` through the model with ``settings`` and write ``out``.

    ``settings`` as the node has them (:func:`~tire_start_ros.config.settings.settings_from_values`):
    the model's, the output schedule's and the node's ``frame_id`` (unless ``frame_id`` is given).
    ``progress(done, total)`` is called every 10 000 input messages. With ``namespace`` the inputs
    are read under it (or, like a shared ``/ambient/temperature``, at the top) and ``out`` holds the
    topics as the node in that namespace records them: the inputs under their stored names, the
    outputs under the namespace.
    Raises BagError for an unreadable bag or payloads that cannot be of their topic's type, and
    ValueError when it has no wheel force of the contract's type.
    """
    t_wall = time.perf_counter()
    reader = BagReader(bag)
    present = {relative_topic(t, namespace): t for t in reader.topics()}
    wrong_type = _wrong_types(reader, present)
    warnings = [f"{_stored_as(present, wrong_type, t)}: left out of the model and of the output bag (the "
                "node's subscription would not receive it)" for t in wrong_type]
    inputs = [t for t in INPUT_TOPICS if t in present and t not in wrong_type]
    if "wheel/force" not in inputs:
        why = f": {_stored_as(present, wrong_type, 'wheel/force')}" if "wheel/force" in wrong_type else ""
        raise ValueError(f"{bag}: no wheel/force topic to integrate{why} "
                         f"(topics: {', '.join(present) or 'none'})")
    if reader.topics()[present["wheel/force"]][1] == 0:  # found from outside: "replayed 0", exit 0
        raise ValueError(f"{bag}: {present['wheel/force']} holds no messages: nothing to integrate")
    model = RealtimeSuspension(*settings.model)
    schedule = OutputSchedule.for_settings(settings.realtime)
    frame_id = settings.node.frame_id if frame_id is None else frame_id
    handlers: dict[str, Callable[[float], bool]] = {
        "ambient/temperature": model.on_ambient_temperature,
        "vehicle/speed": model.on_speed,
        "road/height": model.on_road_height,
        "suspension/actuator_force": model.on_actuator_force,
    }
    counts = dict.fromkeys(inputs, 0)
    unstamped = dict.fromkeys(inputs, 0)
    fits: dict[str, int] = {}  # topic → the last payload size found to fit its type
    trace: dict[str, list[float]] = {k: [] for k in ("t", "x1", "x2", "tire_stiffness", "tire_temperature_c")}
    every = max(1, reader.topics()[present["wheel/force"]][1] // PLOT_POINTS)
    n_out = 0
    t_first = t_last = None
    out_names = {o.topic: resolve(namespace, o.topic) for o in OUTPUTS}  # as the node publishes them
    with BagWriter(out, compression=compression, wall_clock=False) as writer:
        for t in inputs:
            writer.add_topic(present[t], INPUT_TOPICS[t], reader.offered_qos(present[t]) or None)
        for o in OUTPUTS:
            writer.add_topic(out_names[o.topic], o.type_name)
        window = _Window(writer, frame_id, out_names)
        done = 0
        total = sum(reader.topics()[present[t]][1] for t in inputs)
        name_of = {present[t]: t for t in inputs}  # stored topic → the contract's name
        decode_value = cdr.decode_value
        try:
            for topic, type_name, log_ns, data in reader.raw_messages(name_of):
                name = name_of[topic]
                counts[name] += 1
                done += 1
                if progress is not None and done % 10_000 == 0:
                    progress(done, total)
                if fits.get(name) != len(data):
                    why = payload_misfit(topic, type_name, data)
                    if why is not None:
                        raise BagError(f"{bag}: {why}")
                    fits[name] = len(data)
                window.add_input(topic, log_ns, data)
                fast = decode_value(type_name, data)
                value, stamp = fast if fast is not None else _decode(reader, topic, name, type_name, data)
                if not stamp:  # None: the type has no header; 0: unstamped, the node uses its clock
                    if stamp == 0:
                        unstamped[name] += 1
                    stamp = log_ns
                if name != "wheel/force":
                    handlers[name](value)
                    continue
                sample = model.on_force(stamp, value)
                if sample is None:
                    continue
                t_first = stamp if t_first is None else t_first
                t_last = stamp
                k = counts[name] - 1
                publish_sample, publish_tire = schedule(stamp)
                if publish_sample:
                    window.samples.append(sample)
                    n_out += 1
                if publish_tire:
                    window.tire.append(sample)
                if k % every == 0:
                    trace["t"].append(stamp * 1e-9)
                    trace["x1"].append(sample.x1)
                    trace["x2"].append(sample.x2)
                    trace["tire_stiffness"].append(sample.tire_stiffness)
                    trace["tire_temperature_c"].append(sample.tire_temperature_c)
        finally:
            window.write()  # what was read before an error is written too
    duration = 0.0 if t_first is None else (t_last - t_first) * 1e-9
    unstamped = {t: n for t, n in unstamped.items() if n}
    warnings += [f"{present[t]}: {n} of {counts[t]} messages had header.stamp 0 (unstamped): their log time "
                 "is used as their time, as the node uses its clock" for t, n in unstamped.items()]
    return ReplayResult(counts, n_out, dict(model.counters), duration, time.perf_counter() - t_wall,
                        list(reader.warnings) + warnings, trace, unstamped, wrong_type)


class _Window:
    """The messages of the last stretch of the bag, written to the output bag as one block.

    The inputs are copied as they came, in runs of one topic, so that messages with the same log
    time keep their order (a temperature logged with the first force must still come first when
    the output bag is replayed again). The outputs are encoded for the whole window at once
    (:class:`~tire_start_ros.runtime.output_columns.ColumnEncoder`), the same bytes as the
    node's per-message encoders, and each carries its sample's stamp as log time. A window is
    written after ``WINDOW_MESSAGES`` inputs or a quarter of the writer's chunk interval of log
    time, so the chunks close as the per-message writer would close them.
    """

    def __init__(self, writer: BagWriter, frame_id: str, out_names: dict[str, str]) -> None:
        self.writer = writer
        self.out_names = out_names
        self.span_ns = writer.chunk_interval_ns // 4
        self.encoders = {o.topic: _encoder(o, frame_id) for o in OUTPUTS}
        self.runs: list[tuple[str, list[int], list[bytes]]] = []  # (topic, log times, payloads)
        self.samples: list[SampleOutput] = []  # publish the per-sample topics
        self.tire: list[SampleOutput] = []  # publish the tire topics
        self.count = 0
        self.first_ns = 0

    def add_input(self, topic: str, log_ns: int, data: bytes) -> None:
        if self.count and (self.count >= WINDOW_MESSAGES or abs(log_ns - self.first_ns) >= self.span_ns):
            self.write()
        if not self.count:
            self.first_ns = log_ns
        self.count += 1
        if not self.runs or self.runs[-1][0] != topic:
            self.runs.append((topic, [], []))
        _, times, payloads = self.runs[-1]
        times.append(log_ns)
        payloads.append(data)

    def write(self) -> None:
        groups: list[tuple[str, Any, Any]] = list(self.runs)
        for o in OUTPUTS:
            samples = self.samples if o.schedule == SAMPLE else self.tire
            if samples:
                groups.append((self.out_names[o.topic], [s.stamp_ns for s in samples],
                               self.encoders[o.topic](samples)))
        self.writer.write_block(groups)
        self.runs, self.samples, self.tire, self.count = [], [], [], 0


def _encoder(topic: OutputTopic, frame_id: str) -> Callable[[list[SampleOutput]], Any]:
    """Rows of the topic's CDR for a list of samples; message by message where no column layout fits."""
    try:
        return ColumnEncoder(topic, frame_id).rows
    except ValueError:
        head = cdr.header_bytes
        return lambda samples: [topic.encode(s, head(s.stamp_ns, frame_id), frame_id) for s in samples]


def _wrong_types(reader: BagReader, present: dict[str, str]) -> dict[str, str]:
    """Input topic → its stored type, for the inputs stored with another type than the contract's."""
    out: dict[str, str] = {}
    types = reader.topics()
    for t, want in INPUT_TOPICS.items():
        if t not in present:
            continue
        stored = types[present[t]][0]
        try:
            same = full_type(stored) == want
        except (SchemaError, ValueError):  # no type, or not pkg/Name
            same = False
        if not same:
            out[t] = stored
    return out


def _stored_as(present: dict[str, str], wrong_type: dict[str, str], topic: str) -> str:
    return (f"{present[topic]} is stored as {wrong_type[topic] or 'a channel without a type'}, not the "
            f"contract's {INPUT_TOPICS[topic]}")


def _decode(reader: BagReader, stored: str, topic: str, type_name: str,
            data: bytes) -> tuple[float, int | None]:
    """(value, header.stamp in ns, None for a type without a header) of a message that is not in
    the contract's plain little-endian layout (``cdr.decode_value`` reads those): through the
    reader's decoder (the bag's schema, else the installed definition), so a ROS-free install
    replays it too."""
    msg = reader.decode(stored, type_name, data)
    return message_value(topic, msg), stamp_ns(msg)


def plot_replay(result: ReplayResult, path: Path, title: str = "") -> Path:
    """x1, x2, tire stiffness c1 and tire temperature over the replay."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = {k: np.asarray(v) for k, v in result.trace.items()}
    t = tr["t"] - tr["t"][0] if len(tr["t"]) else tr["t"]
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    axes[0].plot(t, tr["x1"] * 1e3, lw=0.6, color="red")
    axes[0].set_ylabel("x1 wheel [mm]")
    axes[1].plot(t, tr["x2"] * 1e3, lw=0.6, color="blue")
    axes[1].set_ylabel("x2 body [mm]")
    axes[2].plot(t, tr["tire_stiffness"] / 1e6, color="black")
    axes[2].set_ylabel("c1 [MN/m]")
    axes[3].plot(t, tr["tire_temperature_c"], color="darkorange")
    axes[3].set_ylabel("tire temperature [°C]")
    axes[3].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
