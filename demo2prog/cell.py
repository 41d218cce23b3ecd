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

try:
    from yaml.cyaml import CParser as _LIBYAML_PARSER
except ImportError:  # a PyYAML built without libyaml
    _LIBYAML_PARSER = None

from demo2prog.diagnostics import DemoError, Location, bounded_bytes, line_and_column, shortened
from demo2prog.ir.geometry import Pose, quat_from_rpy, quat_normalize
from demo2prog.kb import resolve_ontology

CELL_FORMAT = "demo2prog/cell@1"
CONTROLLERS = ("abb", "ur")
# PolyScope software of a UR controller: 3.x (CB3), 5.x (e-Series), 10.x and on (PolyScope X).
UR_SOFTWARE_MAJORS = (3, 5)
UR_POLYSCOPE_X = 10
UR_DEFAULT_VERSION = (5, 10)  # the first e-Series software with set_target_payload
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
    urdf: Path  # kinematic model: the cell's `urdf:` file, or the one shipped for `model` (a cell refuses any other)
    free_paths: str = "rdp"  # taught free-form paths: "rdp" (simplified) or "dmp" (movement primitive)
    controller_version: tuple[int, ...] = ()  # UR: the PolyScope software version, (5, 10) unless the cell says; ABB: ()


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


# OpenCV's 8-bit HSV (cv2.COLOR_RGB2HSV): hue in degrees / 2 (0..179), saturation and value 0..255.
HSV_MAXIMA = (179, 255, 255)
MAX_APPEARANCE_IMAGE_BYTES = 4 << 20  # 4 MiB: an image crop of an object
APPEARANCE_IMAGE_SIDES = (8, 1024)  # pixels, the least and the most a crop's side may have
MIN_OPAQUE_PIXELS = 64  # of a crop with an alpha channel


@dataclass(frozen=True, eq=False)
class Appearance:
    """How an object looks in colour images (docs/cell-format.md, "Appearances"): a colour
    range, or an image crop of it. perception/appearance.py finds it in the frames."""

    hsv: tuple[int, int, int, int, int, int] | None = None  # h_min, s_min, v_min, h_max, s_max, v_max; h_min > h_max wraps through 0
    image: np.ndarray | None = None  # (H, W, 3) uint8 RGB, the crop
    mask: np.ndarray | None = None  # (H, W) bool, the crop's opaque pixels (its alpha channel); None: all of it
    image_name: str = ""  # the crop's file as the cell names it
    line: int = 0

    def label(self) -> str:
        if self.hsv is not None:
            return f"colour hsv {list(self.hsv)}"
        return f"image '{shortened(self.image_name)}'"

    @property
    def hue_wraps(self) -> bool:
        """The hue range runs from h_min up through 179 and on from 0 to h_max (reds)."""
        return self.hsv is not None and self.hsv[0] > self.hsv[3]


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
class WorldMarker:
    """An ArUco marker lying in the cell at a known pose (`world_marker:`): the camera's pose
    in the world comes from it in every image it is seen in."""

    dictionary: str
    id: int
    size: float  # m, the outer edge of the marker's black square
    pose: Pose  # marker centre in the world frame: x right, y up in the marker image, z out of the face
    line: int = 0

    def label(self) -> str:
        return f"world marker {self.id} ({self.dictionary})"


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
    appearance: Appearance | None = None  # how it looks in colour images, to find it there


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
    tf_frames: dict[str, str] = field(default_factory=dict)  # /tf frame -> object id, where the frame is not the id
    world_marker: WorldMarker | None = None  # places the camera from the images (perception/camera_poses.py)

    def robot(self, robot_id: str) -> Robot:
        return next(r for r in self.robots if r.id == robot_id)

    def end_effector(self, device_id: str) -> EndEffector:
        return next(e for e in self.end_effectors if e.id == device_id)

    def object(self, object_id: str) -> CellObject | None:
        return next((o for o in self.objects if o.id == object_id), None)

    def object_frames(self) -> dict[str, str]:
        """The frame on /tf and /tf_static that is each object (frame -> object id): its
        `tf_frames` entry, else its id."""
        mapped = set(self.tf_frames.values())
        return {o.id: o.id for o in self.objects if o.id not in mapped} | self.tf_frames

    def robot_of(self, device_id: str) -> Robot:
        return next(r for r in self.robots if device_id in r.tools)

    def gives_appearances(self) -> bool:
        """An object or an object class of the cell has an appearance (perception/appearance.py)."""
        return any(spec.appearance is not None for spec in [*self.class_specs.values(), *(o.spec for o in self.objects)])

    def spec_for(self, object_id: str, owl_classes: list[str]) -> ObjectSpec:
        """Merge the object's own spec over its classes' (most specific class first)."""
        merged = ObjectSpec()
        layers = [self.class_specs[c] for c in reversed(owl_classes) if c in self.class_specs]
        own = self.object(object_id)
        if own is not None:
            layers.append(own.spec)
        for layer in layers:
            for name in ("size", "mass", "grasp", "tip", "place_offset", "stroke", "two_arm_grasp", "appearance"):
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


# ---------------------------------------------------------------- YAML, bounded and with marks

MAX_FILE_BYTES = 1 << 20  # 1 MiB: a cell, camera or board file
MAX_DEPTH = 20  # mappings and lists inside each other
MAX_ITEMS = 1000  # entries of one mapping or list
MAX_VALUES = 10_000  # values of a whole file (mappings, lists, scalars), an alias counting its anchor's again
MAX_NUMBER_CHARS = 100  # digits and signs of one number
MAX_NAME_CHARS = 200  # ids, names, classes, skills, file names
_MERGE_TAG = "tag:yaml.org,2002:merge"
_NUMBER_TAGS = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
_SCALAR_CONSTRUCTORS = {
    "tag:yaml.org,2002:null": yaml.SafeLoader.construct_yaml_null,
    "tag:yaml.org,2002:bool": yaml.SafeLoader.construct_yaml_bool,
    "tag:yaml.org,2002:int": yaml.SafeLoader.construct_yaml_int,
    "tag:yaml.org,2002:float": yaml.SafeLoader.construct_yaml_float,
}  # every other plain scalar (a date, '=') is text


class _Mapping(dict):
    line: int = 0
    column: int = 0
    key_marks: dict[str, tuple[int, int]]  # where each key's value starts
    key_lines: dict[str, int]  # the line of each key itself


class _Sequence(list):
    line: int = 0
    column: int = 0


class _Refused(Exception):
    """Something in a YAML file the loader does not take, and where it is."""

    def __init__(self, mark: yaml.Mark, message: str):
        super().__init__(message)
        self.mark = mark
        self.message = message


def _position(mark: yaml.Mark) -> tuple[int, int]:
    return mark.line + 1, mark.column + 1


