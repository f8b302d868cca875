"""rclpy QoS profiles: suspension_node's subscriptions and publishers, and a recorded profile's."""

from __future__ import annotations

from typing import Any

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)


def input_qos(kind: str, depth: int) -> QoSProfile:
    """``sensor_data`` (best effort, volatile; rclpy's profile), ``reliable`` or ``best_effort``."""
    if kind == "sensor_data":
        q = QoSProfile(depth=depth)
        q.history = qos_profile_sensor_data.history
        q.reliability = qos_profile_sensor_data.reliability
        q.durability = qos_profile_sensor_data.durability
        q.depth = depth
        return q
    rel = ReliabilityPolicy.RELIABLE if kind == "reliable" else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel,
                      durability=DurabilityPolicy.VOLATILE)


def output_qos(reliability: str, depth: int) -> QoSProfile:
    rel = ReliabilityPolicy.BEST_EFFORT if reliability == "best_effort" else ReliabilityPolicy.RELIABLE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel,
                      durability=DurabilityPolicy.VOLATILE)


def recorded_qos(profile: dict[str, Any] | None, depth: int | None = None) -> QoSProfile:
    """A QoSProfile with the reliability and durability of a recorded profile (``tire-start play``)."""
    profile = profile or {}
    rel = str(profile.get("reliability", "reliable")).lower()
    dur = str(profile.get("durability", "volatile")).lower()
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth or max(int(profile.get("depth", 10) or 10), 10),
        reliability=ReliabilityPolicy.BEST_EFFORT if rel == "best_effort" else ReliabilityPolicy.RELIABLE,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if dur == "transient_local"
                    else DurabilityPolicy.VOLATILE),
    )
