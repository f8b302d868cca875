"""The node's fast path (issue 15) reads and writes exactly what rclpy would.

- node.fastpath parses the CDR of the inputs as rclpy.serialization.deserialize_message does,
  for many random values, stamps and frame ids; other encodings return None (rclpy then reads them);
- SamplePacker packs the per-sample outputs byte for byte as runtime.outputs.sample_cdr does, and
  rclpy reads back the values it packed;
- the model's fast SampleOutput equals the dataclass built by its constructor;
- the per-sample path of a live node (in process) makes no reference cycles, which the node's
  scheduled collector relies on; and the collector keeps collecting what is garbage.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import random
import struct

import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState, Temperature  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from tire_start_ros.node.fastpath import (  # noqa: E402
    SamplePacker,
    float64_value,
    temperature_value,
    wrench_force_z,
)
from tire_start_ros.runtime.outputs import OUTPUT_TABLE, sample_cdr  # noqa: E402
from tire_start_ros.runtime.realtime import RealtimeSuspension, SampleOutput  # noqa: E402

RNG = random.Random(15)
FRAMES = ("", "a", "ab", "abc", "abcd", "abcde", "abcdefg", "front_left_wheel", "x" * 13, "rädchen")


def _value() -> float:
    kind = RNG.random()
    if kind < 0.05:
        return RNG.choice([0.0, -0.0, math.inf, -math.inf, 5e-324, 1.7976931348623157e308])
    return RNG.uniform(-1.0, 1.0) * 10 ** RNG.uniform(-12, 12)


def _stamp() -> tuple[int, int]:
    return RNG.randrange(0, 2**31), RNG.randrange(0, 1_000_000_000)


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def test_wrench_stamped_fields_as_rclpy_reads_them():
    for _ in range(2000):
        msg = WrenchStamped()
        sec, nsec = _stamp()
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        msg.header.frame_id = RNG.choice(FRAMES)
        w = msg.wrench
        w.force.x, w.force.y, w.force.z = _value(), _value(), _value()
        w.torque.x, w.torque.y, w.torque.z = _value(), _value(), _value()
        data = serialize_message(msg)
        back = deserialize_message(data, WrenchStamped)
        stamp, force_z = wrench_force_z(data)
        assert stamp == back.header.stamp.sec * 1_000_000_000 + back.header.stamp.nanosec
        assert _same(force_z, back.wrench.force.z)
    nan = WrenchStamped()
    nan.wrench.force.z = math.nan
    assert math.isnan(wrench_force_z(serialize_message(nan))[1])  # the model refuses it, counted


def test_temperature_and_float64_as_rclpy_reads_them():
    for _ in range(2000):
        msg = Temperature(temperature=_value(), variance=_value())
        msg.header.stamp.sec, msg.header.stamp.nanosec = _stamp()
        msg.header.frame_id = RNG.choice(FRAMES)
        data = serialize_message(msg)
        assert _same(temperature_value(data), deserialize_message(data, Temperature).temperature)
        f = Float64(data=_value())
        data = serialize_message(f)
        assert _same(float64_value(data), deserialize_message(data, Float64).data)


def test_other_encodings_are_left_to_rclpy():
    data = serialize_message(WrenchStamped())
    big_endian = b"\x00\x00" + data[2:]
    xcdr2 = b"\x00\x07" + data[2:]
    for bad in (big_endian, xcdr2, data[:20], b"", b"\x00\x01\x00\x00"):
        assert wrench_force_z(bad) is None
    assert temperature_value(serialize_message(Temperature())[:20]) is None
    assert float64_value(b"\x00\x01\x00\x00\x00") is None
    assert float64_value(b"\x00\x00" + serialize_message(Float64(data=1.0))[2:]) is None


def _random_output(stamp_ns: int) -> SampleOutput:
    names = [f.name for f in dataclasses.fields(SampleOutput) if f.name != "stamp_ns"]
    return SampleOutput(stamp_ns=stamp_ns, **{n: _value() for n in names})


def test_packed_outputs_are_the_bytes_of_sample_cdr_and_rclpy_reads_the_values():
    for frame in FRAMES:
        pack = SamplePacker(frame)
        for _ in range(300):
            sec, nsec = _stamp()
            out = _random_output(sec * 1_000_000_000 + nsec)
            packed = pack(out)
            assert packed == sample_cdr(out, frame)
            got = dict(packed)
            assert _same(deserialize_message(got["suspension/x1"], Float64).data, out.x1)
            assert _same(deserialize_message(got["suspension/x2"], Float64).data, out.x2)
            wrench = deserialize_message(got["suspension/tire_wrench"], WrenchStamped)
            assert wrench.header.frame_id == frame
            assert (wrench.header.stamp.sec, wrench.header.stamp.nanosec) == (sec, nsec)
            assert _same(wrench.wrench.force.z, out.tire_force)
            assert _same(deserialize_message(got["suspension/strut_wrench"], WrenchStamped).wrench.force.z,
                         out.strut_force)
            state = deserialize_message(got["suspension/state"], JointState)
            assert list(state.name) == ["wheel", "body"] and state.header.frame_id == frame
            for field, pair in ((state.position, (out.x1, out.x2)), (state.velocity, (out.v1, out.v2)),
                                (state.effort, (out.tire_force, out.strut_force))):
                assert all(_same(a, b) for a, b in zip(field, pair, strict=True))


def test_packer_covers_every_per_sample_topic_of_the_table():
    assert [t for t, _ in SamplePacker("f").encoders] == [t for t, _ in sample_cdr(_random_output(1), "f")]
    assert all(OUTPUT_TABLE[t].schedule == "sample" for t, _ in SamplePacker("").encoders)


def test_fast_sample_output_equals_the_dataclass():
    model = RealtimeSuspension()
    model.on_ambient_temperature(-30.0)
    for k in range(50):
        out = model.on_force(10**10 + k * 1_000_000, 100.0 * k)
    rebuilt = SampleOutput(**{f.name: getattr(out, f.name) for f in dataclasses.fields(SampleOutput)})
    assert type(out) is SampleOutput and out == rebuilt and hash(out) == hash(rebuilt)
    assert dataclasses.asdict(out) == dataclasses.asdict(rebuilt)
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.x1 = 0.0  # type: ignore[misc]


def test_model_still_refuses_non_numbers_and_non_finite_forces():
    model = RealtimeSuspension()
    for bad in ("1.0", None, math.nan, math.inf, 2e7):
        assert model.on_force(10**10, bad) is None  # type: ignore[arg-type]
    assert model.counters["non_finite"] == 4 and model.counters["value_out_of_range"] == 1
    assert model.on_force(10**10, 5) is not None  # an int is a number


@pytest.mark.usefixtures("ros_context")
def test_per_sample_path_makes_no_reference_cycles():
    from node_helpers import Harness

    from tire_start_ros.config.params_file import load_params_file

    h = Harness({**load_params_file("adverse")})
    try:
        h.temperature(-30.0)
        h.wait(lambda: h.node.model.ambient_c == -30.0, what="temperature")
        h.forces([(10**10 + k * 1_000_000, 500.0) for k in range(200)])  # warm every cache
        h.settle_outputs(200)
        gc.collect()
        gc.disable()
        try:
            before = len(gc.get_objects(generation=0))
            for k in range(200, 1200):
                h.node._on_force(_wrench_cdr(10**10 + k * 1_000_000, 500.0))  # noqa: SLF001
            assert h.node.accepted == 1200
            garbage = gc.collect()
        finally:
            gc.enable()
        # Nothing per sample is cyclic garbage (rclpy's own objects of 1000 publishes included).
        assert garbage < 50, f"{garbage} objects in reference cycles after 1000 samples"
        assert len(gc.get_objects(generation=0)) - before < 1000
    finally:
        h.close()


def _wrench_cdr(stamp_ns: int, force_z: float) -> bytes:
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return struct.pack("<4siII1s3x6d", b"\x00\x01\x00\x00", sec, nsec, 1, b"\x00",
                       0.0, 0.0, force_z, 0.0, 0.0, 0.0)


def test_scheduled_collector_collects_and_freezes_on_its_period():
    from tire_start_ros.node.suspension_node import ScheduledCollector

    collector = ScheduledCollector(period_s=0.0)
    try:
        assert not gc.isenabled()

        class Cycle:
            pass

        a, b = Cycle(), Cycle()
        a.other, b.other = b, a
        del a, b
        frozen = gc.get_freeze_count()
        collector()
        assert collector.passes == 1
        assert not any(type(o) is Cycle for o in gc.get_objects())  # the cycle was collected
        assert gc.get_freeze_count() >= frozen  # survivors frozen, out of later passes
    finally:
        collector.close()
    assert gc.isenabled() and gc.get_freeze_count() == 0
