"""Message definitions and type hashes from the installed ROS 2 interface packages (read as files).

The ``ros2msg`` schema text is built as rosbag2 Jazzy does it: the root type's ``.msg`` file, then
each dependency once, in order of first use, after a line of 80 ``=`` and ``MSG: pkg/Type``.
The RIHS01 hash comes from the installed ``<Type>.json`` type description (empty when missing).
Without ROS installed (a plain ``pip install``), the contract's types come from the copy in
:mod:`tire_start_ros.bags.msg_definitions`, so the bag is the same either way.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import re
import sys
from pathlib import Path

SEPARATOR = "=" * 80

_PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
}


class SchemaError(LookupError):
    """A message type that is not installed, or whose definition cannot be found."""


def split_type(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` → (pkg, Type)."""
    parts = type_name.strip("/").split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise SchemaError(f"not a message type name: {type_name!r} (expected pkg/msg/Type)")


def full_type(type_name: str) -> str:
    pkg, name = split_type(type_name)
    return f"{pkg}/msg/{name}"


def _prefixes(pkg: str) -> list[Path]:
    out: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory

        out.append(Path(get_package_share_directory(pkg)).parent.parent)
    except Exception:  # noqa: BLE001 - AMENT_PREFIX_PATH unset or package not indexed
        pass
    out += [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    out += [Path(sys.prefix), Path(sys.base_prefix)]
    try:  # the package's location, found without importing it (the bag layer runs without ROS)
        spec = importlib.util.find_spec(pkg)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        out += list(Path(spec.origin).resolve().parents)
    return out


@functools.cache
def _interface_file(pkg: str, name: str, suffix: str) -> Path | None:
    for prefix in _prefixes(pkg):
        p = prefix / "share" / pkg / "msg" / f"{name}{suffix}"
        if p.is_file():
            return p
    return None


def msg_text(type_name: str) -> str:
    """The installed ``.msg`` text of one type."""
    pkg, name = split_type(type_name)
    p = _interface_file(pkg, name, ".msg")
    if p is None:
        # A plain install (no ROS share directories): the copy bundled for the contract's types.
        from tire_start_ros.bags.msg_definitions import MSG_TEXTS

        text = MSG_TEXTS.get(f"{pkg}/{name}")
        if text is None:
            raise SchemaError(f"no {pkg}/msg/{name}.msg found in the installed share directories")
        return text
    return p.read_text(encoding="utf-8")


_FIELD = re.compile(r"^\s*([A-Za-z0-9_/]+)(\[[^\]]*\])?\s+[A-Za-z_]")


def _dependencies(pkg: str, text: str) -> list[str]:
    deps: list[str] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        m = _FIELD.match(line)
        if not m:
            continue
        base = m.group(1)
        if base in _PRIMITIVES or base.startswith(("string<", "wstring<")):
            continue
        if base == "Header":
            dep = "std_msgs/Header"
        elif "/" in base:
            dp, dn = split_type(base)
            dep = f"{dp}/{dn}"
        else:
            dep = f"{pkg}/{base}"
        deps.append(dep)
    return deps


@functools.cache
def schema_text(type_name: str) -> str:
    """The full concatenated ``ros2msg`` definition (dependencies appended), as rosbag2 writes it."""
    pkg, name = split_type(type_name)
    root = msg_text(type_name)
    out = root
    seen = {f"{pkg}/{name}"}
    queue = _dependencies(pkg, root)
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = msg_text(dep)
        out += f"\n{SEPARATOR}\nMSG: {dep}\n{text}"
        queue += _dependencies(split_type(dep)[0], text)
    return out


@functools.cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type description hash from the installed ``.json``, or "" when not available."""
    pkg, name = split_type(type_name)
    p = _interface_file(pkg, name, ".json")
    if p is None:
        from tire_start_ros.bags.msg_definitions import TYPE_HASHES

        return TYPE_HASHES.get(f"{pkg}/msg/{name}", "")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    for entry in doc.get("type_hashes", []):
        if entry.get("type_name") == f"{pkg}/msg/{name}":
            return str(entry.get("hash_string", ""))
    return ""