def _shown(value: Any) -> str:
    """A value as a message may echo it: a scalar cut to a few dozen characters, a
    collection only by its kind (never the whole of it)."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return shortened(repr(value[:60] if isinstance(value, str) else value))


def _shown_tag(tag: str) -> str:
    return "!!" + tag.removeprefix("tag:yaml.org,2002:") if tag.startswith("tag:yaml.org,2002:") else tag


class _BoundedComposer(yaml.composer.Composer, yaml.constructor.SafeConstructor, yaml.resolver.Resolver):
    """Composes a file's node tree and refuses, before any value is built, what would make
    loading slow, huge or surprising: explicit tags, nesting deeper than MAX_DEPTH, more
    than MAX_ITEMS entries in a mapping or list, more than MAX_VALUES values once aliases
    are expanded (billion laughs), an alias inside its own anchor, keys that are lists or
    mappings, and a key given twice in one mapping. Events come from libyaml where PyYAML
    has it (it scans a megabyte in a few hundredths of a second), else from PyYAML's
    Python parser."""

    def __init__(self) -> None:
        yaml.composer.Composer.__init__(self)
        yaml.constructor.SafeConstructor.__init__(self)
        yaml.resolver.Resolver.__init__(self)
        self._depth = 0
        self._values = 0
        self._anchor_sizes: dict[str, int] = {}  # values of each finished anchored node

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        event = self.peek_event()
        if parent is not None and len(parent.value) >= MAX_ITEMS:
            raise _Refused(event.start_mark, f"more than {MAX_ITEMS} entries in one mapping or list")
        if isinstance(event, yaml.AliasEvent):
            return self._compose_alias(event, parent, index)
        if event.tag is not None:
            raise _Refused(event.start_mark, f"YAML tags ({shortened(_shown_tag(event.tag))}) are not supported: write the plain value")
        if self._depth >= MAX_DEPTH:
            raise _Refused(event.start_mark, f"mappings and lists nested more than {MAX_DEPTH} deep")
        self._count(1, event.start_mark)
        before = self._values
        self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if event.anchor is not None:
            self._anchor_sizes[event.anchor] = self._values - before + 1
        return node

    def compose_mapping_node(self, anchor: str | None) -> yaml.MappingNode:
        node = super().compose_mapping_node(anchor)
        _check_keys(node)
        return node

    def _compose_alias(self, event: yaml.AliasEvent, parent: yaml.Node | None, index: Any) -> yaml.Node:
        size = self._anchor_sizes.get(event.anchor)
        if size is None and event.anchor in self.anchors:
            raise _Refused(event.start_mark, f"alias '*{shortened(event.anchor)}' is inside its own anchor")
        self._count(size or 0, event.start_mark)  # an undefined alias is PyYAML's error
        return super().compose_node(parent, index)

    def _count(self, values: int, mark: yaml.Mark) -> None:
        self._values += values
        if self._values > MAX_VALUES:
            raise _Refused(mark, f"more than {MAX_VALUES} values in the file (each use of an alias counts its anchor's values)")


class _BoundedScanner(yaml.scanner.Scanner):
    def fetch_flow_collection_start(self, token_class: type) -> None:
        # PyYAML's scanner reads up to 1024 characters ahead for each open '[' or '{' (a
        # possible key): a line of them would take seconds. (libyaml has its own bound.)
        if self.flow_level >= MAX_DEPTH:
            raise _Refused(self.get_mark(), f"mappings and lists nested more than {MAX_DEPTH} deep")
        super().fetch_flow_collection_start(token_class)


if _LIBYAML_PARSER is not None:

    class _BoundedLoader(_BoundedComposer, _LIBYAML_PARSER):  # first: the composing is not libyaml's
        def __init__(self, text: str):
            _LIBYAML_PARSER.__init__(self, text)
            _BoundedComposer.__init__(self)

else:

    class _BoundedLoader(_BoundedComposer, yaml.reader.Reader, _BoundedScanner, yaml.parser.Parser):
        def __init__(self, text: str):
            yaml.reader.Reader.__init__(self, text)
            _BoundedScanner.__init__(self)
            yaml.parser.Parser.__init__(self)
            _BoundedComposer.__init__(self)


def _check_keys(node: yaml.MappingNode) -> None:
    """Keys are names: plain scalars, each once per mapping (a merged `<<` entry may be overridden)."""
    first_lines: dict[str, int] = {}
    for key, _ in node.value:
        if not isinstance(key, yaml.ScalarNode):
            raise _Refused(key.start_mark, "a key must be a name, not a list or a mapping")
        if key.tag == _MERGE_TAG:
            continue
        if key.value in first_lines:
            raise _Refused(key.start_mark, f"duplicate key '{shortened(key.value)}' (first at line {first_lines[key.value]})")
        first_lines[key.value] = key.start_mark.line + 1


def _build(loader: _BoundedLoader, node: yaml.Node, depth: int = 1) -> Any:
    """The Python value of a checked node: _Mapping (text keys), _Sequence, or a scalar."""
    if depth > MAX_DEPTH:  # an alias can take its anchor's nesting deeper
        raise _Refused(node.start_mark, f"mappings and lists nested more than {MAX_DEPTH} deep")
    if isinstance(node, yaml.ScalarNode):
        return _scalar(loader, node)
    if isinstance(node, yaml.SequenceNode):
        sequence = _Sequence(_build(loader, child, depth + 1) for child in node.value)
        sequence.line, sequence.column = _position(node.start_mark)
        return sequence
    loader.flatten_mapping(node)
    mapping = _Mapping()
    mapping.line, mapping.column = _position(node.start_mark)
    mapping.key_marks, mapping.key_lines = {}, {}
    for key, value in node.value:
        mapping[key.value] = _build(loader, value, depth + 1)
        mapping.key_marks[key.value] = _position(value.start_mark)
        mapping.key_lines[key.value] = key.start_mark.line + 1
    return mapping


def _scalar(loader: _BoundedLoader, node: yaml.ScalarNode) -> Any:
    if node.tag in _NUMBER_TAGS and len(node.value) > MAX_NUMBER_CHARS:
        raise _Refused(node.start_mark, f"a number of more than {MAX_NUMBER_CHARS} characters")
    construct = _SCALAR_CONSTRUCTORS.get(node.tag)
    return construct(loader, node) if construct else node.value


def _empty_mapping(line: int, column: int) -> _Mapping:
    empty = _Mapping()
    empty.line, empty.column, empty.key_marks, empty.key_lines = line, column, {}, {}
    return empty


@dataclass(frozen=True)
class Quantity:
    """The range a number of the cell may take (docs/cell-format.md, "Numbers")."""

    unit: str
    low: float
    high: float
    above_low: bool = False  # low itself is not allowed (a size, a mass, a speed)


POSITION = Quantity("m", -100.0, 100.0)
LENGTH = Quantity("m", 0.0, 100.0, above_low=True)
DISTANCE = Quantity("m", 0.0, 100.0)
LINEAR_SPEED = Quantity("m/s", 0.0, 10.0, above_low=True)
JOINT_SPEED = Quantity("rad/s", 0.0, 100.0, above_low=True)
MASS = Quantity("kg", 0.0, 10_000.0, above_low=True)
FORCE = Quantity("N", 0.0, 100_000.0, above_low=True)
DURATION = Quantity("s", 0.0, 3600.0)
ANGLE = Quantity("deg", -360.0, 360.0)
JOINT_ANGLE = Quantity("deg", -720.0, 720.0)
JOINT_ACCELERATION = Quantity("deg/s²", 0.0, 1e6, above_low=True)
JOINT_JERK = Quantity("deg/s³", 0.0, 1e8, above_low=True)
QUATERNION = Quantity("", -1.01, 1.01)  # components of a (nearly) unit quaternion


def is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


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
                raise self.fail(self.mark(node, key), f"unknown field '{shortened(key)}' {where} (expected {', '.join(allowed)})")

    def mark(self, mapping: _Mapping, key: str) -> tuple[int, int]:
        return mapping.key_marks.get(key, (mapping.line, mapping.column))

    def mapping(self, parent: _Mapping, key: str, required: bool = False) -> _Mapping:
        value = parent.get(key)
        if value is None:
            if required:
                raise self.fail(parent, f"missing '{key}'")
            return _empty_mapping(parent.line, parent.column)
        if not isinstance(value, dict):
            raise self.fail(self.mark(parent, key), f"'{key}' must be a mapping")
        return value

    def _given(self, parent: _Mapping, key: str, default: Any) -> Any:
        """The value of `key`; `default` when the key is absent (an error when there is none)."""
        if key not in parent:
            if default is ...:
                raise self.fail(parent, f"missing '{key}'")
            return default
        if parent[key] is None:
            raise self.fail(self.mark(parent, key), f"'{key}' has no value (leave the key out for its default)")
        return parent[key]

    def text(self, parent: _Mapping, key: str, default: Any = ...) -> str:
        """A name or a file name: text of 1..MAX_NAME_CHARS characters."""
        raw = self._given(parent, key, default)
        if key not in parent:
            return raw
        if not isinstance(raw, str):
            raise self.fail(self.mark(parent, key), f"'{key}' must be text, got {_shown(raw)}")
        self.check_name(self.mark(parent, key), f"'{key}'", raw)
        return raw

    def check_name(self, where: tuple[int, int], what: str, name: str) -> None:
        if not name:
            raise self.fail(where, f"{what} is empty")
        if len(name) > MAX_NAME_CHARS:
            raise self.fail(where, f"{what} is {len(name)} characters long, more than {MAX_NAME_CHARS}")
        if "\0" in name or any("\ud800" <= c <= "\udfff" for c in name):
            raise self.fail(where, f"{what} contains a NUL character or a lone surrogate")

    def number(self, parent: _Mapping, key: str, quantity: Quantity, default: Any = ...) -> float:
        raw = self._given(parent, key, default)
        if key not in parent:
            return raw
        if not is_number(raw):
            raise self.fail(self.mark(parent, key), f"'{key}' has an invalid value {_shown(raw)}")
        return self.in_range(self.mark(parent, key), f"'{key}'", raw, quantity)

    def in_range(self, where: tuple[int, int], what: str, raw: int | float, quantity: Quantity) -> float:
        value, unit = float(raw), f" {quantity.unit}" if quantity.unit else ""
        if math.isnan(value):
            raise self.fail(where, f"{what} must be a number, got nan")
        if value < quantity.low:
            bound = "a non-negative number" if quantity.low == 0 else f"at least {quantity.low:g}{unit}"
            raise self.fail(where, f"{what} must be {bound}, got {_shown(raw)}")
        if quantity.above_low and value == quantity.low:
            raise self.fail(where, f"{what} must be above {quantity.low:g}{unit}, got {_shown(raw)}")
        if value > quantity.high:
            raise self.fail(where, f"{what} must be at most {quantity.high:g}{unit}, got {_shown(raw)}")
        return value

    def integer(self, parent: _Mapping, key: str, low: int, high: int, what: str = "", default: Any = ...) -> int:
        """A whole number low..high (not a bool, not 2.0)."""
        raw = self._given(parent, key, default)
        if key not in parent:
            return raw
        if isinstance(raw, bool) or not isinstance(raw, int) or not low <= raw <= high:
            raise self.fail(self.mark(parent, key), f"{what or repr(key)} must be a whole number {low}..{high}, got {_shown(raw)}")
        return raw

    def vector(self, parent: _Mapping, key: str, length: int | None, quantity: Quantity, default: Any = ...) -> tuple[float, ...]:
        """A list of numbers in the quantity's range, of `length` items unless length is None."""
        if key not in parent:
            return self._given(parent, key, default)
        raw = parent[key]
        where = self.mark(parent, key)
        ok = isinstance(raw, list) and len(raw) > 0 and (length is None or len(raw) == length)
        if not ok or not all(is_number(v) for v in raw):
            count = f"{length} " if length else ""
            raise self.fail(where, f"'{key}' must be a list of {count}numbers")
        return tuple(self.in_range(where, f"'{key}' values", v, quantity) for v in raw)

    def names(self, parent: _Mapping, key: str) -> list[str]:
        raw = parent.get(key, [])
        where = self.mark(parent, key)
        if not isinstance(raw, list) or not all(isinstance(v, str) for v in raw):
            raise self.fail(where, f"'{key}' must be a list of names")
        for name in raw:
            self.check_name(where, f"a name in '{key}'", name)
        return list(raw)

    def pose(self, parent: _Mapping, key: str, default: Any = ...) -> Pose:
        if key not in parent:
            return self._given(parent, key, default)
        node = self.mapping(parent, key)
        self.only(node, ("position", "orientation", "rpy_deg"), f"under '{key}'")
        position = self.vector(node, "position", 3, POSITION, (0.0, 0.0, 0.0))
        if "orientation" in node and "rpy_deg" in node:
            raise self.fail(node, "give either 'orientation' or 'rpy_deg', not both")
        if "rpy_deg" in node:
            roll, pitch, yaw = np.radians(self.vector(node, "rpy_deg", 3, ANGLE))
            quat = quat_from_rpy(roll, pitch, yaw)
        else:
            quat = np.array(self.vector(node, "orientation", 4, QUATERNION, (0.0, 0.0, 0.0, 1.0)))
            if not np.isclose(np.linalg.norm(quat), 1.0, atol=1e-3):
                raise self.fail(self.mark(node, "orientation"), "'orientation' must be a unit quaternion [x, y, z, w]")
        return Pose.from_arrays(np.array(position), quat_normalize(quat)).rounded(9)

    def signals(self, parent: _Mapping) -> dict[str, SignalSpec]:
        node = self.mapping(parent, "signals")
        return {name: self._signal(node, name) for name in node}

    def _signal(self, node: _Mapping, name: str) -> SignalSpec:
        raw = node[name]
        self.check_name(self.mark(node, name), "a signal name", name)
        if not isinstance(raw, dict) or len([k for k in ("output", "input") if k in raw]) != 1:
            raise self.fail(self.mark(node, name), f"signal '{name}' needs exactly one of 'output' or 'input'")
        self.only(raw, ("output", "input", "abb_name"), f"under signal '{name}'")
        kind = "output" if "output" in raw else "input"
        index = self.integer(raw, kind, 0, 7, f"signal '{name}': the standard digital I/O index '{kind}'")
        default_name = f"{'do' if kind == 'output' else 'di'}_{name}"
        controller_name = self.text(raw, "abb_name", default_name)
        if not RAPID_SIGNAL_NAME.fullmatch(controller_name):
            where = self.mark(raw, "abb_name") if "abb_name" in raw else self.mark(node, name)
            shown = repr(shortened(controller_name))
            given = f"'abb_name' {shown}" if "abb_name" in raw else f"the default ABB name {shown} of signal '{shortened(name)}' (give 'abb_name')"
            raise self.fail(where, f"{given} is not a RAPID signal name: a letter, then letters, digits or '_', at most 32 characters (the name the controller's I/O configuration gives the signal)")
        if _is_rapid_word(controller_name):
            where = self.mark(raw, "abb_name") if "abb_name" in raw else self.mark(node, name)
            raise self.fail(where, f"ABB signal name '{controller_name}' is a RAPID word or predefined data (such as ENDPROC, v100, tool0, home): give another 'abb_name'")
        return SignalSpec(name, kind, controller_name, index)


