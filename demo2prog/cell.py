"""Cell description: robots, end effectors and the skills they offer, objects, limits.

The cell is a YAML file (docs/cell-format.md). It is read into typed dataclasses; every
value keeps its line and column so that a mistake is reported where it is.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.geometry import Pose, quat_from_rpy, quat_normalize
from demo2prog.kb import resolve_ontology

CELL_FORMAT = "demo2prog/cell@1"
CONTROLLERS = ("abb", "ur")
# ArUco dictionaries OpenCV predefines (cv2.aruco.DICT_*), with the number of markers in each.
ARUCO_DICTIONARIES = {f"DICT_{n}X{n}_{k}": k for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)} | {
    "DICT_ARUCO_ORIGINAL": 1024,
    "DICT_APRILTAG_16h5": 30,
    "DICT_APRILTAG_25h9": 35,
    "DICT_APRILTAG_36h10": 2320,
    "DICT_APRILTAG_36h11": 587,
    "DICT_ARUCO_MIP_36h12": 250,
}
DEFAULT_DICTIONARY = "DICT_4X4_50"


RAPID_SIGNAL_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,31}")  # as the controller names it: not mangled, so checked


@dataclass
class Limits:
    max_tcp_speed: float  # m/s
    workspace_min: tuple[float, float, float]  # world frame, m
    workspace_max: tuple[float, float, float]
    joints_min: tuple[float, ...] | None = None  # rad; narrower than the URDF's, if given
    joints_max: tuple[float, ...] | None = None
    joint_acceleration: tuple[float, ...] | None = None  # rad/s²; one value or one per joint (default: the model's)
    joint_jerk: tuple[float, ...] | None = None  # rad/s³
    line: int = 0  # of the limits mapping, for diagnostics


@dataclass
class Speeds:
    transfer: float  # m/s, free moves between objects
    approach: float  # m/s, the last centimetres to and from a part
    joint: float  # rad/s, joint moves
    blend: float  # m, blend radius of free moves


@dataclass
class SignalSpec:
    name: str
    kind: str  # "output" | "input"
    controller_name: str  # RAPID signal name
    index: int  # UR standard digital I/O


@dataclass
class Robot:
    id: str
    model: str
    controller: str
    base: Pose
    home: tuple[float, ...]  # rad
    skills: list[str]
    tools: list[str]
    limits: Limits
    speeds: Speeds
    signals: dict[str, SignalSpec]
    line: int
    urdf: Path | None = None
    free_paths: str = "rdp"  # taught free-form paths: "rdp" (simplified) or "dmp" (movement primitive)  # kinematic model: the cell's `urdf:` file, or the one shipped for `model`


@dataclass
class EndEffector:
    id: str
    owl_class: str
    model: str
    skills: list[str]
    tcp: Pose  # in the flange frame
    mass: float
    max_width: float  # m, 0 for tools without fingers
    max_payload: float  # kg
    force: float  # N
    run_time: float  # s a powered tool runs per use
    actuation_time: float  # s a gripper needs to open or close
    signals: dict[str, SignalSpec]
    line: int
    fingers: Any = None  # collision.tools.Fingers: the real finger dimensions, if the cell gives them
    bit: Any = None  # collision.tools.Bit: a powered tool's bit, if the cell gives it
    body_radius: float = 0.0  # m, the palm or tool shaft; 0: the collision model's default


@dataclass
class GraspSpec:
    """How a robot end effector takes a part: TCP relative to the part frame."""

    offset: Pose  # TCP in the object frame when grasped (z of the TCP points into the part)
    approach: float  # m, stand-off along the TCP z axis before and after
    width: float  # finger opening on the part, m
    symmetry: int | None = None  # n: the grasp turned by k·360°/n about the approach axis holds the part alike (None: from its box)


@dataclass
class TwoArmGrasp:
    """How the two arms of a dual-arm cell take a part together: each arm's TCP in the
    part frame, by the operator's hand the arm stands for ("left", "right")."""

    offsets: dict[str, Pose]
    approach: float  # m, stand-off along each TCP's z axis
    width: float  # finger opening on the part, m


