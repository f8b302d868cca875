"""Which bags a fleet run covers, and what identifies each: its content hash.

BAGS arguments (``tire-start fleet diagnose BAGS...``) are rosbag2 directories (a ``metadata.yaml``
or ``.mcap`` files inside), bare ``.mcap`` files, folders searched recursively for those, or glob
patterns (``'runs/**/*.mcap'``, expanded here so a quoted pattern works the same as the shell's; an
``.mcap`` file inside a rosbag2 directory stands for that directory, so each bag is named once).
The content hash is the sha256 of the bag's MCAP files (their bytes, in name order), so a bag that is
moved or renamed, or copied out of its rosbag2 directory, is still the same bag, and a changed byte
is a new one.
"""

from __future__ import annotations

import functools
import glob
import hashlib
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from tire_start_ros.bags.reader import ZSTD_MCAP_SUFFIXES
from tire_start_ros.bags.topics import TOPIC_TYPES

READ_BLOCK = 1 << 20


@dataclass(frozen=True)
class BagPath:
    """One bag found: its path (a directory or an ``.mcap`` file) and its size in bytes."""

    path: Path
    size_bytes: int
    mtime_ns: int


def is_bag_dir(path: Path) -> bool:
    """A rosbag2 directory: ``metadata.yaml`` inside, or (a recorder killed before writing it) only
    ``NAME_<n>.mcap`` files named after the directory. Other loose ``.mcap`` files are bags each."""
    if not path.is_dir():
        return False
    if (path / "metadata.yaml").is_file():
        return True
    mcaps = [p.name for p in path.iterdir() if is_mcap_name(p.name)]
    return bool(mcaps) and all(_is_split_file(n, path.name) for n in mcaps)


def _is_split_file(name: str, bag: str) -> bool:
    """rosbag2's split file ``BAG_<n>.mcap`` (or its zstd form): ``loose_clean.mcap`` in a folder
    ``loose`` is a bag of its own, not part of one."""
    suffixes = "|".join(re.escape(s) for s in MCAP_SUFFIXES)
    return re.fullmatch(rf"{re.escape(bag)}_\d+(?:{suffixes})", name) is not None


MCAP_SUFFIXES = (".mcap", *ZSTD_MCAP_SUFFIXES)


def is_mcap_name(name: str) -> bool:
    return name.endswith(MCAP_SUFFIXES)


def bag_files(path: Path) -> list[Path]:
    """The files that make up a bag (a directory's regular files, or the one file), in name order."""
    if path.is_dir():
        return sorted(p for p in path.iterdir() if p.is_file())
    return [path]


def _search(folder: Path) -> Iterable[Path]:
    """Bags under ``folder``: a bag directory is taken whole (its .mcap files are not bags of their
    own); elsewhere every ``.mcap`` file is a bag."""
    for root, dirs, files in os.walk(folder):
        here = Path(root)
        if is_bag_dir(here):
            dirs.clear()
            yield here
            continue
        dirs.sort()
        for name in sorted(files):
            if is_mcap_name(name):
                yield here / name


def find_bags(args: Sequence[str | os.PathLike[str]]) -> tuple[list[BagPath], list[str]]:
    """The bags the arguments name, each once (sorted by path), and one message per argument that
    names nothing (a missing path, a glob without matches, a file that is not ``.mcap``)."""
    found: dict[Path, None] = {}
    problems: list[str] = []

    @functools.cache
    def in_bag_dir(folder: Path) -> bool:  # once per folder: a glob may match thousands of its files
        return is_bag_dir(folder)

    for arg in args:
        text = os.fspath(arg)
        if glob.has_magic(text):
            matches = [Path(m) for m in sorted(glob.glob(text, recursive=True))]
            if not matches:
                problems.append(f"{text}: no file matches this pattern")
        else:
            matches = [Path(text)]
        for p in matches:
            if is_bag_dir(p):
                found[p.resolve()] = None
            elif p.is_dir():
                inside = list(_search(p))
                if not inside and not glob.has_magic(text):
                    problems.append(f"{p}: a folder with no bag in it")
                found.update((b.resolve(), None) for b in inside)
            elif p.is_file():
                if is_mcap_name(p.name):  # a file inside a rosbag2 directory stands for the directory
                    found[(p.parent if in_bag_dir(p.parent) else p).resolve()] = None
                elif not glob.has_magic(text):
                    problems.append(f"{p}: neither a bag directory nor an .mcap file")
            elif not glob.has_magic(text):
                problems.append(f"{p}: no such file or directory")
    bags = []
    for p in sorted(found):
        files = bag_files(p)
        stats = [f.stat() for f in files]
        bags.append(BagPath(p, sum(s.st_size for s in stats), max((s.st_mtime_ns for s in stats), default=0)))
    return bags, problems