def _file_text(path: str, what: str) -> str:
    """The text of a YAML input, at most MAX_FILE_BYTES of UTF-8."""
    data = bounded_bytes(path, MAX_FILE_BYTES, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line, column = line_and_column(data, error.start)
        raise DemoError(path, f"not valid YAML: not UTF-8 text (byte {error.start})", Location(line=line, column=column)) from None


def _is_rapid_word(name: str) -> bool:
    from demo2prog.backends.rapid import rapid_names  # the words a RAPID module reserves

    return not rapid_names().valid(name)


def _code_point(character: int | str) -> int:
    return character if isinstance(character, int) else ord(character)


def _load(text: str) -> Any:
    loader = _BoundedLoader(text)  # the pure-Python reader checks the characters here
    try:
        node = loader.get_single_node()
        return _build(loader, node) if node is not None else None
    finally:
        loader.dispose()


def read_yaml(path: str, what: str) -> tuple[_Reader, _Mapping]:
    """A YAML mapping with line and column marks, and a reader for typed access to it.
    `what` names the kind of file in diagnostics ("cell description", "board description")."""
    text = _file_text(path, what)
    try:
        root = _load(text)
    except _Refused as refused:
        line, column = _position(refused.mark)
        raise DemoError(path, refused.message, Location(line=line, column=column)) from None
    except yaml.reader.ReaderError as error:  # a character YAML does not allow (NUL, C1 controls)
        line, column = line_and_column(text, error.position)
        raise DemoError(path, f"not valid YAML: character U+{_code_point(error.character):04X} is not allowed", Location(line=line, column=column)) from None
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        where = Location(line=mark.line + 1, column=mark.column + 1) if mark else None
        raise DemoError(path, f"not valid YAML: {shortened(str(error.problem), 120)}", where) from None
    except (yaml.YAMLError, ValueError) as error:  # ValueError: an escape such as "\U00110000"
        raise DemoError(path, f"not valid YAML: {shortened(str(error), 120)}") from None
    if not isinstance(root, dict):
        raise DemoError(path, f"a {what} is a YAML mapping")
    return _Reader(path), root


CELL_KEYS = (
    "format", "name", "world_frame", "ontologies", "robots", "end_effectors", "object_classes", "objects",
    "markers", "cameras", "world_marker", "place_tolerance", "dual_arm", "table", "tf_frames",
)  # fmt: skip
ROBOT_KEYS = ("model", "urdf", "controller", "controller_version", "base", "home_deg", "end_effectors", "skills", "limits", "speeds", "signals", "free_paths")
LIMITS_KEYS = ("max_tcp_speed", "workspace", "joints_deg", "joint_acceleration_deg", "joint_jerk_deg")
SPEEDS_KEYS = ("transfer", "approach", "joint", "blend")
END_EFFECTOR_KEYS = (
    "class", "model", "skills", "tcp", "mass", "max_width", "max_payload", "force", "run_time", "actuation_time",
    "signals", "fingers", "bit", "body_radius",
)  # fmt: skip
OBJECT_CLASS_KEYS = ("size", "mass", "grasp", "tip", "tool_offset", "stroke", "marker", "two_arm_grasp", "appearance")
OBJECT_KEYS = ("class", "pose", *OBJECT_CLASS_KEYS)
WORLD_MARKER_KEYS = ("dictionary", "id", "size", "pose")
HOME_TOLERANCE = 1e-5  # rad: a URDF's limit written with six decimals (6.283185) still takes 360 deg
ID_SECTIONS = {"robots": "a robot", "end_effectors": "an end effector", "objects": "an object"}  # one namespace


def load_cell(path: str) -> Cell:
    """Read and check a cell description; raises DemoError naming file, line and column."""
    file = Path(path)
    reader, root = read_yaml(path, "cell description")
    reader.only(root, CELL_KEYS, "at the top level")
    fmt = reader.text(root, "format", CELL_FORMAT)
    if fmt != CELL_FORMAT:
        raise reader.fail(reader.mark(root, "format"), f"unsupported cell format '{shortened(fmt)}', expected '{CELL_FORMAT}'")
    ontologies = _ontologies(reader, root, file.parent)
    _check_unique_ids(reader, root)
    end_effectors = [_end_effector(reader, key, node) for key, node in _entries(reader, root, "end_effectors")]
    robots = [_robot(reader, key, node, file.parent) for key, node in _entries(reader, root, "robots")]
    dictionary = _marker_dictionary(reader, root)
    class_specs = {key: _object_spec(reader, node, dictionary, OBJECT_CLASS_KEYS, f"under object class '{key}'") for key, node in _entries(reader, root, "object_classes")}
    objects = [_cell_object(reader, key, node, dictionary) for key, node in _entries(reader, root, "objects")]
    if not robots:
        raise reader.fail(root, "the cell needs at least one robot under 'robots'")
    _check_references(reader, root, robots, end_effectors)
    _check_signal_wiring(reader, root, robots, end_effectors)
    world_frame = reader.text(root, "world_frame", "world")
    return Cell(
        path=path,
        name=reader.text(root, "name", file.stem),
        world_frame=world_frame,
        ontologies=ontologies,
        robots=robots,
        end_effectors=end_effectors,
        objects=objects,
        class_specs=class_specs,
        place_tolerance=reader.number(root, "place_tolerance", LENGTH, 0.005),
        marker_dictionary=dictionary,
        cameras=_cameras(reader, root, file.parent),
        dual_arm=_dual_arm(reader, root, robots),
        table=_table(reader, root),
        tf_frames=_tf_frames(reader, root, objects, world_frame),
        world_marker=_world_marker(reader, root, dictionary, objects),
    )


def _ontologies(reader: _Reader, root: _Mapping, base_dir: Path) -> list[Path]:
    ontologies = []
    for name in reader.names(root, "ontologies"):
        try:
            found = resolve_ontology(name, relative_to=base_dir)
        except (OSError, ValueError):  # a name the file system cannot take
            found = None
        if found is None:
            raise reader.fail(reader.mark(root, "ontologies"), f"ontology '{shortened(name)}' is neither shipped with demo2prog nor a file next to the cell")
        ontologies.append(found)
    return ontologies


def _entries(reader: _Reader, root: _Mapping, key: str) -> list[tuple[str, _Mapping]]:
    node = reader.mapping(root, key)
    out = []
    for name, value in node.items():
        reader.check_name(reader.mark(node, name), f"a name under '{key}'", name)
        if not isinstance(value, dict):
            raise reader.fail(reader.mark(node, name), f"'{key}.{shortened(name)}' must be a mapping")
        out.append((name, value))
    return out


def _check_unique_ids(reader: _Reader, root: _Mapping) -> None:
    """Robots, end effectors and objects are individuals of one knowledge base: one id each."""
    entries = []
    for section, kind in ID_SECTIONS.items():
        node = root.get(section)
        if isinstance(node, dict):
            entries += [(node.key_lines[name], name, kind, reader.mark(node, name)) for name in node]
    first: dict[str, tuple[int, str]] = {}
    for line, name, kind, where in sorted(entries, key=lambda e: e[0]):
        if name in first:
            other_line, other_kind = first[name]
            raise reader.fail(where, f"'{shortened(name)}' is already the id of {other_kind} (line {other_line}): robots, end effectors and objects share one namespace")
        first[name] = (line, kind)


def _robot(reader: _Reader, robot_id: str, node: _Mapping, base_dir: Path) -> Robot:
    reader.only(node, ROBOT_KEYS, f"under robot '{robot_id}'")
    controller = _choice(reader, node, "controller", CONTROLLERS)
    urdf, model = _kinematic_model(reader, node, base_dir)
    limits = _limits(reader, reader.mapping(node, "limits", required=True), model)
    speeds = _speeds(reader, reader.mapping(node, "speeds"), robot_id, limits)
    return Robot(
        id=robot_id,
        model=reader.text(node, "model"),
        urdf=urdf,
        free_paths=_choice(reader, node, "free_paths", ("rdp", "dmp"), "rdp"),
        controller=controller,
        controller_version=_controller_version(reader, node, controller),
        base=reader.pose(node, "base", Pose()),
        home=_home(reader, node, model, limits),
        skills=reader.names(node, "skills"),
        tools=reader.names(node, "end_effectors"),
        limits=limits,
        speeds=speeds,
        signals=reader.signals(node),
        line=node.line,
    )


def _controller_version(reader: _Reader, node: _Mapping, controller: str) -> tuple[int, ...]:
    """A UR robot's `controller_version`, the PolyScope software version as text ("5.12",
    "3.15.8", "10.7"); default 5.10. The RAPID demo2prog writes is the same for every
    RobotWare 6 and 7, so an ABB robot takes no version."""
    if "controller_version" not in node:
        return UR_DEFAULT_VERSION if controller == "ur" else ()
    where = reader.mark(node, "controller_version")
    if controller != "ur":
        raise reader.fail(where, "'controller_version' is for UR robots (their PolyScope version); the RAPID demo2prog writes runs on RobotWare 6 and 7 alike")
    raw = node["controller_version"]
    if not isinstance(raw, str):
        raise reader.fail(where, f"'controller_version' must be text such as \"5.12\" (quoted: YAML reads 5.10 as the number 5.1), got {_shown(raw)}")
    if not re.fullmatch(r"\d{1,3}(\.\d{1,4}){1,3}", raw):
        raise reader.fail(where, f"'controller_version' must be a PolyScope version such as \"5.12\" or \"3.15.8\", got '{shortened(raw)}'")
    version = tuple(int(part) for part in raw.split("."))
    if version[0] not in UR_SOFTWARE_MAJORS and version[0] < UR_POLYSCOPE_X:
        raise reader.fail(where, f"'controller_version' {raw} is no PolyScope demo2prog writes for: 3.x (CB3), 5.x (e-Series) or 10.x and later (PolyScope X)")
    return version


def _home(reader: _Reader, node: _Mapping, model: Any, limits: Limits) -> tuple[float, ...]:
    """`home_deg` (rad): one angle per joint of the model, each within its joint range
    (the URDF's, narrowed by `joints_deg`). Default: all 0."""
    from demo2prog.robots.ik import joint_limits

    joints = model.dof
    degrees = reader.vector(node, "home_deg", None, JOINT_ANGLE, (0.0,) * joints)
    where = reader.mark(node, "home_deg")
    if len(degrees) != joints:
        raise reader.fail(where, f"'home_deg' needs {joints} values, one per joint of the robot's model, got {len(degrees)}")
    home = tuple(math.radians(v) for v in degrees)
    lower, upper = joint_limits(model, limits.joints_min, limits.joints_max)
    for axis, (angle, low, high) in enumerate(zip(home, lower, upper), start=1):
        if not low - HOME_TOLERANCE <= angle <= high + HOME_TOLERANCE:
            span = f"{math.degrees(low):.1f}..{math.degrees(high):.1f}"
            raise reader.fail(where, f"'home_deg': joint {axis} at {degrees[axis - 1]:g} deg is outside its range {span} deg")
    return home


def _kinematic_model(reader: _Reader, node: _Mapping, base_dir: Path) -> tuple[Path, Any]:
    """The robot's URDF, its own `urdf:` file (next to the cell) or the shipped one of its
    `model`, and its robots.RobotModel, checked to be an arm the compiler can solve."""
    from demo2prog.robots import UrdfError, check_urdf, shipped_models, shipped_urdf

    model = reader.text(node, "model")
    if "urdf" in node:
        path, where = _urdf_path(reader, node, base_dir), reader.mark(node, "urdf")
    elif model in shipped_models():
        path, where = shipped_urdf(model), reader.mark(node, "model")
    else:
        raise reader.fail(
            reader.mark(node, "model"), f"unknown robot model '{shortened(model)}' (shipped: {', '.join(shipped_models())}); give your own with 'urdf:'"
        )
    try:
        return path, check_urdf(path)
    except UrdfError as error:
        raise reader.fail(where, f"URDF '{shortened(path.name)}': {error}") from None


def _urdf_path(reader: _Reader, node: _Mapping, base_dir: Path) -> Path:
    name = reader.text(node, "urdf")
    try:
        path = (base_dir / name).resolve()
        found = path.is_file()
    except (OSError, ValueError):
        found = False
    if not found:
        raise reader.fail(reader.mark(node, "urdf"), f"URDF file '{shortened(name)}' not found next to the cell")
    return path


def _limits(reader: _Reader, node: _Mapping, model: Any) -> Limits:
    reader.only(node, LIMITS_KEYS, "under 'limits'")
    joints = model.dof
    workspace = reader.mapping(node, "workspace", required=True)
    reader.only(workspace, ("min", "max"), "under 'workspace'")
    low, high = reader.vector(workspace, "min", 3, POSITION), reader.vector(workspace, "max", 3, POSITION)
    if not all(a < b for a, b in zip(low, high)):
        raise reader.fail(workspace, "workspace 'min' must be below 'max' on every axis")
    joint_range = reader.mapping(node, "joints_deg")
    reader.only(joint_range, ("min", "max"), "under 'joints_deg'")
    joints_min = reader.vector(joint_range, "min", joints, JOINT_ANGLE, None)
    joints_max = reader.vector(joint_range, "max", joints, JOINT_ANGLE, None)
    if joints_min and joints_max and not all(a < b for a, b in zip(joints_min, joints_max)):
        raise reader.fail(joint_range, f"'joints_deg' needs {joints} 'min' and 'max' values (one per joint), each 'min' below its 'max'")
    _check_joint_ranges(reader, joint_range, model, joints_min, joints_max)
    return Limits(
        max_tcp_speed=reader.number(node, "max_tcp_speed", LINEAR_SPEED),
        workspace_min=low,
        workspace_max=high,
        joints_min=_radians(joints_min),
        joints_max=_radians(joints_max),
        joint_acceleration=_radians(_per_joint(reader, node, "joint_acceleration_deg", JOINT_ACCELERATION)),
        joint_jerk=_radians(_per_joint(reader, node, "joint_jerk_deg", JOINT_JERK)),
        line=node.line,
    )


def _check_joint_ranges(reader: _Reader, node: _Mapping, model: Any, low: tuple[float, ...] | None, high: tuple[float, ...] | None) -> None:
    """`joints_deg` narrows the model's joint ranges: each must keep some of its range."""
    from demo2prog.robots.ik import joint_limits

    try:
        joint_limits(model, _radians(low), _radians(high))
    except ValueError:
        lower, upper = np.degrees(model.lower), np.degrees(model.upper)
        ranges = ", ".join(f"{a:.0f}..{b:.0f}" for a, b in zip(lower, upper))
        raise reader.fail(node, f"'joints_deg' leaves a joint no range within the model's ({ranges} deg)") from None


def _per_joint(reader: _Reader, node: _Mapping, key: str, quantity: Quantity) -> tuple[float, ...] | None:
    """One value for every joint or a list (of one per joint: robots.dynamics checks the count)."""
    if is_number(node.get(key)):
        return (reader.number(node, key, quantity),)
    return reader.vector(node, key, None, quantity, None)


def _speeds(reader: _Reader, node: _Mapping, robot_id: str, limits: Limits) -> Speeds:
    reader.only(node, SPEEDS_KEYS, "under 'speeds'")
    speeds = Speeds(
        transfer=reader.number(node, "transfer", LINEAR_SPEED, 0.25),
        approach=reader.number(node, "approach", LINEAR_SPEED, 0.05),
        joint=reader.number(node, "joint", JOINT_SPEED, 1.0),
        blend=reader.number(node, "blend", DISTANCE, 0.01),
    )
    for name in ("transfer", "approach"):
        value = getattr(speeds, name)
        if value > limits.max_tcp_speed:
            raise reader.fail(
                reader.mark(node, name),
                f"robot '{robot_id}': speed '{name}' {value} m/s is above the cell's max_tcp_speed {limits.max_tcp_speed} m/s",
            )
    return speeds


def _radians(values: tuple[float, ...] | None) -> tuple[float, ...] | None:
    return tuple(math.radians(v) for v in values) if values else None


def _choice(reader: _Reader, node: _Mapping, key: str, choices: tuple[str, ...], default: Any = ...) -> str:
    value = reader.text(node, key, default)
    if value not in choices:
        raise reader.fail(reader.mark(node, key), f"'{key}' must be one of {', '.join(choices)}, got '{shortened(value)}'")
    return value


def _end_effector(reader: _Reader, device_id: str, node: _Mapping) -> EndEffector:
    reader.only(node, END_EFFECTOR_KEYS, f"under end effector '{device_id}'")
    return EndEffector(
        id=device_id,
        owl_class=reader.text(node, "class"),
        model=reader.text(node, "model", ""),
        skills=reader.names(node, "skills"),
        tcp=reader.pose(node, "tcp", Pose()),
        mass=reader.number(node, "mass", MASS, 0.0),
        max_width=reader.number(node, "max_width", LENGTH, 0.0),
        max_payload=reader.number(node, "max_payload", MASS, 0.0),
        force=reader.number(node, "force", FORCE, 0.0),
        run_time=reader.number(node, "run_time", DURATION, 0.0),
        actuation_time=reader.number(node, "actuation_time", DURATION, 0.5),
        signals=reader.signals(node),
        line=node.line,
        fingers=_dimensions(reader, node, "fingers", ("length", "thickness", "depth")),
        bit=_dimensions(reader, node, "bit", ("length", "radius")),
        body_radius=reader.number(node, "body_radius", LENGTH, 0.0),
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
    return kind(**{name: reader.number(spec, name, LENGTH, getattr(default, name)) for name in names})


def _marker(reader: _Reader, parent: _Mapping, object_level: bool, dictionary: str) -> MarkerSpec | None:
    if "marker" not in parent:
        return None
    node = reader.mapping(parent, "marker")
    reader.only(node, ("id", "size", "pose"), "under 'marker'")
    marker_id = None
    if "id" in node:
        if not object_level:
            raise reader.fail(reader.mark(node, "id"), "a class's marker gives 'size' and 'pose'; the 'id' goes on each object's marker")
        marker_id = reader.integer(node, "id", 0, max(ARUCO_DICTIONARIES.values()), "marker 'id'")
        if marker_id >= ARUCO_DICTIONARIES[dictionary]:
            raise reader.fail(reader.mark(node, "id"), f"marker id {marker_id} is not in {dictionary} (ids 0..{ARUCO_DICTIONARIES[dictionary] - 1})")
    size = reader.number(node, "size", LENGTH, None)
    return MarkerSpec(marker_id, size, reader.pose(node, "pose", None), node.line)


def _marker_dictionary(reader: _Reader, root: _Mapping) -> str:
    node = reader.mapping(root, "markers")
    reader.only(node, ("dictionary",), "under 'markers'")
    return _dictionary_name(reader, node, DEFAULT_DICTIONARY)


def _dictionary_name(reader: _Reader, node: _Mapping, default: str) -> str:
    name = reader.text(node, "dictionary", default)
    if name not in ARUCO_DICTIONARIES:
        raise reader.fail(reader.mark(node, "dictionary"), f"unknown ArUco dictionary '{shortened(name)}'; e.g. DICT_4X4_50, DICT_5X5_100, DICT_APRILTAG_36h11")
    return name


def _world_marker(reader: _Reader, root: _Mapping, object_dictionary: str, objects: list[CellObject]) -> WorldMarker | None:
    """`world_marker: {dictionary, id, size, pose}`: dictionary defaults to the objects' one;
    the id is no object's marker of the same dictionary."""
    if "world_marker" not in root:
        return None
    node = reader.mapping(root, "world_marker")
    reader.only(node, WORLD_MARKER_KEYS, "under 'world_marker'")
    for key in ("id", "size", "pose"):
        if key not in node:
            raise reader.fail(node, f"world_marker needs '{key}' ({', '.join(WORLD_MARKER_KEYS)})")
    dictionary = _dictionary_name(reader, node, object_dictionary)
    marker_id = reader.integer(node, "id", 0, max(ARUCO_DICTIONARIES.values()), "world_marker 'id'")
    if marker_id >= ARUCO_DICTIONARIES[dictionary]:
        raise reader.fail(reader.mark(node, "id"), f"world_marker id {marker_id} is not in {dictionary} (ids 0..{ARUCO_DICTIONARIES[dictionary] - 1})")
    if dictionary == object_dictionary:
        owner = next((o for o in objects if o.spec.marker is not None and o.spec.marker.id == marker_id), None)
        if owner is not None:
            raise reader.fail(
                reader.mark(node, "id"),
                f"world_marker id {marker_id} is the marker of object '{shortened(owner.id)}' (line {owner.line}) in {dictionary}: give the world marker another id or dictionary",
            )
    return WorldMarker(dictionary, marker_id, reader.number(node, "size", LENGTH), reader.pose(node, "pose"), node.line)


def _cameras(reader: _Reader, root: _Mapping, base: Path) -> dict[str, Any]:
    from demo2prog.calibration import load_camera_calibration

    node = reader.mapping(root, "cameras")
    cameras = {}
    for frame, entry in node.items():
        reader.check_name(reader.mark(node, frame), "a camera frame", frame)
        if not isinstance(entry, dict) or "calibration" not in entry:
            raise reader.fail(reader.mark(node, frame), f"camera '{shortened(frame)}' needs a 'calibration' file (written by demo2prog calibrate)")
        reader.only(entry, ("calibration",), f"under camera '{shortened(frame)}'")
        name = reader.text(entry, "calibration")
        path = Path(name) if Path(name).is_absolute() else base / name
        calibration = load_camera_calibration(str(path))
        if calibration.frame_id and calibration.frame_id != frame:
            raise reader.fail(reader.mark(entry, "calibration"), f"{shortened(name)} calibrates camera frame '{shortened(calibration.frame_id)}', not '{shortened(frame)}'")
        cameras[frame] = calibration
    return cameras


def _object_spec(reader: _Reader, node: _Mapping, dictionary: str, allowed: tuple[str, ...], where: str, object_level: bool = False) -> ObjectSpec:
    reader.only(node, allowed, where)
    return ObjectSpec(
        two_arm_grasp=_two_arm_grasp(reader, node),
        size=reader.vector(node, "size", 3, LENGTH, None),
        mass=reader.number(node, "mass", MASS, None),
        grasp=_grasp(reader, node),
        tip=reader.pose(node, "tip", None),
        place_offset=reader.pose(node, "tool_offset", None),
        stroke=reader.number(node, "stroke", LENGTH, None),
        marker=_marker(reader, node, object_level, dictionary),
        appearance=_appearance(reader, node),
    )


def _appearance(reader: _Reader, node: _Mapping) -> Appearance | None:
    """`appearance: {hsv: [h_min, s_min, v_min, h_max, s_max, v_max]}` or `{image: file}`."""
    if "appearance" not in node:
        return None
    spec = reader.mapping(node, "appearance")
    reader.only(spec, ("hsv", "image"), "under 'appearance'")
    if len([key for key in ("hsv", "image") if key in spec]) != 1:
        raise reader.fail(
            reader.mark(node, "appearance"),
            "an appearance is one of a colour range 'hsv: [h_min, s_min, v_min, h_max, s_max, v_max]' and an image crop 'image: file.png'",
        )
    if "hsv" in spec:
        return Appearance(hsv=_hsv_range(reader, spec), line=spec.line)
    name = reader.text(spec, "image")
    image, mask = _appearance_image(reader, reader.mark(spec, "image"), name)
    return Appearance(image=image, mask=mask, image_name=name, line=spec.line)


def _hsv_range(reader: _Reader, spec: _Mapping) -> tuple[int, int, int, int, int, int]:
    """Six whole numbers in OpenCV's 8-bit HSV ranges; saturation and value from low to high,
    hue either way (h_min > h_max wraps through 0)."""
    raw, where = spec["hsv"], reader.mark(spec, "hsv")
    shape = "'hsv' is [h_min, s_min, v_min, h_max, s_max, v_max], six whole numbers (OpenCV's HSV: hue 0..179, saturation and value 0..255)"
    if not isinstance(raw, list) or len(raw) != 6 or not all(isinstance(v, int) and not isinstance(v, bool) for v in raw):
        raise reader.fail(where, shape)
    for index, value in enumerate(raw):
        if not 0 <= value <= HSV_MAXIMA[index % 3]:
            name = ("h", "s", "v")[index % 3] + ("_min", "_max")[index // 3]
            raise reader.fail(where, f"'hsv': {name} is {value}, outside 0..{HSV_MAXIMA[index % 3]} (OpenCV's 8-bit HSV: hue 0..179, saturation and value 0..255)")
    for index, name in ((1, "saturation"), (2, "value")):
        if raw[index] > raw[index + 3]:
            raise reader.fail(where, f"'hsv': the {name} range runs from {raw[index]} down to {raw[index + 3]}; give its minimum first")
    return tuple(raw)


def _appearance_image(reader: _Reader, where: tuple[int, int], name: str) -> tuple[np.ndarray, np.ndarray | None]:
    """An image crop next to the cell: a PNG or JPEG file of at most MAX_APPEARANCE_IMAGE_BYTES,
    its sides (read from the header before decoding) within APPEARANCE_IMAGE_SIDES. Returns
    RGB uint8 and, for an image with an alpha channel, its opaque pixels."""
    import cv2

    from demo2prog.frontend.images import compressed_size

    path = Path(name) if Path(name).is_absolute() else Path(reader.path).parent / name
    shown = f"appearance image '{shortened(name)}'"
    try:
        data = bounded_bytes(str(path), MAX_APPEARANCE_IMAGE_BYTES, "appearance image")
    except DemoError as problem:
        raise reader.fail(where, f"{shown}: {problem.message}") from None
    image_format = "png" if data.startswith(b"\x89PNG\r\n\x1a\n") else "jpeg" if data.startswith(b"\xff\xd8\xff") else None
    if image_format is None:
        raise reader.fail(where, f"{shown} is not a PNG or JPEG file")
    size = compressed_size(data, image_format)
    low, high = APPEARANCE_IMAGE_SIDES
    if size is None or not all(low <= side <= high for side in size):
        found = "its header gives no size" if size is None else f"it is {size[0]} x {size[1]} pixels"
        raise reader.fail(where, f"{shown}: {found}; a crop's sides are {low} to {high} pixels")
    pixels = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if pixels is None or pixels.shape[1::-1] != size:
        raise reader.fail(where, f"{shown}: the {image_format} data cannot be decoded")
    return _crop_pixels(reader, where, shown, pixels)


def _crop_pixels(reader: _Reader, where: tuple[int, int], shown: str, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Decoded pixels (grey, BGR or BGRA; 8 or 16 bits) -> RGB uint8 and the alpha mask."""
    import cv2

    if pixels.dtype == np.uint16:
        pixels = (pixels >> 8).astype(np.uint8)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    channels = pixels.shape[2]  # 1 grey, 2 grey and alpha, 3 BGR, 4 BGRA
    colour = np.ascontiguousarray(pixels[..., : 1 if channels <= 2 else 3])
    rgb = cv2.cvtColor(colour, cv2.COLOR_GRAY2RGB if channels <= 2 else cv2.COLOR_BGR2RGB)
    mask = pixels[..., -1] >= 128 if channels in (2, 4) else None
    if mask is not None and int(mask.sum()) < MIN_OPAQUE_PIXELS:
        raise reader.fail(where, f"{shown} has {int(mask.sum())} opaque pixels (alpha 128 or more); a crop needs at least {MIN_OPAQUE_PIXELS}")
    chosen = rgb[mask] if mask is not None else rgb.reshape(-1, 3)
    if np.ptp(chosen.astype(np.int16), axis=0).max() == 0:
        raise reader.fail(where, f"{shown} is of one colour: matching a crop needs some texture (give an 'hsv' range for a plain object)")
    return np.ascontiguousarray(rgb), mask


def _grasp(reader: _Reader, node: _Mapping) -> GraspSpec | None:
    if "grasp" not in node:
        return None
    grasp = reader.mapping(node, "grasp")
    reader.only(grasp, ("offset", "approach", "width", "symmetry"), "under 'grasp'")
    return GraspSpec(
        offset=reader.pose(grasp, "offset", Pose()),
        approach=reader.number(grasp, "approach", DISTANCE, 0.05),
        width=reader.number(grasp, "width", DISTANCE, 0.0),
        symmetry=_symmetry(reader, grasp),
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
        raise reader.fail(reader.mark(grasp, "symmetry"), f"grasp 'symmetry' is a whole number of turns 1..{MAX_SYMMETRY} about the approach axis, or 'round'; got {_shown(raw)}")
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
    return TwoArmGrasp(offsets, reader.number(grasp, "approach", DISTANCE, 0.05), reader.number(grasp, "width", DISTANCE, 0.0))


def _dual_arm(reader: _Reader, root: _Mapping, robots: list[Robot]) -> DualArm | None:
    if "dual_arm" not in root:
        return None
    node = reader.mapping(root, "dual_arm")
    reader.only(node, ("left", "right", "master"), "under 'dual_arm'")
    known = {r.id: r for r in robots}
    arms = {}
    for key in ("left", "right"):
        arm = reader.text(node, key)
        if arm not in known:
            raise reader.fail(reader.mark(node, key), f"dual_arm '{key}' names an unknown robot '{shortened(arm)}'")
        arms[key] = arm
    if arms["left"] == arms["right"]:
        raise reader.fail(node, "dual_arm needs two different robots for 'left' and 'right'")
    if known[arms["left"]].controller != known[arms["right"]].controller:
        raise reader.fail(node, "the two arms of 'dual_arm' must have the same controller")
    master = reader.text(node, "master", arms["left"])
    if master not in arms.values():
        raise reader.fail(reader.mark(node, "master"), f"dual_arm 'master' must be '{arms['left']}' or '{arms['right']}'")
    return DualArm(arms["left"], arms["right"], master, node.line)


def _table(reader: _Reader, root: _Mapping) -> TableSpec:
    if "table" not in root:
        return TableSpec()
    node = reader.mapping(root, "table")
    reader.only(node, ("id", "height"), "under 'table'")
    return TableSpec(reader.text(node, "id", None), reader.number(node, "height", POSITION, 0.0), node.line)


def _tf_frames(reader: _Reader, root: _Mapping, objects: list[CellObject], world_frame: str) -> dict[str, str]:
    """`tf_frames: {frame: object id}`: the frames on /tf that are objects of the cell
    under another name than their id. One frame per object, one object per frame."""
    node = reader.mapping(root, "tf_frames")
    ids = {o.id for o in objects}
    frames: dict[str, str] = {}
    for frame in node:
        where = reader.mark(node, frame)
        reader.check_name(where, "a frame under 'tf_frames'", frame)
        if frame.startswith("/"):
            raise reader.fail(where, f"tf_frames: write frame '{shortened(frame)}' without the leading '/' (tf2 frame ids have none)")
        if frame == world_frame:
            raise reader.fail(where, f"tf_frames: '{shortened(frame)}' is the world frame, not an object's frame")
        object_id = reader.text(node, frame)
        if object_id not in ids:
            raise reader.fail(where, f"tf_frames: frame '{shortened(frame)}' names '{shortened(object_id)}', which is not an object under 'objects'")
        twice = next((f for f, o in frames.items() if o == object_id), None)
        if twice is not None:
            raise reader.fail(where, f"tf_frames: object '{shortened(object_id)}' already has frame '{shortened(twice)}' (line {node.key_lines[twice]}); an object has one frame")
        frames[frame] = object_id
    mapped = set(frames.values())
    for frame, object_id in frames.items():
        if frame in ids and frame != object_id and frame not in mapped:
            raise reader.fail(
                reader.mark(node, frame),
                f"tf_frames: frame '{shortened(frame)}' is already the frame of object '{shortened(frame)}' (its id); it cannot be '{shortened(object_id)}' as well",
            )
    return frames


def _cell_object(reader: _Reader, object_id: str, node: _Mapping, dictionary: str) -> CellObject:
    return CellObject(
        id=object_id,
        owl_class=reader.text(node, "class"),
        pose=reader.pose(node, "pose", None),
        spec=_object_spec(reader, node, dictionary, OBJECT_KEYS, f"under object '{object_id}'", object_level=True),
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
                raise reader.fail(where, f"robot '{robot.id}' names an unknown end effector '{shortened(tool)}'")
            if tool in owners:
                raise reader.fail(where, f"end effector '{tool}' is mounted on both '{owners[tool]}' and '{robot.id}'")
            owners[tool] = robot.id


def _check_signal_wiring(reader: _Reader, root: _Mapping, robots: list[Robot], tools: list[EndEffector]) -> None:
    """A robot's controller has one digital input and one output of each index: its own
    signals and those of its end effectors may not share one."""
    signals_of = {t.id: t.signals for t in tools}
    for robot in robots:
        users: dict[tuple[str, int], str] = {}
        owners = [("robots", robot.id, robot.signals)] + [("end_effectors", t, signals_of[t]) for t in robot.tools]
        for section, owner, signals in owners:
            node = reader.mapping(reader.mapping(reader.mapping(root, section), owner), "signals")
            for name, signal in signals.items():
                wire = (signal.kind, signal.index)
                if wire in users:
                    raise reader.fail(
                        reader.mark(node, name),
                        f"signal '{name}' of '{owner}' is digital {signal.kind} {signal.index} of robot '{robot.id}', as is {users[wire]}",
                    )
                users[wire] = f"signal '{name}' of '{owner}'"