@dataclass
class DualArm:
    """Two robots of one controller that stand for the operator's two hands."""

    left: str  # robot id doing the operator's left hand's work
    right: str
    master: str  # leads synchronised motions; the other arm follows its flange
    line: int = 0

    def arm_for(self, hand: str) -> str | None:
        return {"left": self.left, "right": self.right}.get(hand)

    def hand_of(self, robot_id: str) -> str:
        return "left" if robot_id == self.left else "right"


@dataclass
class MarkerSpec:
    """An ArUco marker stuck on an object, as written (a class gives size and pose, the object its id)."""

    id: int | None = None
    size: float | None = None  # m, the outer edge of the marker's black square
    pose: Pose | None = None  # marker centre in the object frame: x right, y up in the marker image, z out of the face
    line: int = 0


@dataclass
class ObjectMarker:
    """A complete marker of one object (`Cell.markers`)."""

    object_id: str
    owl_class: str
    id: int
    size: float
    pose: Pose  # marker in the object frame
    line: int


@dataclass
class ObjectSpec:
    """What the cell knows about an object class or an object."""

    size: tuple[float, float, float] | None = None  # bounding box, centred on the frame
    mass: float | None = None
    grasp: GraspSpec | None = None
    tip: Pose | None = None  # working point of a hand tool, in its frame
    place_offset: Pose | None = None  # TCP on a target the robot works on (screw head, button, lever tip), object frame
    stroke: float | None = None  # m a robot pushes a button in or moves a lever through
    marker: MarkerSpec | None = None  # ArUco marker for localisation from images
    two_arm_grasp: TwoArmGrasp | None = None  # a part both arms of a dual-arm cell carry together


@dataclass
class CellObject:
    id: str
    owl_class: str
    pose: Pose | None  # fixtures: known pose; parts: None (pose comes from the recording)
    spec: ObjectSpec
    line: int


@dataclass
class TableSpec:
    """The work surface objects rest on when nothing known is under them (`table:`)."""

    id: str | None = None  # None: the cell's one Table object, else an individual `table`
    height: float = 0.0  # m, world-frame z of the table top
    line: int = 0  # of the `table` mapping; 0 when the cell has none


@dataclass
class Cell:
    path: str  # as given by the user
    name: str
    world_frame: str
    ontologies: list[Path]
    robots: list[Robot]
    end_effectors: list[EndEffector]
    objects: list[CellObject]
    class_specs: dict[str, ObjectSpec]
    place_tolerance: float = 0.005
    notes: list[str] = field(default_factory=list)
    marker_dictionary: str = DEFAULT_DICTIONARY  # ArUco dictionary of every marker of the cell
    cameras: dict[str, Any] = field(default_factory=dict)  # camera frame -> calibration.CameraCalibration
    dual_arm: DualArm | None = None
    table: TableSpec = field(default_factory=TableSpec)

    def robot(self, robot_id: str) -> Robot:
        return next(r for r in self.robots if r.id == robot_id)

    def end_effector(self, device_id: str) -> EndEffector:
        return next(e for e in self.end_effectors if e.id == device_id)

    def object(self, object_id: str) -> CellObject | None:
        return next((o for o in self.objects if o.id == object_id), None)

    def robot_of(self, device_id: str) -> Robot:
        return next(r for r in self.robots if device_id in r.tools)

    def spec_for(self, object_id: str, owl_classes: list[str]) -> ObjectSpec:
        """Merge the object's own spec over its classes' (most specific class first)."""
        merged = ObjectSpec()
        layers = [self.class_specs[c] for c in reversed(owl_classes) if c in self.class_specs]
        own = self.object(object_id)
        if own is not None:
            layers.append(own.spec)
        for layer in layers:
            for name in ("size", "mass", "grasp", "tip", "place_offset", "stroke", "two_arm_grasp"):
                if getattr(layer, name) is not None:
                    setattr(merged, name, getattr(layer, name))
            if layer.marker is not None:  # marker fields merge one by one (class: size, pose; object: id)
                below = merged.marker or MarkerSpec()
                values = [getattr(layer.marker, n) if getattr(layer.marker, n) is not None else getattr(below, n) for n in ("id", "size", "pose")]
                merged.marker = MarkerSpec(*values, line=layer.marker.line)
        return merged

    def markers(self, ancestors: Callable[[str], list[str]]) -> list[ObjectMarker]:
        """The markers of the cell's objects, complete: the id from the object, size and pose
        from it or its classes (`ancestors(owl_class)`, most specific first). A marker
        without a pose sits at the centre of the object's top face."""
        out: list[ObjectMarker] = []
        owners: dict[int, str] = {}
        for cell_object in self.objects:
            spec = self.spec_for(cell_object.id, ancestors(cell_object.owl_class))
            marker = spec.marker
            if marker is None:
                continue
            where = Location(line=marker.line or cell_object.line)
            if marker.id is None:
                if cell_object.spec.marker is None:
                    continue  # the class has a marker; this object carries none
                raise DemoError(self.path, f"object '{cell_object.id}': its marker needs an 'id'", where)
            if marker.size is None:
                raise DemoError(self.path, f"object '{cell_object.id}': its marker needs a 'size' (here or in its class)", where)
            if marker.id in owners:
                raise DemoError(self.path, f"objects '{owners[marker.id]}' and '{cell_object.id}' both carry marker {marker.id}", where)
            owners[marker.id] = cell_object.id
            pose = marker.pose
            if pose is None:
                if spec.size is None:
                    raise DemoError(self.path, f"object '{cell_object.id}': its marker needs a 'pose' (the object has no size)", where)
                pose = Pose((0.0, 0.0, spec.size[2] / 2))
            out.append(ObjectMarker(cell_object.id, cell_object.owl_class, marker.id, marker.size, pose, where.line))
        return out


