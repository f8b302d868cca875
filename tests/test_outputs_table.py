"""The output table (runtime/outputs.py): each topic carries the SampleOutput field it names."""

from __future__ import annotations

import dataclasses

import pytest

from tire_start_ros.bags.topics import OUTPUT_TOPICS
from tire_start_ros.runtime.outputs import OUTPUTS, SAMPLE, TIRE, sample_cdr, tire_cdr
from tire_start_ros.runtime.realtime import SampleOutput


def _distinct_sample() -> SampleOutput:
    """A sample whose every float field has its own value, so a swapped field shows."""
    names = [f.name for f in dataclasses.fields(SampleOutput) if f.name != "stamp_ns"]
    return SampleOutput(stamp_ns=1_700_000_000_123_456_789, **{n: 1.5 + k for k, n in enumerate(names)})


def test_every_output_topic_is_in_the_table_once_with_the_contract_type():
    assert sorted(o.topic for o in OUTPUTS) == sorted(set(OUTPUT_TOPICS) - {"diagnostics"})
    assert all(o.type_name == OUTPUT_TOPICS[o.topic] for o in OUTPUTS)
    assert {o.schedule for o in OUTPUTS} == {SAMPLE, TIRE}


def test_each_topic_carries_the_fields_it_names():
    pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message

    from tire_start_ros.bags.topics import message_value
    from tire_start_ros.node.messages import message_class

    out = _distinct_sample()
    encoded = dict(sample_cdr(out, "corner") + tire_cdr(out, "corner"))
    assert list(encoded) == [o.topic for o in OUTPUTS if o.schedule == SAMPLE] + [
        o.topic for o in OUTPUTS if o.schedule == TIRE]
    for o in OUTPUTS:
        msg = deserialize_message(encoded[o.topic], message_class(o.type_name))
        if hasattr(msg, "header"):
            assert msg.header.frame_id == "corner", o.topic
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == out.stamp_ns, o.topic
        if len(o.fields) == 1:
            assert message_value(o.topic, msg) == getattr(out, o.fields[0]), o.topic
        else:  # suspension/state: position, velocity, effort of wheel and body
            carried = [*msg.position, *msg.velocity, *msg.effort]
            assert carried == [getattr(out, f) for f in ("x1", "x2", "v1", "v2", "tire_force", "strut_force")]
            assert sorted(o.fields) == sorted(("x1", "x2", "v1", "v2", "tire_force", "strut_force"))
