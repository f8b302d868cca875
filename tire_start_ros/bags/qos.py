"""``offered_qos_profiles`` as rosbag2 Jazzy (metadata version 9) writes it.

All nine fields: history, depth, reliability, durability, deadline {sec, nsec}, lifespan,
liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions. The MCAP channel metadata
holds it as a YAML string; metadata.yaml holds the same list as YAML.
"""

from __future__ import annotations

from typing import Any

import yaml

FIELDS = ("history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
          "liveliness_lease_duration", "avoid_ros_namespace_conventions")
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")

DEFAULT_QOS: dict[str, Any] = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": 0,  # ns; 0 = the RMW default (no deadline)
    "lifespan": 0,
    "liveliness": "automatic",
    "liveliness_lease_duration": 0,
    "avoid_ros_namespace_conventions": False,
}


def _duration(value: Any) -> dict[str, int]:
    if isinstance(value, dict):
        return {"sec": int(value.get("sec", 0)), "nsec": int(value.get("nsec", 0))}
    ns = getattr(value, "nanoseconds", value)  # rclpy Duration or plain ns
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _policy(value: Any) -> str:
    name = getattr(value, "name", value)  # rclpy enum or plain string
    return str(name).lower()


def qos_dict(qos: Any = None, **overrides: Any) -> dict[str, Any]:
    """One profile as a dict in rosbag2's field order, from an rclpy QoSProfile, a dict or None."""
    if qos is None:
        src = dict(DEFAULT_QOS)
    elif isinstance(qos, dict):
        src = {**DEFAULT_QOS, **qos}
    else:
        src = {f: getattr(qos, f) for f in FIELDS}
    src.update(overrides)
    out: dict[str, Any] = {}
    for f in FIELDS:
        v = src[f]
        if f in _DURATIONS:
            out[f] = _duration(v)
        elif f == "depth":
            out[f] = int(v)
        elif f == "avoid_ros_namespace_conventions":
            out[f] = bool(v)
        else:
            out[f] = _policy(v)
    return out


def qos_profiles(qos: Any = None) -> list[dict[str, Any]]:
    """The list stored under ``offered_qos_profiles`` (one profile, or several if a list is given)."""
    if isinstance(qos, (list, tuple)):
        return [qos_dict(q) for q in qos]
    return [qos_dict(qos)]


def qos_profiles_yaml(qos: Any = None) -> str:
    """The YAML string stored in the MCAP channel metadata ``offered_qos_profiles``."""
    return yaml.safe_dump(qos_profiles(qos), sort_keys=False, default_flow_style=False).rstrip("\n")


def parse_qos_profiles(value: Any) -> list[dict[str, Any]]:
    """The profiles from a YAML string (channel metadata, older metadata.yaml) or a list."""
    if isinstance(value, str):
        value = yaml.safe_load(value) if value.strip() else []
    return list(value or [])