# ---------------------------------------------------------------- YAML with marks


class _Mapping(dict):
    line: int = 0
    column: int = 0
    key_marks: dict[str, tuple[int, int]]


class _Sequence(list):
    line: int = 0
    column: int = 0


class _MarkedLoader(yaml.SafeLoader):
    pass


def _construct_mapping(loader: _MarkedLoader, node: yaml.MappingNode) -> _Mapping:
    mapping = _Mapping()
    mapping.line, mapping.column = node.start_mark.line + 1, node.start_mark.column + 1
    mapping.key_marks = {}
    loader.flatten_mapping(node)
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        mapping[key] = loader.construct_object(value_node, deep=True)
        mapping.key_marks[str(key)] = (value_node.start_mark.line + 1, value_node.start_mark.column + 1)
    return mapping


def _construct_sequence(loader: _MarkedLoader, node: yaml.SequenceNode) -> _Sequence:
    sequence = _Sequence(loader.construct_object(child, deep=True) for child in node.value)
    sequence.line, sequence.column = node.start_mark.line + 1, node.start_mark.column + 1
    return sequence


_MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)


class _Reader:
    """Typed access to the marked YAML tree; every failure names file, line and column."""

    def __init__(self, path: str):
        self.path = path

    def fail(self, where: tuple[int, int] | _Mapping | _Sequence | None, message: str) -> DemoError:
        if isinstance(where, (_Mapping, _Sequence)):
            where = (where.line, where.column)
        location = Location(line=where[0], column=where[1]) if where else None
        return DemoError(self.path, message, location)

    def only(self, node: _Mapping, allowed: tuple[str, ...], where: str) -> None:
        """A misspelt field is an error at its line, not a silent default."""
        for key in node:
            if key not in allowed:
                raise self.fail(self.mark(node, str(key)), f"unknown field '{key}' {where} (expected {', '.join(allowed)})")

    def mark(self, mapping: _Mapping, key: str) -> tuple[int, int]:
        return mapping.key_marks.get(key, (mapping.line, mapping.column))

    def mapping(self, parent: _Mapping, key: str, required: bool = False) -> _Mapping:
        value = parent.get(key)
        if value is None:
            if required:
                raise self.fail(parent, f"missing '{key}'")
            empty = _Mapping()
            empty.line, empty.column, empty.key_marks = parent.line, parent.column, {}
            return empty
        if not isinstance(value, dict):
            raise self.fail(self.mark(parent, key), f"'{key}' must be a mapping")
        return value

    def value(self, parent: _Mapping, key: str, kind: Callable[[Any], Any], default: Any = ..., what: str = "") -> Any:
        if key not in parent or parent[key] is None:
            if default is ...:
                raise self.fail(parent, f"missing '{key}'{what}")
            return default
        raw = parent[key]
        try:
            if kind is float and isinstance(raw, bool):
                raise TypeError
            return kind(raw)
        except (TypeError, ValueError):
            raise self.fail(self.mark(parent, key), f"'{key}' has an invalid value {raw!r}") from None

    def positive(self, parent: _Mapping, key: str, default: Any = ...) -> float:
        value = self.value(parent, key, float, default)
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise self.fail(self.mark(parent, key), f"'{key}' must be a non-negative number, got {value}")
        return value

    def vector(self, parent: _Mapping, key: str, length: int | None, default: Any = ...) -> tuple[float, ...]:
        """A list of finite numbers, of `length` items unless length is None."""
        if key not in parent:
            if default is ...:
                raise self.fail(parent, f"missing '{key}'")
            return default
        raw = parent[key]
        ok = isinstance(raw, list) and len(raw) > 0 and (length is None or len(raw) == length)
        ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in raw)
        if not ok:
            count = f"{length} " if length else ""
            raise self.fail(self.mark(parent, key), f"'{key}' must be a list of {count}numbers")
        return tuple(float(v) for v in raw)

    def strings(self, parent: _Mapping, key: str) -> list[str]:
        raw = parent.get(key, [])
        if not isinstance(raw, list) or not all(isinstance(v, str) for v in raw):
            raise self.fail(self.mark(parent, key), f"'{key}' must be a list of names")
        return list(raw)

    def pose(self, parent: _Mapping, key: str, default: Any = ...) -> Pose:
        if key not in parent:
            if default is ...:
                raise self.fail(parent, f"missing '{key}'")
            return default
        node = self.mapping(parent, key)
        position = self.vector(node, "position", 3, (0.0, 0.0, 0.0))
        if "orientation" in node and "rpy_deg" in node:
            raise self.fail(node, "give either 'orientation' or 'rpy_deg', not both")
        if "rpy_deg" in node:
            roll, pitch, yaw = np.radians(self.vector(node, "rpy_deg", 3))
            quat = quat_from_rpy(roll, pitch, yaw)
        else:
            quat = np.array(self.vector(node, "orientation", 4, (0.0, 0.0, 0.0, 1.0)))
            if not np.isclose(np.linalg.norm(quat), 1.0, atol=1e-3):
                raise self.fail(self.mark(node, "orientation"), "'orientation' must be a unit quaternion [x, y, z, w]")
        return Pose.from_arrays(np.array(position), quat_normalize(quat)).rounded(9)

    def signals(self, parent: _Mapping) -> dict[str, SignalSpec]:
        node = self.mapping(parent, "signals")
        out: dict[str, SignalSpec] = {}
        for name, raw in node.items():
            if not isinstance(raw, dict) or len([k for k in ("output", "input") if k in raw]) != 1:
                raise self.fail(self.mark(node, name), f"signal '{name}' needs exactly one of 'output' or 'input'")
            kind = "output" if "output" in raw else "input"
            index = self.value(raw, kind, int)
            if not 0 <= index <= 7:
                raise self.fail(self.mark(raw, kind), f"signal '{name}': standard digital I/O index must be 0..7")
            default_name = f"{'do' if kind == 'output' else 'di'}_{name}"
            controller_name = self.value(raw, "abb_name", str, default_name)
            if not RAPID_SIGNAL_NAME.fullmatch(controller_name):
                where = self.mark(raw, "abb_name") if "abb_name" in raw else self.mark(node, name)
                given = f"'abb_name' {controller_name!r}" if "abb_name" in raw else f"the default ABB name {controller_name!r} of signal '{name}' (give 'abb_name')"
                raise self.fail(where, f"{given} is not a RAPID signal name: a letter, then letters, digits or '_', at most 32 characters (the name the controller's I/O configuration gives the signal)")
            out[name] = SignalSpec(name, kind, controller_name, index)
        return out


