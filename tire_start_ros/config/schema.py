"""One table of every parameter the product knows: name, default, unit, range and meaning.

The node declares its ROS parameters from this table (descriptors with ranges), and the command
line validates parameter files against it, so both refuse the same values with the same reason.
Each layer defines its own spec list; :func:`all_specs` collects them (imports point down: no
layer below registers itself here).
"""

from __future__ import annotations

from tire_start_ros.config.node_parameters import NODE_PARAMETERS
from tire_start_ros.core.specs import ParamSpec, range_text
from tire_start_ros.model.params import MODEL_PARAMETERS
from tire_start_ros.tire.parameters import WARMUP_PARAMETERS


def _collect() -> dict[str, ParamSpec]:
    table: dict[str, ParamSpec] = {}
    for spec in (*MODEL_PARAMETERS, *NODE_PARAMETERS, *WARMUP_PARAMETERS):
        if spec.name in table:
            raise RuntimeError(f"parameter {spec.name} defined twice")
        table[spec.name] = spec
    return table


_ALL = _collect()


def all_specs() -> dict[str, ParamSpec]:
    """Every parameter: the six constants, the node's settings, the warm-up group (that order)."""
    return dict(_ALL)


def _default_text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'`"{value}"`'
    return f"{value:g}"


def markdown_table(group: str, read_only: frozenset[str] = frozenset()) -> str:
    """The README's table of one parameter group (a test keeps the README equal to it)."""
    lines = ["| name | default | unit | range | meaning |", "|---|---|---|---|---|"]
    for spec in all_specs().values():
        if spec.group != group:
            continue
        unit = "" if spec.unit == "-" else spec.unit
        note = " (read-only at run time)" if spec.name in read_only else ""
        lines.append(f"| `{spec.name}` | {_default_text(spec.default)} | {unit} | "
                     f"{range_text(spec, ' / ')} | {spec.description}{note} |")
    return "\n".join(lines)
