"""The outputs encoded for many samples at once (runtime/output_columns.py) and written as one block
(BagWriter.write_block): the same bytes and records as message by message, read back by mcap
(CRCs checked) and rosbags."""

from __future__ import annotations

import dataclasses
import random
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from tire_start_ros.bags import cdr
from tire_start_ros.bags.writer import BagWriter
from tire_start_ros.runtime.output_columns import ColumnEncoder
from tire_start_ros.runtime.outputs import OUTPUTS, OutputTopic, sample_cdr, tire_cdr
from tire_start_ros.runtime.realtime import SampleOutput

FIELDS = [f.name for f in dataclasses.fields(SampleOutput) if f.name != "stamp_ns"]


def _samples(n: int, seed: int) -> list[SampleOutput]:
    rng = random.Random(seed)
    return [SampleOutput(stamp_ns=rng.randrange(-2**31 * 10**9, 2**31 * 10**9),
                         **{f: rng.uniform(-1e6, 1e6) * rng.choice((1.0, 1e-9)) for f in FIELDS})
            for _ in range(n)]


@pytest.mark.parametrize("frame_id", ["", "a", "ab", "abc", "abcd", "corner_fl", "ümlaut_frame", "x" * 13])
def test_rows_are_the_per_message_bytes(frame_id):
    samples = _samples(300, len(frame_id))
    per_message = [dict(sample_cdr(s, frame_id) + tire_cdr(s, frame_id)) for s in samples]
    for topic in OUTPUTS:
        rows = ColumnEncoder(topic, frame_id).rows(samples)
        assert rows.dtype == np.uint8 and rows.shape[0] == len(samples)
        assert [bytes(r) for r in rows] == [m[topic.topic] for m in per_message], topic.topic


def test_every_field_lands_in_its_own_place():
    """A column written into the wrong offset would still give equal bytes for equal values: give
    each field a value of its own."""
    base = {f: float(k + 1) for k, f in enumerate(FIELDS)}
    samples = [SampleOutput(stamp_ns=5 * 10**9 + k, **{f: v + 0.25 * k for f, v in base.items()})
               for k in range(4)]
    for topic in OUTPUTS:
        rows = ColumnEncoder(topic, "f").rows(samples)
        assert [bytes(r) for r in rows] == [dict(sample_cdr(s, "f") + tire_cdr(s, "f"))[topic.topic]
                                            for s in samples]


def test_a_layout_without_its_field_is_refused():
    """An encoder that does not carry a field it names: no silent template, the caller falls back."""
    x1 = next(o for o in OUTPUTS if o.topic == "suspension/x1")
    broken = OutputTopic(x1.topic, ("x1",), x1.schedule, lambda out, head, frame: cdr.float64(0.0))
    with pytest.raises(ValueError, match="cannot locate x1"):
        ColumnEncoder(broken, "")


def test_a_stamp_past_int32_seconds_is_refused():
    wrench = next(o for o in OUTPUTS if o.topic == "suspension/tire_wrench")
    late = SampleOutput(stamp_ns=2**31 * 10**9, **dict.fromkeys(FIELDS, 1.0))
    with pytest.raises(ValueError, match="int32"):
        ColumnEncoder(wrench, "").rows([late])


def _records(bag: Path) -> dict[str, list[tuple[int, int, int, bytes]]]:
    """topic → (sequence, log time, publish time, data) in file order, CRCs checked."""
    out: dict[str, list[tuple[int, int, int, bytes]]] = {}
    with open(bag / f"{bag.name}_0.mcap", "rb") as fh:
        for _, ch, m in make_reader(fh, validate_crcs=True).iter_messages(log_time_order=False):
            out.setdefault(ch.topic, []).append((m.sequence, m.log_time, m.publish_time, m.data))
    return out


def _file_order(bag: Path) -> list[int]:
    with open(bag / f"{bag.name}_0.mcap", "rb") as fh:
        return [m.log_time for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]


def test_a_block_writes_what_message_by_message_writes(tmp_path):
    """Fixed-size rows and variable-size bytes, several blocks, times interleaved and tied: the
    same records per topic as write() in log-time order, the file in log-time order."""
    rng = np.random.default_rng(3)
    blocks = []
    t = 1_000_000_000
    for _ in range(12):
        n = int(rng.integers(1, 400))
        a_times = t + np.sort(rng.integers(0, 200_000_000, n))
        a_rows = rng.integers(0, 256, (n, 12), dtype=np.uint8)
        m = int(rng.integers(0, 50))
        b_times = t + np.sort(rng.integers(0, 200_000_000, m))
        b_times[: m // 3] = a_times[0]  # ties with the other topic
        b_data = [bytes(rng.integers(0, 256, int(rng.integers(4, 40)), dtype=np.uint8)) for _ in range(m)]
        blocks.append([("a", a_times, a_rows), ("/b", b_times, b_data)])
        t += 150_000_000
    with BagWriter(tmp_path / "block", wall_clock=False, chunk_size=20_000) as w:
        w.add_topic("a", "std_msgs/msg/Float64")
        w.add_topic("b", "std_msgs/msg/Float64")
        for block in blocks:
            w.write_block(block)
        counts = w.counts
    with BagWriter(tmp_path / "one", wall_clock=False, chunk_size=20_000) as w:
        w.add_topic("a", "std_msgs/msg/Float64")
        w.add_topic("b", "std_msgs/msg/Float64")
        for block in blocks:
            msgs = [(int(tt), k, topic, bytes(d)) for k, (topic, times, datas) in enumerate(block)
                    for tt, d in zip(times, datas, strict=True)]
            for tt, _, topic, d in sorted(msgs, key=lambda m: (m[0], m[1])):
                w.write(topic, d, tt)
    assert _records(tmp_path / "block") == _records(tmp_path / "one")
    assert counts == {"/a": sum(len(b[0][1]) for b in blocks), "/b": sum(len(b[1][1]) for b in blocks)}
    order = _file_order(tmp_path / "block")  # each block is one run of the file, in log-time order
    assert len(order) == sum(counts.values())
    start = 0
    for block in blocks:
        run = order[start:start + len(block[0][1]) + len(block[1][1])]
        assert run == sorted(int(t) for _, times, _ in block for t in times)
        start += len(run)
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "block") as r:
        got = [(c.topic, t, d) for c, t, d in r.messages()]
    assert len(got) == sum(counts.values()) and [t for _, t, _ in got] == sorted(t for _, t, _ in got)


