"""Robot models: the URDFs that ship with demo2prog, or any user URDF, through pinocchio.

Shipped: ur5e.urdf (Universal Robots' DH parameters) and irb120.urdf (ABB's product
specification), both with simple collision cylinders. A cell names one with `model:` or
points `urdf:` at its own file. The flange frame is `tool0`; TCPs are relative to it.
Inverse kinematics for programs (every solution, configurations, ABB confdata, paths in
one configuration, linear moves) is in `demo2prog.robots.ik`; see docs/robots.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np

from demo2prog.diagnostics import shortened
from demo2prog.ir.geometry import Pose

ROBOTS_DIR = Path(__file__).resolve().parent
FLANGE = "tool0"
MAX_URDF_BYTES = 10 << 20  # 10 MiB
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
# Attributes a URDF parser needs of each element: numbers (how many) or text (0).
URDF_ATTRIBUTES: dict[str, dict[str, int]] = {
    "origin": {"xyz": 3, "rpy": 3},
    "axis": {"xyz": 3},
    "limit": {"lower": 1, "upper": 1, "effort": 1, "velocity": 1},
    "box": {"size": 3},
    "cylinder": {"radius": 1, "length": 1},
    "sphere": {"radius": 1},
    "mesh": {"filename": 0},
    "mass": {"value": 1},
    "inertia": {name: 1 for name in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
}
OPTIONAL_ATTRIBUTES = {"origin": ("xyz", "rpy"), "axis": ("xyz",), "limit": ("lower", "upper")}
SHAPES = ("box", "cylinder", "sphere", "mesh", "capsule")


class UrdfError(ValueError):
    """A file that is not a URDF of an arm the compiler can use; the message says why, briefly."""


@lru_cache(maxsize=None)
def shipped_models() -> tuple[str, ...]:
    return tuple(sorted(path.stem for path in ROBOTS_DIR.glob("*.urdf")))


def shipped_urdf(model: str) -> Path | None:
    return ROBOTS_DIR / f"{model}.urdf" if model in shipped_models() else None


def check_urdf(urdf: Path) -> "RobotModel":
    """The (cached) model of a URDF, checked first as XML, so that the usual mistakes never
    reach pinocchio's parser (which prints its complaints on stderr), then as an arm: a
    `tool0` flange and the chain inverse kinematics needs (docs/robots.md). Raises UrdfError."""
    from demo2prog.robots.ik import _chain

    _check_urdf_tree(_urdf_root(urdf))
    try:
        model = load_robot(str(urdf))
    except (ValueError, RuntimeError):
        raise UrdfError("pinocchio cannot read it as a robot model") from None
    if np.any(model.lower > model.upper):
        raise UrdfError("a joint's <limit lower=...> is above its upper=...")
    if np.any(model.velocity <= 0):
        raise UrdfError("a joint's <limit velocity=...> is not above 0")
    try:
        _chain(model)  # built once per model, here rather than in the middle of a compile
    except ValueError as error:
        raise UrdfError(shortened(str(error), 160)) from None
    return model


def _urdf_root(urdf: Path) -> ElementTree.Element:
    try:
        with urdf.open("rb") as stream:
            data = stream.read(MAX_URDF_BYTES + 1)
    except OSError as error:
        raise UrdfError(f"cannot read it: {error.strerror or error}") from None
    if len(data) > MAX_URDF_BYTES:
        raise UrdfError(f"more than {MAX_URDF_BYTES} bytes")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise UrdfError("not UTF-8 text, so not a URDF") from None
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise UrdfError("a URDF takes no document type or entity declarations")
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise UrdfError(f"not XML ({error})") from None
    if root.tag != "robot" or not root.get("name"):
        raise UrdfError("not a URDF: its root element is not <robot name=...>")
    return root


def _check_urdf_tree(root: ElementTree.Element) -> None:
    """Links with unique names, joints between them forming one tree, the numbers and
    attributes the parser needs, and the flange."""
    links = [link.get("name") for link in root.findall("link")]
    if not links or not all(links):
        raise UrdfError("a URDF needs links, each with a name")
    if len(set(links)) != len(links):
        raise UrdfError("two links have the same name")
    parents: dict[str, str] = {}
    for joint in root.findall("joint"):
        child, parent = _joint_links(joint, set(links))
        if child in parents:
            raise UrdfError(f"link '{shortened(child, 40)}' is the child of two joints")
        parents[child] = parent
    if not any(joint.get("type") != "fixed" for joint in root.findall("joint")):
        raise UrdfError("no joint moves")
    _check_one_tree(links, parents)
    for element in root.iter():
        _check_attributes(element)
    if FLANGE not in links:
        raise UrdfError(f"no link '{FLANGE}' (the flange)")


def _joint_links(joint: ElementTree.Element, links: set[str]) -> tuple[str, str]:
    name, kind = joint.get("name"), joint.get("type")
    what = f"joint '{shortened(name, 40)}'" if name else "a joint"
    if not name or kind not in JOINT_TYPES:
        raise UrdfError(f"{what} needs a name and a type ({', '.join(JOINT_TYPES)})")
    ends = [joint.find(tag) for tag in ("child", "parent")]
    names = [end.get("link") if end is not None else None for end in ends]
    if not all(n in links for n in names):
        raise UrdfError(f"{what}: its <parent link=...> and <child link=...> must be links of the file")
    limit = joint.find("limit")
    if kind in ("revolute", "prismatic") and (limit is None or limit.get("effort") is None or limit.get("velocity") is None):
        raise UrdfError(f"{what} is {kind}: it needs <limit effort=... velocity=...>")
    return names[0], names[1]


def _check_one_tree(links: list[str], parents: dict[str, str]) -> None:
    roots = [link for link in links if link not in parents]
    children: dict[str, list[str]] = {}
    for child, parent in parents.items():
        children.setdefault(parent, []).append(child)
    reached, todo = set(roots), list(roots)
    while todo:
        for child in children.get(todo.pop(), []):
            reached.add(child)
            todo.append(child)
    if len(roots) != 1 or len(reached) != len(links):
        raise UrdfError("its joints must join the links into one tree (one root link)")


def _check_attributes(element: ElementTree.Element) -> None:
    if element.tag == "geometry" and not any(child.tag in SHAPES for child in element):
        raise UrdfError(f"a <geometry> needs a shape ({', '.join(SHAPES)})")
    for attribute, count in URDF_ATTRIBUTES.get(element.tag, {}).items():
        value = element.get(attribute)
        if value is None:
            if attribute in OPTIONAL_ATTRIBUTES.get(element.tag, ()):
                continue
            raise UrdfError(f"<{element.tag}> needs '{attribute}'")
        if count and not _numbers(value, count):
            raise UrdfError(f"<{element.tag} {attribute}=...> must be {count} finite number(s), got '{shortened(value, 40)}'")


def _numbers(text: str, count: int) -> bool:
    parts = text.split()
    try:
        return len(parts) == count and all(math.isfinite(float(part)) for part in parts)
    except ValueError:
        return False


@dataclass
class RobotModel:
    name: str
    model: Any  # pinocchio.Model
    data: Any  # pinocchio.Data
    flange: int  # frame id of tool0
    lower: np.ndarray  # (J,) rad
    upper: np.ndarray
    velocity: np.ndarray  # (J,) rad/s
    joint_names: list[str]

    @staticmethod
    def load(urdf: Path) -> "RobotModel":
        import pinocchio as pin

        model = pin.buildModelFromUrdf(str(urdf))
        if not model.existFrame(FLANGE):
            raise ValueError(f"{urdf}: the URDF has no '{FLANGE}' frame (the flange)")
        return RobotModel(
            name=model.name,
            model=model,
            data=model.createData(),
            flange=model.getFrameId(FLANGE),
            lower=np.array(model.lowerPositionLimit),
            upper=np.array(model.upperPositionLimit),
            velocity=np.array(model.velocityLimit),
            joint_names=[n for n in model.names[1:]],
        )

    @property
    def dof(self) -> int:
        return int(self.model.nq)

    def flange_pose(self, q: np.ndarray) -> Pose:
        """The flange in the robot base frame."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        placement = self.data.oMf[self.flange]
        matrix = np.eye(4)
        matrix[:3, :3] = placement.rotation
        matrix[:3, 3] = placement.translation
        return Pose.from_matrix(matrix)

    def flange_poses(self, q: np.ndarray) -> np.ndarray:
        """(N, 4, 4) flange transforms for joint rows (N, J)."""
        return np.stack([self.flange_pose(row).matrix() for row in np.atleast_2d(q)])

    def inverse(self, target: Pose, seed: np.ndarray, iterations: int = 200, tolerance: float = 1e-6) -> np.ndarray | None:
        """Joint positions placing the flange at `target` (base frame), from `seed`; damped
        least squares within the joint limits. None when it does not converge."""
        import pinocchio as pin

        goal = pin.SE3(target.matrix()[:3, :3], target.p)
        q = np.clip(np.asarray(seed, dtype=float), self.lower, self.upper)
        for _ in range(iterations):
            pin.framesForwardKinematics(self.model, self.data, q)
            current = self.data.oMf[self.flange]
            error = pin.log6(current.actInv(goal)).vector
            if np.linalg.norm(error) < tolerance:
                return q
            jacobian = pin.computeFrameJacobian(self.model, self.data, q, self.flange, pin.ReferenceFrame.LOCAL)
            damping = 1e-4
            step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping * np.eye(6), error)
            q = np.clip(q + step, self.lower, self.upper)
        return None


@lru_cache(maxsize=None)
def load_robot(urdf: str) -> RobotModel:
    return RobotModel.load(Path(urdf))