def read_yaml(path: str, what: str) -> tuple[_Reader, _Mapping]:
    """A YAML mapping with line and column marks, and a reader for typed access to it.
    `what` names the kind of file in diagnostics ("cell description", "board description")."""
    file = Path(path)
    reader = _Reader(path)
    if not file.is_file():
        raise DemoError(path, f"no such {what} file")
    try:
        root = yaml.load(file.read_text(encoding="utf-8"), Loader=_MarkedLoader)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        where = Location(line=mark.line + 1, column=mark.column + 1) if mark else None
        raise DemoError(path, f"not valid YAML: {error.problem}", where) from None
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise DemoError(path, f"not valid YAML: {error}") from None
    if not isinstance(root, dict):
        raise DemoError(path, f"a {what} is a YAML mapping")
    return reader, root


def load_cell(path: str) -> Cell:
    """Read and check a cell description; raises DemoError naming file, line and column."""
    file = Path(path)
    reader, root = read_yaml(path, "cell description")
    fmt = reader.value(root, "format", str, CELL_FORMAT)
    if fmt != CELL_FORMAT:
        raise reader.fail(reader.mark(root, "format"), f"unsupported cell format '{fmt}', expected '{CELL_FORMAT}'")

    ontologies = []
    for name in reader.strings(root, "ontologies"):
        found = resolve_ontology(name, relative_to=file.parent)
        if found is None:
            raise reader.fail(
                reader.mark(root, "ontologies"), f"ontology '{name}' is neither shipped with demo2prog nor a file next to the cell"
            )
        ontologies.append(found)

    end_effectors = [_end_effector(reader, key, node) for key, node in _entries(reader, root, "end_effectors")]
    robots = [_robot(reader, key, node, file.parent) for key, node in _entries(reader, root, "robots")]
    dictionary = _marker_dictionary(reader, root)
    class_specs = {key: _object_spec(reader, node, dictionary) for key, node in _entries(reader, root, "object_classes")}
    objects = [_cell_object(reader, key, node, dictionary) for key, node in _entries(reader, root, "objects")]
    if not robots:
        raise reader.fail(root, "the cell needs at least one robot under 'robots'")
    _check_references(reader, root, robots, end_effectors)
    return Cell(
        path=path,
        name=reader.value(root, "name", str, file.stem),
        world_frame=reader.value(root, "world_frame", str, "world"),
        ontologies=ontologies,
        robots=robots,
        end_effectors=end_effectors,
        objects=objects,
        class_specs=class_specs,
        place_tolerance=reader.positive(root, "place_tolerance", 0.005),
        marker_dictionary=dictionary,
        cameras=_cameras(reader, root, file.parent),
        dual_arm=_dual_arm(reader, root, robots),
        table=_table(reader, root),
    )


