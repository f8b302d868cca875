"""ROS 2 message objects of the contract's types: the installed classes, one float sample as a
message, and a message object as the bag's canonical CDR bytes.

The ROS side of what :mod:`tire_start_ros.bags` does with bytes only (the bag layer runs without
ROS): the live commands (``play``, ``record``), the tests and the benchmarks use it.
"""

from __future__ import annotations

import functools
import importlib
from typing import Any

from rclpy.serialization import serialize_message

from tire_start_ros.bags.cdr import canonical_cdr
from tire_start_ros.bags.schemas import SchemaError, split_type
from tire_start_ros.bags.topics import DIAGNOSTICS, FLOAT64, JOINT_STATE, TEMPERATURE, WRENCH, topic_type


@functools.cache
def message_class(type_name: str) -> Any:
    """The installed Python class for ``pkg/msg/Type`` (SchemaError if not installed)."""
    pkg, name = split_type(type_name)
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise SchemaError(f"message type {type_name} is not installed") from None


def type_name_of(msg: Any) -> str:
    """``pkg/msg/Type`` of an installed message object (its class lives in ``pkg.msg._type``)."""
    cls = type(msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def message_cdr(msg: Any) -> bytes:
    """A message object as the CDR bytes a bag stores: rclpy's serialisation, padding zeroed."""
    return canonical_cdr(type_name_of(msg), serialize_message(msg))


def make_message(topic: str, value: float, stamp_ns: int, frame_id: str = "") -> Any:
    """The message for one float sample on a contract topic; header.stamp = stamp_ns if it has one."""
    type_name = topic_type(topic)
    if type_name in (DIAGNOSTICS, JOINT_STATE):
        raise ValueError(f"{topic}: a {type_name.rsplit('/', 1)[-1]} does not carry one value")
    msg = message_class(type_name)()
    value = float(value)
    if type_name == FLOAT64:
        msg.data = value
        return msg
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.header.frame_id = frame_id
    if type_name == WRENCH:
        msg.wrench.force.z = value
    elif type_name == TEMPERATURE:
        msg.temperature = value
    else:
        msg.fluid_pressure = value
    return msg