def content_hash(path: Path) -> str:
    """sha256 over the bag's recorded data: its MCAP files' bytes in name order, each after its
    length (a directory with no MCAP file: all its files). Not the names nor ``metadata.yaml``
    (rosbag2's index of the same messages): a bare ``.mcap`` copied out of its rosbag2 directory is
    the same recording (found from outside: it was diagnosed twice and counted twice)."""
    files = bag_files(path)
    data = [f for f in files if is_mcap_name(f.name)] or files
    h = hashlib.sha256()
    for f in data:
        h.update(f.stat().st_size.to_bytes(8, "little"))
        with open(f, "rb") as fh:
            while block := fh.read(READ_BLOCK):
                h.update(block)
    return h.hexdigest()


# The contract's topic names (§2), longest first, to find the namespace a bag's topics live under.
_KNOWN = sorted(TOPIC_TYPES, key=len, reverse=True)
# The launch file's corner namespaces, and the short forms stacks use as often (found from outside:
# /fl ... /rr counted one car as four vehicles).
CORNERS = ("front_left", "front_right", "rear_left", "rear_right", "fl", "fr", "rl", "rr", "lf", "rf", "lr")


def topic_namespace(topics: Iterable[str]) -> str | None:
    """``/front_left/measured/x1`` → ``front_left``: the prefix before the contract's topic names.

    The prefix of the measured or input topics (most common one); None when they are at the root."""
    counts: dict[str, int] = {}
    for t in topics:
        name = t.strip("/")
        for key in _KNOWN:
            if name == key:
                counts[""] = counts.get("", 0) + 1
                break
            if name.endswith("/" + key):
                ns = name[: -len(key) - 1]
                counts[ns] = counts.get(ns, 0) + 1
                break
    if not counts:
        return None
    best = max(sorted(counts), key=lambda k: counts[k])
    return best or None


def corners(topics: Iterable[str], defining: Sequence[str]) -> list[str]:
    """The namespaces ("" for the root) that hold one of the ``defining`` topics (a corner's own
    measurement or output, not the car's shared ambient or speed), sorted: a whole car's bag
    (``/front_left/measured/x1`` ... ``/rear_right/measured/x1``) has four, a corner's bag one."""
    found = set()
    for t in topics:
        name = t.strip("/")
        for key in defining:
            if name == key:
                found.add("")
            elif name.endswith("/" + key):
                found.add(name[: -len(key) - 1])
    return sorted(found)


def vehicle_of(metadata: dict | None, namespace: str | None) -> str | None:
    """The vehicle a bag comes from: rosbag2 ``custom_data`` (``vehicle``, ``vehicle_id`` or ``car``,
    as ``ros2 bag record --custom-data vehicle=...`` writes it), else the first part of the
    namespace unless that is a wheel corner (``front_left``, ``fl``...: a corner, not a car)."""
    custom = (metadata or {}).get("custom_data") or {}
    if isinstance(custom, dict):
        for key in ("vehicle", "vehicle_id", "car"):
            if custom.get(key) not in (None, ""):
                return str(custom[key])
    if namespace:
        first = namespace.split("/")[0]
        if first.lower() not in CORNERS:
            return first
    return None