def _entries(reader: _Reader, root: _Mapping, key: str) -> list[tuple[str, _Mapping]]:
    node = reader.mapping(root, key)
    out = []
    for name, value in node.items():
        if not isinstance(name, str) or not name:
            raise reader.fail(reader.mark(node, str(name)), f"names under '{key}' must be non-empty strings")
        if not isinstance(value, dict):
            raise reader.fail(reader.mark(node, name), f"'{key}.{name}' must be a mapping")
        out.append((name, value))
    return out


def _robot(reader: _Reader, robot_id: str, node: _Mapping, base_dir: Path) -> Robot:
    controller = reader.value(node, "controller", str)
    if controller not in CONTROLLERS:
        raise reader.fail(reader.mark(node, "controller"), f"controller must be one of {', '.join(CONTROLLERS)}")
    limits_node = reader.mapping(node, "limits", required=True)
    workspace = reader.mapping(limits_node, "workspace", required=True)
    low, high = reader.vector(workspace, "min", 3), reader.vector(workspace, "max", 3)
    if not all(a < b for a, b in zip(low, high)):
        raise reader.fail(workspace, "workspace 'min' must be below 'max' on every axis")
    limits = _limits(reader, limits_node, low, high)
    speeds_node = reader.mapping(node, "speeds")
    speeds = Speeds(
        transfer=reader.positive(speeds_node, "transfer", 0.25),
        approach=reader.positive(speeds_node, "approach", 0.05),
        joint=reader.positive(speeds_node, "joint", 1.0),
        blend=reader.positive(speeds_node, "blend", 0.01),
    )
    for name in ("transfer", "approach"):
        value = getattr(speeds, name)
        if value > limits.max_tcp_speed:
            raise reader.fail(
                reader.mark(speeds_node, name),
                f"robot '{robot_id}': speed '{name}' {value} m/s is above the cell's max_tcp_speed "
                f"{limits.max_tcp_speed} m/s",
            )
    home = reader.vector(node, "home_deg", None, (0.0,) * 6)
    return Robot(
        id=robot_id,
        model=reader.value(node, "model", str),
        urdf=_urdf(reader, node, base_dir),
        free_paths=_choice(reader, node, "free_paths", ("rdp", "dmp"), "rdp"),
        controller=controller,
        base=reader.pose(node, "base", Pose()),
        home=tuple(math.radians(v) for v in home),
        skills=reader.strings(node, "skills"),
        tools=reader.strings(node, "end_effectors"),
        limits=limits,
        speeds=speeds,
        signals=reader.signals(node),
        line=node.line,
    )


