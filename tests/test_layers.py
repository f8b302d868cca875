"""The package's imports run downhill: no cycle, no import up the layer order, no ROS in the core.

Every module's imports are read with ``ast`` (imports inside functions and ``TYPE_CHECKING``
blocks included, since a lazy import is still a dependency), mapped to the package they belong
to, and checked against :data:`RANKS`, the same order the README's "Package layout" section draws.
A module may import its own package or a package of a strictly lower rank; packages of one rank
do not import each other.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "tire_start_ros"

# The layer order (README, "Package layout and `ros2 run`"). Lowest first.
RANKS: dict[str, int] = {
    "core": 0,
    "model": 1, "tire": 1, "bags": 1,
    "config": 2,
    "runtime": 3,
    "analysis": 4, "paper": 4,
    "testing": 5, "node": 5, "fleet": 5,
    "cli": 6,
}
# Packages that run without ROS 2 (a plain pip install): no rclpy, no message package.
ROS_FREE = frozenset({"core", "model", "tire", "bags", "config", "runtime", "analysis", "paper", "testing",
                      "fleet"})


def is_ros(module: str) -> bool:
    """rclpy, the rosidl/rcl/rosbag2/launch Python packages, or a message/interface package."""
    top = module.split(".")[0]
    return (top in {"rclpy", "rosbag2_py", "launch", "launch_ros", "message_filters"}
            or top.startswith(("rosidl", "rcl_", "rmw"))
            or top.endswith(("_msgs", "_interfaces", "_srvs")))


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name → file, for every ``.py`` under ``root`` (the package directory)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def imports(name: str, path: Path, known: Iterable[str]) -> list[tuple[str, int]]:
    """(imported module, line) for every import in the file, relative ones resolved.

    ``from a.b import c`` counts as an import of ``a.b.c`` when that is a module, else of ``a.b``.
    ``importlib.import_module("...")`` with a constant string counts too.
    """
    known = set(known)
    is_pkg = path.name == "__init__.py"
    out: list[tuple[str, int]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")
                anchor = anchor if is_pkg else anchor[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                out.append((sub if sub in known else base, node.lineno))
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr == "import_module" and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            out.append((node.args[0].value, node.lineno))
    return out


def package_of(module: str) -> str | None:
    """``tire_start_ros.bags.reader`` → ``bags``; the root package itself → ``""``; outside → None."""
    parts = module.split(".")
    if parts[0] != PACKAGE:
        return None
    return parts[1] if len(parts) > 1 else ""


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed graph as a node list (first == last), or None."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)) is not None:
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)) is not None:
            return found
    return None


def check(root: Path, ranks: dict[str, int] = RANKS, ros_free: frozenset[str] = ROS_FREE) -> list[str]:
    """Every breach of the layer rules in the package at ``root``, one line each (empty: none)."""
    mods = modules(root)
    problems: list[str] = []
    module_graph: dict[str, set[str]] = {m: set() for m in mods}
    package_graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        here = package_of(name)
        where = path.relative_to(root.parent)
        if here and here not in ranks:
            problems.append(f"{where}: package {here!r} has no rank in the layer table")
            continue
        for target, line in imports(name, path, mods):
            if here in ros_free and is_ros(target):
                problems.append(f"{where}:{line}: {here} must run without ROS, imports {target}")
            there = package_of(target)
            if there is None:
                continue
            if target in mods:
                module_graph[name].add(target)
            if there == "":
                if here == "":
                    problems.append(f"{where}:{line}: the root package imports {target}")
                continue  # the root (its __version__) imports nothing of the package: any layer may
            if here == "":
                problems.append(f"{where}:{line}: the root package imports {target}")
                continue
            if there == here:
                continue
            if there not in ranks:
                problems.append(f"{where}:{line}: imports {target}, whose package has no rank")
                continue
            package_graph.setdefault(here, set()).add(there)
            if ranks[there] > ranks[here]:
                problems.append(f"{where}:{line}: {here} (rank {ranks[here]}) imports {target} "
                                f"(rank {ranks[there]}): upward")
            elif ranks[there] == ranks[here]:
                problems.append(f"{where}:{line}: {here} imports {target}: sideways within rank "
                                f"{ranks[here]}")
    for graph, what in ((module_graph, "modules"), (package_graph, "packages")):
        cycle = find_cycle(graph)
        if cycle is not None:
            problems.append(f"import cycle between {what}: {' -> '.join(cycle)}")
    return list(dict.fromkeys(problems))  # ``from x import a, b``: one line, not one per name


def test_imports_run_down_the_layer_order() -> None:
    problems = check(ROOT / PACKAGE)
    assert not problems, "\n".join(problems)


def test_the_check_catches_an_upward_import_a_sideways_one_a_cycle_and_ros(tmp_path: Path) -> None:
    """The checker itself, on a small package: each rule breach is reported where it is."""
    pkg = tmp_path / PACKAGE
    files = {
        "__init__.py": "",
        "core/__init__.py": "",
        "core/errors.py": "def f():\n    from tire_start_ros.config import schema\n",  # upward, lazy
        "model/__init__.py": "",
        "model/a.py": "from . import b\n",
        "model/b.py": "from tire_start_ros.model.a import x\nfrom tire_start_ros.tire import t\n",
        "tire/__init__.py": "",
        "tire/t.py": "import rclpy\n",
        "config/__init__.py": "",
        "config/schema.py": "",
        "config/settings.py": "from tire_start_ros.core.errors import E\n"
                              "from tire_start_ros import __version__\n",
    }
    for rel, text in files.items():
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text(text)
    problems = check(pkg)
    text = "\n".join(problems)
    assert "core/errors.py:2: core (rank 0) imports tire_start_ros.config.schema (rank 2): upward" in text
    assert "model/b.py:2: model imports tire_start_ros.tire.t: sideways within rank 1" in text
    assert "tire/t.py:1: tire must run without ROS, imports rclpy" in text
    assert ("import cycle between modules: tire_start_ros.model.a -> tire_start_ros.model.b -> "
            "tire_start_ros.model.a") in text
    assert "import cycle between packages: config -> core -> config" in text  # the upward import's
    assert len(problems) == 5, text  # config -> core and the root's __version__ are allowed


def test_the_readme_draws_the_same_layers() -> None:
    """The README's layer diagram lists each package at the rank of :data:`RANKS`."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    drawn: dict[str, int] = {}
    for rank, rest in re.findall(r"^rank (\d)\s*\|\s*(.+)$", readme, re.MULTILINE):
        for name in re.findall(r"\b([a-z]+)/", rest):
            drawn[name] = int(rank)
    assert drawn == RANKS
