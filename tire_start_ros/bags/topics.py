"""The contract's topic → type table (§2), in one place for the node, replay, import and analysis.

Keys are the default names without the leading slash (bags store them fully qualified,
``/wheel/force``). :func:`message_value` reads the float a message carries (force.z, temperature,
fluid_pressure or data), from an installed message class or one decoded from a bag's schema
(:func:`tire_start_ros.node.messages.make_message` builds one with ROS).
"""

from __future__ import annotations

from typing import Any

FLOAT64 = "std_msgs/msg/Float64"
WRENCH = "geometry_msgs/msg/WrenchStamped"
TEMPERATURE = "sensor_msgs/msg/Temperature"
PRESSURE = "sensor_msgs/msg/FluidPressure"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
JOINT_STATE = "sensor_msgs/msg/JointState"

INPUT_TOPICS: dict[str, str] = {
    "wheel/force": WRENCH,
    "ambient/temperature": TEMPERATURE,
    "vehicle/speed": FLOAT64,
    "road/height": FLOAT64,
    "suspension/actuator_force": FLOAT64,
}
OUTPUT_TOPICS: dict[str, str] = {
    "suspension/x1": FLOAT64,
    "suspension/x2": FLOAT64,
    "suspension/tire_wrench": WRENCH,
    "suspension/strut_wrench": WRENCH,
    "suspension/state": JOINT_STATE,  # stamped x1, x2, velocities, tire and strut force per sample
    "tire/temperature": TEMPERATURE,
    "tire/pressure": PRESSURE,
    "tire/stiffness": FLOAT64,
    "tire/damping": FLOAT64,
    "diagnostics": DIAGNOSTICS,  # absolute in the node: /diagnostics
}
MEASURED_TOPICS: dict[str, str] = {
    "measured/x1": FLOAT64,
    "measured/x2": FLOAT64,
    "measured/tire_temperature": TEMPERATURE,
    "measured/tire_pressure": PRESSURE,
}
TOPIC_TYPES: dict[str, str] = {**INPUT_TOPICS, **OUTPUT_TOPICS, **MEASURED_TOPICS}
# Topics that carry one float (everything but /diagnostics and suspension/state).
VALUE_TOPICS: tuple[str, ...] = tuple(t for t, ty in TOPIC_TYPES.items()
                                      if ty not in (DIAGNOSTICS, JOINT_STATE))


def qualify(topic: str) -> str:
    """``wheel/force`` → ``/wheel/force`` (rosbag2 stores fully qualified names)."""
    return "/" + topic.strip("/")


def resolve(namespace: str | None, topic: str) -> str:
    """A topic name as a node in ``namespace`` resolves it, qualified (absolute names stay as they
    are): ``resolve("front_left", "suspension/x1")`` → ``/front_left/suspension/x1``."""
    if topic.startswith("/"):
        return qualify(topic)
    ns = (namespace or "").strip().strip("/")
    return qualify(f"{ns}/{topic}" if ns else topic)


def topic_type(topic: str) -> str:
    """The contract's type for a topic, with or without the leading slash."""
    key = topic.strip("/")
    try:
        return TOPIC_TYPES[key]
    except KeyError:
        raise KeyError(f"unknown topic {topic!r} (known: {', '.join(TOPIC_TYPES)})") from None


def message_value(topic: str, msg: Any) -> float:
    """The float a message carries: force.z, temperature, fluid_pressure or data.

    Works on installed message classes and on messages decoded from a bag's schema. ``topic`` is
    only used in the error message.
    """
    if hasattr(msg, "wrench"):
        return float(msg.wrench.force.z)
    for field in ("temperature", "fluid_pressure", "data"):
        if hasattr(msg, field):
            return float(getattr(msg, field))
    raise ValueError(f"{topic}: {type(msg).__name__} carries no single value")


def stamp_ns(msg: Any) -> int | None:
    """header.stamp in ns, or None when the message has no header."""
    header = getattr(msg, "header", None)
    if header is None:
        return None
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