def _limits(reader: _Reader, node: _Mapping, low, high) -> Limits:
    joints = reader.mapping(node, "joints_deg")
    joints_min = _radians(reader.vector(joints, "min", None, None))
    joints_max = _radians(reader.vector(joints, "max", None, None))
    if joints_min and joints_max and (len(joints_min) != len(joints_max) or not all(a < b for a, b in zip(joints_min, joints_max))):
        raise reader.fail(joints, "'joints_deg' needs as many 'min' as 'max' values, each below its 'max'")
    dynamics = []
    for key in ("joint_acceleration_deg", "joint_jerk_deg"):
        value = node.get(key)
        vector = (reader.positive(node, key),) if isinstance(value, (int, float)) else reader.vector(node, key, None, None)
        if vector is not None and not all(v > 0 for v in vector):
            raise reader.fail(reader.mark(node, key), f"'{key}' must be positive")
        dynamics.append(_radians(vector))
    return Limits(reader.positive(node, "max_tcp_speed"), low, high, joints_min, joints_max, dynamics[0], dynamics[1], node.line)


def _radians(values: tuple[float, ...] | None) -> tuple[float, ...] | None:
    return tuple(math.radians(v) for v in values) if values else None


def _choice(reader: _Reader, node: _Mapping, key: str, choices: tuple[str, ...], default: str) -> str:
    value = reader.value(node, key, str, default)
    if value not in choices:
        raise reader.fail(reader.mark(node, key), f"'{key}' must be one of {', '.join(choices)}, got '{value}'")
    return value


def _urdf(reader: _Reader, node: _Mapping, base_dir: Path) -> Path | None:
    """The robot's URDF: its own `urdf:` file (next to the cell), else the shipped model."""
    from demo2prog.robots import shipped_urdf

    if "urdf" in node:
        path = (base_dir / reader.value(node, "urdf", str)).resolve()
        if not path.is_file():
            raise reader.fail(reader.mark(node, "urdf"), f"URDF file '{node['urdf']}' not found next to the cell")
        return path
    return shipped_urdf(str(node.get("model", "")))


def _end_effector(reader: _Reader, device_id: str, node: _Mapping) -> EndEffector:
    return EndEffector(
        id=device_id,
        owl_class=reader.value(node, "class", str),
        model=reader.value(node, "model", str, ""),
        skills=reader.strings(node, "skills"),
        tcp=reader.pose(node, "tcp", Pose()),
        mass=reader.positive(node, "mass", 0.0),
        max_width=reader.positive(node, "max_width", 0.0),
        max_payload=reader.positive(node, "max_payload", 0.0),
        force=reader.positive(node, "force", 0.0),
        run_time=reader.positive(node, "run_time", 0.0),
        actuation_time=reader.positive(node, "actuation_time", 0.5),
        signals=reader.signals(node),
        line=node.line,
        fingers=_dimensions(reader, node, "fingers", ("length", "thickness", "depth")),
        bit=_dimensions(reader, node, "bit", ("length", "radius")),
        body_radius=reader.positive(node, "body_radius", 0.0),
    )


def _dimensions(reader: _Reader, node: _Mapping, key: str, names: tuple[str, ...]):
    """`fingers: {length, thickness, depth}` or `bit: {length, radius}` (m), each defaulting
    to the collision model's (collision.tools.Fingers, Bit)."""
    from demo2prog.collision.tools import Bit, Fingers

    if key not in node:
        return None
    spec = reader.mapping(node, key)
    reader.only(spec, names, f"under '{key}'")
    kind = {"fingers": Fingers, "bit": Bit}[key]
    default = kind()
    values = {name: reader.positive(spec, name, getattr(default, name)) for name in names}
    for name, value in values.items():
        if value <= 0:
            raise reader.fail(reader.mark(spec, name), f"{key} '{name}' must be positive (metres)")
    return kind(**values)


