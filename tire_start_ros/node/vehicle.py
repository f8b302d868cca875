"""The four corners of one car as data: what ``launch/vehicle.launch.py`` starts (no ROS imports).

Each corner is one ``suspension_node`` in its own namespace (``/front_left`` ...). Its relative topics
(``wheel/force``, ``suspension/x1``, ...) resolve inside the namespace, so every corner has its own
wheel force and outputs. The vehicle-level inputs are one topic for the whole car: inside
``/front_left`` the relative name ``ambient/temperature`` would resolve to
``/front_left/ambient/temperature``, so it is remapped to the absolute ``/ambient/temperature``
(likewise ``vehicle/speed``).

The launch file turns a :class:`CornerNode` into a ``launch_ros.actions.Node``; tests (``ros2 launch``
has no wheel) turn it into the command line launch_ros would run, :meth:`CornerNode.ros_arguments`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from tire_start_ros.config.params_file import load_params_file

PACKAGE = "tire_start_ros"
EXECUTABLE = "suspension_node"
NODE_NAME = "suspension_node"
CORNERS = ("front_left", "front_right", "rear_left", "rear_right")
VEHICLE_INPUTS = ("ambient/temperature", "vehicle/speed")  # one topic per car, shared by the corners
SHARED_REMAPS: tuple[tuple[str, str], ...] = tuple((t, "/" + t) for t in VEHICLE_INPUTS)

# (name, default, description) of the launch arguments; "" for params_file means the installed
# share/tire_start_ros/msg_config/vehicle.yaml.
LAUNCH_ARGUMENTS: tuple[tuple[str, str, str], ...] = (
    ("params_file", "", "parameter file with /** and per-corner sections "
     "(default: share/tire_start_ros/msg_config/vehicle.yaml)"),
    ("record_dir", "", "record each corner to RECORD_DIR/<corner> (the node's record parameter; "
     "empty: no recording)"),
    ("use_sim_time", "false", "follow /clock (tire-start play --clock)"),
    ("corners", ",".join(CORNERS), "comma-separated corners to start"),
)


@dataclass(frozen=True)
class CornerNode:
    """One corner's node: the arguments of ``launch_ros.actions.Node``."""

    namespace: str
    params_file: str
    overrides: tuple[tuple[str, str | bool], ...] = ()
    remappings: tuple[tuple[str, str], ...] = SHARED_REMAPS
    package: str = PACKAGE
    executable: str = EXECUTABLE
    name: str = NODE_NAME
    corner: str = field(default="", compare=False)

    @property
    def fully_qualified_name(self) -> str:
        return f"{self.namespace}/{self.name}"

    def parameters(self) -> list[str | dict[str, str | bool]]:
        """``Node(parameters=...)``: the file, then the overrides (later entries win in launch_ros)."""
        return [self.params_file, *([dict(self.overrides)] if self.overrides else [])]

    def ros_arguments(self) -> list[str]:
        """The arguments launch_ros (Jazzy) puts after the executable, in its order: ``--ros-args``,
        node name, namespace, parameters (a file as ``--params-file``; launch_ros writes a dict to a
        temporary file, equivalent to ``-p``), remappings."""
        args = ["--ros-args", "-r", f"__node:={self.name}", "-r", f"__ns:={self.namespace}",
                "--params-file", self.params_file]
        for key, value in self.overrides:
            text = ("true" if value else "false") if isinstance(value, bool) else str(value)
            args += ["-p", f"{key}:={text}"]
        for src, dst in self.remappings:
            args += ["-r", f"{src}:={dst}"]
        return args

    def command(self, prefix: str | Path) -> list[str]:
        """What launch_ros runs: ``<prefix>/lib/<package>/<executable>`` (the ``ros2 run`` lookup)."""
        return [str(Path(prefix) / "lib" / self.package / self.executable), *self.ros_arguments()]


def _truthy(text: str | bool) -> bool:
    if isinstance(text, bool):
        return text
    value = text.strip().lower()
    if value not in ("true", "false", "1", "0", "yes", "no", "on", "off", ""):
        raise ValueError(f"use_sim_time: expected true or false, got {text!r}")
    return value in ("true", "1", "yes", "on")


def corner_nodes(params_file: str | Path, record_dir: str | Path = "", use_sim_time: str | bool = False,
                 corners: str | tuple[str, ...] = CORNERS) -> list[CornerNode]:
    """The corners' nodes for the launch arguments (strings, as a launch file gets them).

    The parameter file must have a section for every corner (``/**`` or the corner's fully
    qualified name) with valid values; else :class:`ParameterError` names the corner.

    ``record_dir`` gives each corner its own bag, ``RECORD_DIR/<corner>`` (a bag path must be new,
    so the corners cannot share one).
    """
    names = tuple(c.strip() for c in corners.split(",") if c.strip()) if isinstance(corners, str) else corners
    unknown = [c for c in names if c not in CORNERS]
    if unknown or not names:
        raise ValueError(f"corners: unknown {', '.join(unknown) or 'none given'} "
                         f"(known: {', '.join(CORNERS)})")
    nodes = []
    for corner in names:
        # rcl applies no section silently: a plain preset (key `suspension_node`, the root node)
        # would leave every corner at the defaults. Refuse it here, naming the file and the corner.
        load_params_file(params_file, node=f"/{corner}/{NODE_NAME}")
        overrides: list[tuple[str, str | bool]] = []
        if str(record_dir):
            overrides.append(("record", str(Path(record_dir) / corner)))
        if _truthy(use_sim_time):
            overrides.append(("use_sim_time", True))
        nodes.append(CornerNode(namespace=f"/{corner}", params_file=str(params_file),
                                overrides=tuple(overrides), corner=corner))
    return nodes


__all__ = ["CORNERS", "LAUNCH_ARGUMENTS", "SHARED_REMAPS", "VEHICLE_INPUTS", "CornerNode", "corner_nodes"]
