"""Read ROS 2 parameter files (``node: ros__parameters: {...}``) for the command-line tools.

The same YAML file serves ``--ros-args --params-file`` and ``tire-start ... --params``. Which
sections apply is rclpy's (Jazzy) rule, so a tool reads what the node would get: every section whose
key matches the node's fully qualified name applies, in file order, a later one overriding an
earlier one. A key without a leading slash gets one (``suspension_node`` is ``/suspension_node``);
``/*`` matches one name token and ``/**`` any number (``/**`` matches every node). The node is
``/suspension_node`` unless the path names another: ``vehicle.yaml:/front_left/suspension_node``.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import yaml

from tire_start_ros.config.schema import all_specs
from tire_start_ros.core.errors import ParameterError
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES, QuarterCarParams

NODE_NAME = "suspension_node"


class _RosYamlLoader(yaml.SafeLoader):
    """YAML as ROS 2 reads parameter files: ``1.7e6`` is a double (PyYAML's YAML 1.1 says string)."""


_RosYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)
PRESETS = ("adverse", "normal", "quanser_rig", "vehicle")  # vehicle: four corners, see vehicle.yaml
DEFAULT_NODE = f"/{NODE_NAME}"


def preset_dir() -> Path:
    """Where the presets are: the source tree when run from a checkout, else the install prefix."""
    here = Path(__file__).resolve().parents[2] / "msg_config"
    if (here / "normal.yaml").is_file():
        return here
    return Path(sys.prefix) / "share" / "tire_start_ros" / "msg_config"


def split_node_selector(name_or_path: str | Path) -> tuple[str | Path, str | None]:
    """``FILE:/ns/node`` → (``FILE``, ``/ns/node``); anything else → (as given, None).

    Only a suffix starting with ``/`` after the last ``:`` is a node, and only when the whole string
    is not itself an existing file.
    """
    text = str(name_or_path)
    head, sep, tail = text.rpartition(":")
    if not sep or not head or not tail.startswith("/") or Path(text).is_file():
        return name_or_path, None
    return head, tail


def resolve_params_path(name_or_path: str | Path) -> Path:
    """A path as given, or the preset of that name (``adverse``, ``normal``, ``quanser_rig``, ``vehicle``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    if str(name_or_path) in PRESETS:
        return preset_dir() / f"{name_or_path}.yaml"
    raise ParameterError(
        f"parameter file {str(name_or_path)!r} not found (presets: {', '.join(PRESETS)})"
    )


def _node_pattern(key: str) -> re.Pattern[str]:
    """rclpy's match of a section key against a fully qualified node name (``/**``, ``/*``)."""
    key = key if key.startswith("/") else "/" + key
    parts = re.split(r"(/\*\*|/\*)", key)
    wild = {"/**": r"(?:/\w+)*", "/*": r"/\w+"}
    return re.compile("".join(wild.get(p, re.escape(p)) for p in parts))


def matching_sections(doc: dict, node: str = DEFAULT_NODE) -> list[str]:
    """The keys of ``doc`` whose sections apply to ``node``, in file order (later ones win)."""
    return [k for k in doc if isinstance(k, str) and _node_pattern(k).fullmatch(node)]


def params_files_not_applied(argv: list[str], node: str) -> list[str]:
    """One warning per ``--params-file`` of the ROS arguments in ``argv`` of which no section
    applies to ``node`` (fully qualified): rcl then applies nothing of it, without a word (found
    from outside: ``-r __ns:=/rl --params-file adverse.yaml`` started a corner on the defaults;
    the presets' key ``suspension_node`` is the root namespace's node only). A file that cannot be
    read is rcl's to refuse, not this check's."""
    files, ros = [], False
    for i, arg in enumerate(argv):
        if arg == "--ros-args":
            ros = True
        elif arg == "--":
            ros = False
        elif ros and arg == "--params-file" and i + 1 < len(argv):
            files.append(argv[i + 1])
    out = []
    for name in files:
        try:
            doc = _read_yaml(Path(name))
        except ParameterError:
            continue
        if isinstance(doc, dict) and not matching_sections(doc, node):
            out.append(f"--params-file {name}: no section of it applies to this node {node} (its sections: "
                       f"{', '.join(map(str, doc)) or 'none'}; a key without a namespace, such as "
                       f"'{NODE_NAME}', is /{NODE_NAME} only), so nothing of it was applied: key the "
                       f"section '/**' or '{node}'")
    return out


def parse_params_document(doc: Any, source: str = "<params>", node: str = DEFAULT_NODE) -> dict[str, Any]:
    """This node's ``ros__parameters`` out of a loaded YAML document, merged as rclpy merges them,
    with every value checked."""
    if not isinstance(doc, dict):
        raise ParameterError(f"{source}: expected a mapping '{NODE_NAME}: ros__parameters: ...'")
    if not node.startswith("/"):
        raise ParameterError(f"{source}: node {node!r} must be a fully qualified name (/ns/{NODE_NAME})")
    keys = matching_sections(doc, node)
    if not keys:
        raise ParameterError(
            f"{source}: no section of the file applies to node {node} (its sections: "
            f"{', '.join(map(str, doc)) or 'none'}; a section applies when its key matches the node's "
            f"fully qualified name, and a key without a namespace, such as '{NODE_NAME}', is the root "
            f"namespace's /{NODE_NAME} only: use '/**' or '{node}' as the key, or read another node's "
            f"section with FILE:/ns/{NODE_NAME})"
        )
    specs = all_specs()
    values: dict[str, Any] = {}
    for key in keys:
        section = doc[key]
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ParameterError(f"{source}: '{key}' must contain a 'ros__parameters' mapping")
        for name, value in section["ros__parameters"].items():
            if name not in specs:
                raise ParameterError(f"{source}: '{key}': unknown parameter {name!r}")
            try:
                values[name] = specs[name].check(value)
            except ParameterError as exc:
                raise ParameterError(f"{source}: '{key}': {exc}") from None
    return values


def load_params_file(name_or_path: str | Path, node: str | None = None) -> dict[str, Any]:
    """Load and validate a parameter file or preset; raises :class:`ParameterError` on any problem.

    ``node`` (or a ``FILE:/ns/suspension_node`` suffix) chooses whose sections apply; default
    ``/suspension_node``, the node as ``ros2 run`` starts it.
    """
    name_or_path, selected = split_node_selector(name_or_path)
    node = node or selected or DEFAULT_NODE
    path = resolve_params_path(name_or_path)
    return parse_params_document(_read_yaml(path), str(path), node)


def _read_yaml(path: Path) -> Any:
    """The YAML document of a parameter file, read as rcl reads it; ParameterError if it cannot be."""
    try:
        return yaml.load(path.read_text(encoding="utf-8"), Loader=_RosYamlLoader)
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: cannot read ({exc})") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid YAML ({exc})".replace("\n", " ")) from None


def model_params(values: dict[str, Any]) -> QuarterCarParams:
    """The six constants from a parameter dict, defaults from the schema where absent."""
    specs = all_specs()
    return QuarterCarParams(**{n: values.get(n, specs[n].default) for n in MODEL_PARAMETER_NAMES})


def load_model_params(name_or_path: str | Path) -> QuarterCarParams:
    return model_params(load_params_file(name_or_path))