def _marker(reader: _Reader, parent: _Mapping, object_level: bool, dictionary: str) -> MarkerSpec | None:
    if "marker" not in parent:
        return None
    node = reader.mapping(parent, "marker")
    reader.only(node, ("id", "size", "pose"), "under 'marker'")
    marker_id = None
    if "id" in node:
        if not object_level:
            raise reader.fail(reader.mark(node, "id"), "a class's marker gives 'size' and 'pose'; the 'id' goes on each object's marker")
        marker_id = reader.value(node, "id", int)
        if isinstance(node["id"], bool) or marker_id != node["id"] or marker_id < 0:
            raise reader.fail(reader.mark(node, "id"), f"marker 'id' must be a non-negative integer, got {node['id']!r}")
        if marker_id >= ARUCO_DICTIONARIES[dictionary]:
            raise reader.fail(reader.mark(node, "id"), f"marker id {marker_id} is not in {dictionary} (ids 0..{ARUCO_DICTIONARIES[dictionary] - 1})")
    size = reader.positive(node, "size", None)
    if size is not None and size <= 0:
        raise reader.fail(reader.mark(node, "size"), "marker 'size' must be positive (metres)")
    return MarkerSpec(marker_id, size, reader.pose(node, "pose", None), node.line)


def _marker_dictionary(reader: _Reader, root: _Mapping) -> str:
    node = reader.mapping(root, "markers")
    reader.only(node, ("dictionary",), "under 'markers'")
    name = reader.value(node, "dictionary", str, DEFAULT_DICTIONARY)
    if name not in ARUCO_DICTIONARIES:
        raise reader.fail(reader.mark(node, "dictionary"), f"unknown ArUco dictionary '{name}'; e.g. DICT_4X4_50, DICT_5X5_100, DICT_APRILTAG_36h11")
    return name


def _cameras(reader: _Reader, root: _Mapping, base: Path) -> dict[str, Any]:
    from demo2prog.calibration import load_camera_calibration

    node = reader.mapping(root, "cameras")
    cameras = {}
    for frame, entry in node.items():
        if not isinstance(entry, dict) or "calibration" not in entry:
            raise reader.fail(reader.mark(node, str(frame)), f"camera '{frame}' needs a 'calibration' file (written by demo2prog calibrate)")
        name = reader.value(entry, "calibration", str)
        path = Path(name) if Path(name).is_absolute() else base / name
        calibration = load_camera_calibration(str(path))
        if calibration.frame_id and calibration.frame_id != frame:
            raise reader.fail(
                reader.mark(entry, "calibration"), f"{name} calibrates camera frame '{calibration.frame_id}', not '{frame}'"
            )
        cameras[str(frame)] = calibration
    return cameras


def _object_spec(reader: _Reader, node: _Mapping, dictionary: str, object_level: bool = False) -> ObjectSpec:
    grasp = None
    if "grasp" in node:
        grasp_node = reader.mapping(node, "grasp")
        reader.only(grasp_node, ("offset", "approach", "width", "symmetry"), "under 'grasp'")
        grasp = GraspSpec(
            offset=reader.pose(grasp_node, "offset", Pose()),
            approach=reader.positive(grasp_node, "approach", 0.05),
            width=reader.positive(grasp_node, "width", 0.0),
            symmetry=_symmetry(reader, grasp_node),
        )
    size = reader.vector(node, "size", 3, None)
    return ObjectSpec(
        two_arm_grasp=_two_arm_grasp(reader, node),
        size=size,
        mass=reader.positive(node, "mass", None),
        grasp=grasp,
        tip=reader.pose(node, "tip", None),
        place_offset=reader.pose(node, "tool_offset", None),
        stroke=reader.positive(node, "stroke", None),
        marker=_marker(reader, node, object_level, dictionary),
    )


ROUND_SYMMETRY = 12  # `symmetry: round` (a cylinder held across its axis): every 30 degrees
MAX_SYMMETRY = 36


