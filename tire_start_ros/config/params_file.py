"""Read ROS 2 parameter files (``node: ros__parameters: {...}``) for the command-line tools.

The same YAML file serves ``--ros-args --params-file`` and ``tire-start ... --params``.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import yaml

from tire_start_ros.config.schema import all_specs
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES, ParameterError, QuarterCarParams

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
PRESETS = ("adverse", "normal", "quanser_rig")


def preset_dir() -> Path:
    """Where the presets are: the source tree when run from a checkout, else the install prefix."""
    here = Path(__file__).resolve().parents[2] / "msg_config"
    if (here / "normal.yaml").is_file():
        return here
    return Path(sys.prefix) / "share" / "tire_start_ros" / "msg_config"


def resolve_params_path(name_or_path: str | Path) -> Path:
    """A path as given, or the preset of that name (``adverse``, ``normal``, ``quanser_rig``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    if str(name_or_path) in PRESETS:
        return preset_dir() / f"{name_or_path}.yaml"
    raise ParameterError(
        f"parameter file {str(name_or_path)!r} not found (presets: {', '.join(PRESETS)})"
    )


def parse_params_document(doc: Any, source: str = "<params>") -> dict[str, Any]:
    """Pick this node's ``ros__parameters`` out of a loaded YAML document and check every value."""
    if not isinstance(doc, dict):
        raise ParameterError(f"{source}: expected a mapping '{NODE_NAME}: ros__parameters: ...'")
    section = None
    for key in (NODE_NAME, f"/{NODE_NAME}", "/**"):
        if key in doc:
            section = doc[key]
            break
    if section is None:
        raise ParameterError(
            f"{source}: no '{NODE_NAME}' section (found: {', '.join(map(str, doc)) or 'nothing'})"
        )
    if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
        raise ParameterError(f"{source}: '{NODE_NAME}' must contain a 'ros__parameters' mapping")
    specs = all_specs()
    values: dict[str, Any] = {}
    for name, value in section["ros__parameters"].items():
        if name not in specs:
            raise ParameterError(f"{source}: unknown parameter {name!r}")
        try:
            values[name] = specs[name].check(value)
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}") from None
    return values


def load_params_file(name_or_path: str | Path) -> dict[str, Any]:
    """Load and validate a parameter file or preset; raises :class:`ParameterError` on any problem."""
    path = resolve_params_path(name_or_path)
    try:
        doc = yaml.load(path.read_text(encoding="utf-8"), Loader=_RosYamlLoader)
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: cannot read ({exc})") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid YAML ({exc})".replace("\n", " ")) from None
    return parse_params_document(doc, str(path))


def model_params(values: dict[str, Any]) -> QuarterCarParams:
    """The six constants from a parameter dict, defaults from the schema where absent."""
    specs = all_specs()
    return QuarterCarParams(**{n: values.get(n, specs[n].default) for n in MODEL_PARAMETER_NAMES})


def load_model_params(name_or_path: str | Path) -> QuarterCarParams:
    return model_params(load_params_file(name_or_path))