def test_blocks_close_chunks_by_log_time(tmp_path):
    """A block that would stretch the open chunk past the interval starts a new one; a block that
    spans more than the interval is a chunk of its own."""
    row = np.zeros((1, 12), dtype=np.uint8)
    with BagWriter(tmp_path / "bag", wall_clock=False, chunk_interval_s=1.0) as w:
        w.add_topic("a", "std_msgs/msg/Float64")
        for t in (0.0, 0.4, 0.8, 1.2, 1.6):  # 0.0-0.8 one chunk, 1.2-1.6 the next
            w.write_block([("a", [int((10 + t) * 1e9)], row)])
        w.write_block([("a", [int(20e9), int(23e9)], np.zeros((2, 12), dtype=np.uint8))])
        w.write_block([("a", [int(23.5e9)], row)])
    with open(tmp_path / "bag" / "bag_0.mcap", "rb") as fh:
        chunks = sorted((c.message_start_time, c.message_end_time)
                        for c in make_reader(fh).get_summary().chunk_indexes)
    assert chunks == [(int(10e9), int(10.8e9)), (int(11.2e9), int(11.6e9)), (int(20e9), int(23e9)),
                      (int(23.5e9), int(23.5e9))]


def test_bad_blocks_are_refused_with_the_topic_named(tmp_path):
    with BagWriter(tmp_path / "bag", wall_clock=False) as w:
        w.add_topic("a", "std_msgs/msg/Float64")
        with pytest.raises(ValueError, match="topic c was not added"):
            w.write_block([("c", [1], [b"x"])])
        with pytest.raises(ValueError, match="a: payload rows"):
            w.write_block([("a", [1, 2], np.zeros((3, 12), dtype=np.uint8))])
        with pytest.raises(ValueError, match="a: 1 payloads for 2 log times"):
            w.write_block([("a", [1, 2], [b"x"])])
        w.write_block([("a", [5], [cdr.float64(1.0)])])
    assert _records(tmp_path / "bag") == {"/a": [(0, 5, 5, cdr.float64(1.0))]}


def test_empty_payloads_and_a_lone_message_are_records_too(tmp_path):
    with BagWriter(tmp_path / "bag", wall_clock=False) as w:
        w.add_topic("a", "std_msgs/msg/Float64")
        w.write_block([("a", [3, 1, 2], [b"", b"xyz", b""])])
        w.write_block([("a", [7], [b"q"])])
        w.write_block([("a", [], [])])
    assert _records(tmp_path / "bag") == {"/a": [(0, 3, 3, b""), (1, 1, 1, b"xyz"), (2, 2, 2, b""),
                                                 (3, 7, 7, b"q")]}  # one group keeps its order


def test_a_group_that_goes_back_in_time_keeps_its_order(tmp_path):
    """Outputs stamped after a clock reset: the group is merged by its running maximum, so its own
    records keep the order given (sequence numbers rise in the file) and the other group's records
    still interleave by log time."""
    row = np.zeros((1, 12), dtype=np.uint8)
    back = [10, 20, 30, 5, 6, 40]
    with BagWriter(tmp_path / "bag", wall_clock=False) as w:
        w.add_topic("a", "std_msgs/msg/Float64")
        w.add_topic("b", "std_msgs/msg/Float64")
        w.write_block([("a", back, np.repeat(row, len(back), axis=0)), ("b", [1, 25, 35], [b"x"] * 3)])
    records = _records(tmp_path / "bag")
    assert [(s, t) for s, t, _, _ in records["/a"]] == list(enumerate(back))
    assert _file_order(tmp_path / "bag") == [1, 10, 20, 25, 30, 5, 6, 35, 40]


def test_negative_log_times_are_refused_by_name(tmp_path):
    with BagWriter(tmp_path / "bag", wall_clock=False) as w:
        w.add_topic("a", "std_msgs/msg/Float64")
        with pytest.raises(ValueError, match="a: log time -3 ns is negative"):
            w.write_block([("a", [5, -3], [b"x", b"y"])])
        with pytest.raises(ValueError, match="a: log time -1 ns is negative"):
            w.write("a", b"x", -1)
        with pytest.raises(ValueError, match="log time -1 ns is negative"):
            w.write_many([("a", b"x")], -1)
        w.write("a", b"ok", 7)
    assert _records(tmp_path / "bag") == {"/a": [(0, 7, 7, b"ok")]}