def _symmetry(reader: _Reader, grasp: _Mapping) -> int | None:
    """`symmetry`: n (1..36), the grasp turned by k·360/n degrees about its approach axis
    holds the part alike; `round` for a part round about that axis."""
    if "symmetry" not in grasp:
        return None
    raw = grasp["symmetry"]
    if raw == "round":
        return ROUND_SYMMETRY
    if isinstance(raw, bool) or not isinstance(raw, int) or not 1 <= raw <= MAX_SYMMETRY:
        raise reader.fail(reader.mark(grasp, "symmetry"), f"grasp 'symmetry' is a whole number of turns 1..{MAX_SYMMETRY} about the approach axis, or 'round'; got {raw!r}")
    return raw


def _two_arm_grasp(reader: _Reader, node: _Mapping) -> TwoArmGrasp | None:
    if "two_arm_grasp" not in node:
        return None
    grasp = reader.mapping(node, "two_arm_grasp")
    reader.only(grasp, ("left", "right", "approach", "width"), "under 'two_arm_grasp'")
    offsets = {}
    for hand in ("left", "right"):
        if hand not in grasp:
            raise reader.fail(grasp, f"two_arm_grasp needs '{hand}' (the TCP of the arm doing the operator's {hand} hand)")
        reader.only(reader.mapping(grasp, hand), ("offset",), f"under two_arm_grasp '{hand}'")
        offsets[hand] = reader.pose(reader.mapping(grasp, hand), "offset", Pose())
    return TwoArmGrasp(offsets, reader.positive(grasp, "approach", 0.05), reader.positive(grasp, "width", 0.0))


def _dual_arm(reader: _Reader, root: _Mapping, robots: list[Robot]) -> DualArm | None:
    if "dual_arm" not in root:
        return None
    node = reader.mapping(root, "dual_arm")
    reader.only(node, ("left", "right", "master"), "under 'dual_arm'")
    known = {r.id: r for r in robots}
    arms = {}
    for key in ("left", "right"):
        arm = reader.value(node, key, str)
        if arm not in known:
            raise reader.fail(reader.mark(node, key), f"dual_arm '{key}' names an unknown robot '{arm}'")
        arms[key] = arm
    if arms["left"] == arms["right"]:
        raise reader.fail(node, "dual_arm needs two different robots for 'left' and 'right'")
    if known[arms["left"]].controller != known[arms["right"]].controller:
        raise reader.fail(node, "the two arms of 'dual_arm' must have the same controller")
    master = reader.value(node, "master", str, arms["left"])
    if master not in arms.values():
        raise reader.fail(reader.mark(node, "master"), f"dual_arm 'master' must be '{arms['left']}' or '{arms['right']}'")
    return DualArm(arms["left"], arms["right"], master, node.line)


def _table(reader: _Reader, root: _Mapping) -> TableSpec:
    if "table" not in root:
        return TableSpec()
    node = reader.mapping(root, "table")
    reader.only(node, ("id", "height"), "under 'table'")
    height = reader.value(node, "height", float, 0.0)
    if not math.isfinite(height):
        raise reader.fail(reader.mark(node, "height"), f"'height' must be a finite number, got {height}")
    table_id = reader.value(node, "id", str, None)
    if table_id is not None and not table_id:
        raise reader.fail(reader.mark(node, "id"), "'id' must be a non-empty name")
    return TableSpec(table_id, height, node.line)


def _cell_object(reader: _Reader, object_id: str, node: _Mapping, dictionary: str) -> CellObject:
    return CellObject(
        id=object_id,
        owl_class=reader.value(node, "class", str),
        pose=reader.pose(node, "pose", None),
        spec=_object_spec(reader, node, dictionary, object_level=True),
        line=node.line,
    )


def _check_references(reader: _Reader, root: _Mapping, robots: list[Robot], tools: list[EndEffector]) -> None:
    known = {t.id for t in tools}
    owners: dict[str, str] = {}
    robots_node = reader.mapping(root, "robots")
    for robot in robots:
        for tool in robot.tools:
            where = reader.mark(reader.mapping(robots_node, robot.id), "end_effectors")
            if tool not in known:
                raise reader.fail(where, f"robot '{robot.id}' names an unknown end effector '{tool}'")
            if tool in owners:
                raise reader.fail(where, f"end effector '{tool}' is mounted on both '{owners[tool]}' and '{robot.id}'")
            owners[tool] = robot.id
