"""The cell in pybullet (DIRECT mode): robots from their URDFs, the tools on their flanges,
the objects as boxes of their sizes (containers as open boxes), and a table at z = 0.

Robots and tools are moved kinematically (joint states are set, tool bodies follow the
flange); objects are static until a release lets one settle under gravity. A contact
query goes through the broadphase first (`getOverlappingObjects`), then
`getClosestPoints` on the candidates only, so a query costs a few dozen calls.

Every stage asks the same question, `World.contact`: does the arm, its tool or the part
it carries come closer to anything than the `Clearance` allows? The validator tolerates
contacts shallower than a millimetre (the shapes are approximate); a compile keeps gaps.
What may touch is the same for both (`_exempt`): the tool and its part touch each other
and the flange, and the work object of the motion (the part being taken, the rail it
goes onto).
"""

from __future__ import annotations

import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demo2prog.cell import Cell, Robot
from demo2prog.collision.tools import ToolGeometry, ToolShape, finger_in_tcp, tool_geometry
from demo2prog.ir.geometry import Pose

TABLE_SIZE = (3.0, 3.0, 0.02)
TABLE_ID = "table"
WALL = 0.005  # m, walls and floor of a container
STANDING_GAP = 0.01  # m: links this close to the table at home stand on it (the base, the shoulder)
SETTLE_STEPS = 240  # at most 1 s at pybullet's 240 Hz for a released object to come to rest
SUPPORT_GAP = 0.001  # m: a released part this close above something rests on it
SETTLE_SPEED = 0.002  # m/s below which a released object is at rest
MIN_MASS = 0.01  # kg for objects the cell gives no mass
PARKED = (0.0, 0.0, -50.0)  # where tools not on a flange (and probes not in use) wait
INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
COLOURS = {"robot": (0.93, 0.55, 0.14, 1.0), "tool": (0.25, 0.25, 0.28, 1.0), "object": (0.2, 0.45, 0.8, 1.0), "moved": (0.2, 0.7, 0.3, 1.0), "table": (0.62, 0.58, 0.52, 1.0)}


@dataclass(frozen=True)
class Clearance:
    """How close (m) the arm's links, its tool and the part it holds may come to anything
    else, and the arm to itself. Negative: a penetration shallower than that is touching."""

    arm: float
    tool: float
    held: float
    self_collision: float

    def widest(self) -> float:
        return max(self.arm, self.tool, self.held, 0.0)


# The validator: contacts deeper than 1 mm are collisions (the shapes are approximate).
VALIDATION = Clearance(arm=-0.001, tool=-0.001, held=-0.001, self_collision=-0.001)
# A compiled motion: the arm keeps a few millimetres; the tool and the part may touch (a
# part goes down beside its neighbour, the fingers beside the neighbour's end) but stay
# 0.2 mm inside the validator's tolerance (the compile runs the validator's own model).
COMPILED = Clearance(arm=0.003, tool=-0.0008, held=-0.0008, self_collision=0.0)
# A planned free motion keeps a margin all round.
PLANNED = Clearance(arm=0.01, tool=0.006, held=0.006, self_collision=0.002)


@dataclass(frozen=True)
class Contact:
    """The first thing a mover comes too close to; `distance` < 0 is a penetration depth."""

    mover: str
    other: str
    distance: float
    self_collision: bool = False
    other_robot: str | None = None  # the robot whose link it is, when it is one

    def __str__(self) -> str:
        if self.distance < 0:
            what = f"{self.mover} hits {self.other} ({-self.distance * 1000:.1f} mm deep)"
        else:
            what = f"{self.mover} comes within {self.distance * 1000:.1f} mm of {self.other}"
        return f"self-collision: {what}" if self.self_collision else what

    @property
    def pair(self) -> str:
        """What touches what, without the depth."""
        return f"{self.mover} / {self.other}"


@dataclass(frozen=True)
class ObjectShape:
    """An object of the scene: its box where it starts, its mass, and whether it is a
    container (an open box the demonstration puts parts into)."""

    pose: Pose
    size: tuple[float, float, float]
    mass: float = 0.0
    container: bool = False


@dataclass
class WorldObject:
    id: str
    body: int
    size: tuple[float, float, float]
    mass: float
    container: bool = False


@dataclass
class ToolBodies:
    """The bodies of one end effector and where each sits in the flange frame."""

    device: object  # cell.EndEffector
    geometry: ToolGeometry
    bodies: list[int]
    offsets: list[tuple[tuple[float, ...], tuple[float, ...]]]  # (position, quaternion) in the flange frame
    fingers: tuple[int, int] | None = None  # indices into bodies of the two fingers
    opening: float = 0.0


@dataclass
class WorldRobot:
    robot: Robot
    body: int
    joints: list[int]  # pybullet joint indices of the movable joints, in order
    flange: int  # link index of tool0
    flange_links: frozenset[int]  # tool0 and its parent link: the tool is fixed to them
    links: list[int]  # -1 (the base) and every link
    link_names: dict[int, str]
    checked_pairs: list[tuple[int, int]] = field(default_factory=list)  # link pairs checked for self-collision
    tools: dict[str, ToolBodies] = field(default_factory=dict)
    mounted: str | None = None  # the end effector on the flange
    standing: set[int] = field(default_factory=set)  # links standing on the table at home
    q: np.ndarray | None = None

    @property
    def link_labels(self) -> list[tuple[int, str]]:
        """(link, "robot link_name") of every link, for contact messages."""
        if not hasattr(self, "_labels"):
            self._labels = [(link, f"{self.robot.id} {self.link_names[link]}") for link in self.links]
        return self._labels


@dataclass(frozen=True)
class Held:
    """The part a gripper holds: `carries` False for a second gripper on a part the other arm carries."""

    object_id: str
    carries: bool = True


def _visual_urdf(urdf: Path, directory: Path) -> Path:
    """A copy of the URDF whose links show their collision shapes (TinyRenderer draws
    visual shapes only; the shipped models have none)."""
    text = urdf.read_text()
    colour = " ".join(str(c) for c in COLOURS["robot"])

    def visual(match: re.Match) -> str:
        body = match.group(1)
        return f"<collision>{body}</collision><visual>{body}<material name=\"arm\"><color rgba=\"{colour}\"/></material></visual>"

    if "<visual" not in text:
        text = re.sub(r"<collision>(.*?)</collision>", visual, text, flags=re.S)
    if "<inertial" not in text:  # pybullet warns on stdout about links without one
        text = re.sub(r'<link name="([^"]+)"\s*/>', r'<link name="\1"></link>', text)
        text = re.sub(r'(<link name="[^"]+">)', r'\1' + INERTIAL, text)
    path = directory / urdf.name
    path.write_text(text)
    return path


class World:
    """A pybullet DIRECT client holding the cell. Close it (or use `with`)."""

    def __init__(self, cell: Cell, objects: dict[str, ObjectShape]):
        from demo2prog.synth.render import _pybullet

        self.p = _pybullet()
        self.cell = cell
        self.client = self.p.connect(self.p.DIRECT)
        self._files = Path(tempfile.mkdtemp(prefix="demo2prog-world-"))
        self.table = self._box(TABLE_SIZE, Pose((0.5, 0.0, -TABLE_SIZE[2] / 2)), 0.0, COLOURS["table"])
        self.objects: dict[str, WorldObject] = {}
        for object_id, shape in sorted(objects.items()):
            body = self._open_box(shape.size, shape.pose) if shape.container else self._box(shape.size, shape.pose, 0.0, COLOURS["object"])
            self.objects[object_id] = WorldObject(object_id, body, tuple(shape.size), max(shape.mass, MIN_MASS), shape.container)
        self.robots = {robot.id: self._robot(robot) for robot in cell.robots}
        self.names = {self.table: TABLE_ID} | {o.body: o.id for o in self.objects.values()}
        self._robot_of_body = {r.body: r for r in self.robots.values()}
        self._owner = {r.body: r.robot.id for r in self.robots.values()} | {b: r.robot.id for r in self.robots.values() for t in r.tools.values() for b in t.bodies}
        for robot in self.robots.values():
            self.names[robot.body] = robot.robot.id
            for tool in robot.tools.values():
                self.names.update({b: tool.device.id for b in tool.bodies})
        self._probes: dict[str, ToolBodies] = {}
        self._initial = {object_id: shape.pose for object_id, shape in objects.items()}

    def restore_objects(self) -> None:
        """Every object back where it starts."""
        for object_id, pose in self._initial.items():
            self.place_object(object_id, pose)

    def reset(self) -> None:
        """Objects back where they start, robots at home with their first tool, fingers open."""
        self.restore_objects()
        for object_id in self._initial:
            self.colour(object_id, "object")
        for robot in self.robots.values():
            for device_id, tool in robot.tools.items():
                _open(tool, tool.device.max_width)
                self._park(tool)
            robot.mounted = None
            if robot.robot.tools:
                self.mount(robot, robot.robot.tools[0])
            self.set_joints(robot, np.array(robot.robot.home))

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *_) -> None:
        self.close()

    def close(self) -> None:
        if self.client is not None:
            self.p.disconnect(self.client)
            self.client = None
        shutil.rmtree(self._files, ignore_errors=True)

    # -- building

    def _box(self, size, pose: Pose, mass: float, rgba) -> int:
        half = [max(s, 1e-4) / 2 for s in size]
        collision = self.p.createCollisionShape(self.p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
        visual = self.p.createVisualShape(self.p.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba), physicsClientId=self.client)
        return self.p.createMultiBody(mass, collision, visual, list(pose.position), list(pose.orientation), physicsClientId=self.client)

    def _open_box(self, size, pose: Pose) -> int:
        """A container: a floor and four walls WALL thick, open at the top."""
        x, y, z = size
        t = min(WALL, x / 4, y / 4, z / 4)
        halves = [(x / 2, y / 2, t / 2), (t / 2, y / 2, z / 2), (t / 2, y / 2, z / 2), (x / 2, t / 2, z / 2), (x / 2, t / 2, z / 2)]
        centres = [(0, 0, -z / 2 + t / 2), (-x / 2 + t / 2, 0, 0), (x / 2 - t / 2, 0, 0), (0, -y / 2 + t / 2, 0), (0, y / 2 - t / 2, 0)]
        boxes = [self.p.GEOM_BOX] * 5
        collision = self.p.createCollisionShapeArray(boxes, halfExtents=halves, collisionFramePositions=centres, physicsClientId=self.client)
        visual = self.p.createVisualShapeArray(boxes, halfExtents=halves, visualFramePositions=centres, rgbaColors=[list(COLOURS["object"])] * 5, physicsClientId=self.client)
        return self.p.createMultiBody(0.0, collision, visual, list(pose.position), list(pose.orientation), physicsClientId=self.client)

    def _cylinder(self, radius: float, length: float, pose: Pose) -> int:
        collision = self.p.createCollisionShape(self.p.GEOM_CYLINDER, radius=radius, height=length, physicsClientId=self.client)
        visual = self.p.createVisualShape(self.p.GEOM_CYLINDER, radius=radius, length=length, rgbaColor=list(COLOURS["tool"]), physicsClientId=self.client)
        return self.p.createMultiBody(0.0, collision, visual, list(pose.position), list(pose.orientation), physicsClientId=self.client)

    def _shape(self, shape: ToolShape) -> int:
        if shape.kind == "box":
            return self._box(shape.size, Pose(PARKED), 0.0, COLOURS["tool"])
        return self._cylinder(shape.radius, shape.length, Pose(PARKED))

    def _robot(self, robot: Robot) -> WorldRobot:
        from demo2prog.robots import FLANGE

        urdf = _visual_urdf(Path(robot.urdf), self._files)
        p, c = self.p, self.client
        body = p.loadURDF(str(urdf), list(robot.base.position), list(robot.base.orientation), useFixedBase=True, physicsClientId=c)
        joints, flange, names = [], -1, {}
        count = p.getNumJoints(body, physicsClientId=c)
        parents = {}
        for index in range(count):
            info = p.getJointInfo(body, index, physicsClientId=c)
            if info[2] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC):
                joints.append(index)
            names[index] = info[12].decode()
            parents[index] = info[16]
            if names[index] == FLANGE:
                flange = index
        names[-1] = p.getBodyInfo(body, physicsClientId=c)[0].decode()
        world_robot = WorldRobot(robot, body, joints, flange, frozenset({flange, parents.get(flange, -1)}), [-1, *range(count)], names)
        for device_id in robot.tools:
            world_robot.tools[device_id] = self._tool(self.cell.end_effector(device_id))
        world_robot.mounted = robot.tools[0] if robot.tools else None
        self.set_joints(world_robot, np.array(robot.home))
        world_robot.checked_pairs = self._self_pairs(world_robot, parents)
        world_robot.standing = {pt[3] for pt in p.getClosestPoints(body, self.table, STANDING_GAP, physicsClientId=c)}
        for device_id, tool in world_robot.tools.items():
            if device_id != world_robot.mounted:
                self._park(tool)
        return world_robot

    def _tool(self, device) -> ToolBodies:
        geometry = tool_geometry(device)
        shapes = [geometry.body()]
        fingers = None
        if geometry.has_fingers:
            shapes += geometry.finger_shapes(device.max_width)
            fingers = (1, 2)
        elif geometry.bit_shape() is not None:
            shapes.append(geometry.bit_shape())
        tool = ToolBodies(device, geometry, [self._shape(s) for s in shapes], [(s.pose.position, s.pose.orientation) for s in shapes], fingers)
        tool.opening = device.max_width
        return tool

    def _park(self, tool: ToolBodies) -> None:
        """A tool not on the flange stands far away (tool changers are not modelled)."""
        for body in tool.bodies:
            self.p.resetBasePositionAndOrientation(body, list(PARKED), [0, 0, 0, 1], physicsClientId=self.client)

    def _self_pairs(self, robot: WorldRobot, parents: dict[int, int]) -> list[tuple[int, int]]:
        """Link pairs checked for self-collision: neither neighbours nor next-but-one in
        the chain (their shapes meet at the joints), and apart at the home position (pairs
        touching there touch by construction of the model)."""
        p, c = self.p, self.client
        pairs = []
        for a in robot.links:
            for b in robot.links:
                if b <= a or parents.get(b) == a or parents.get(a) == b or parents.get(parents.get(b, -2), -3) == a:
                    continue
                if not p.getClosestPoints(robot.body, robot.body, 0.0, a, b, physicsClientId=c):
                    pairs.append((a, b))
        return pairs

    # -- state

    def robot(self, robot_id: str) -> WorldRobot:
        return self.robots[robot_id]

    def set_joints(self, robot: WorldRobot, q: np.ndarray) -> None:
        p, c = self.p, self.client
        for index, value in zip(robot.joints, q):
            p.resetJointState(robot.body, index, float(value), physicsClientId=c)
        robot.q = np.asarray(q, dtype=float)
        if robot.mounted is not None:
            self._follow_flange(robot, robot.tools[robot.mounted])

    def _follow_flange(self, robot: WorldRobot, tool: ToolBodies) -> None:
        p, c = self.p, self.client
        state = p.getLinkState(robot.body, robot.flange, computeForwardKinematics=True, physicsClientId=c)
        position, orientation = state[4], state[5]
        for body, (offset_p, offset_q) in zip(tool.bodies, tool.offsets):
            at, turned = p.multiplyTransforms(position, orientation, offset_p, offset_q)
            p.resetBasePositionAndOrientation(body, at, turned, physicsClientId=c)

    def mount(self, robot: WorldRobot, device_id: str) -> None:
        if robot.mounted == device_id or device_id not in robot.tools:
            return
        if robot.mounted is not None:
            self._park(robot.tools[robot.mounted])
        robot.mounted = device_id
        if robot.q is not None:
            self._follow_flange(robot, robot.tools[device_id])

    def set_fingers(self, robot: WorldRobot, device_id: str, width: float) -> None:
        """Finger inner faces `width` apart along the TCP x axis, tips at the TCP."""
        tool = robot.tools.get(device_id)
        if tool is None or tool.fingers is None:
            return
        _open(tool, width)
        if robot.mounted == device_id and robot.q is not None:
            self._follow_flange(robot, tool)

    def flange_pose(self, robot: WorldRobot) -> Pose:
        state = self.p.getLinkState(robot.body, robot.flange, computeForwardKinematics=True, physicsClientId=self.client)
        return Pose.from_arrays(np.array(state[4]), np.array(state[5]))

    def tcp_position(self, robot: WorldRobot, tcp: Pose) -> np.ndarray:
        """The world position of a TCP (`tcp`: in the flange frame) where the arm is."""
        p = self.p
        state = p.getLinkState(robot.body, robot.flange, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(p.multiplyTransforms(state[4], state[5], tcp.position, tcp.orientation)[0])

    def object_pose(self, object_id: str) -> Pose:
        position, orientation = self.p.getBasePositionAndOrientation(self.objects[object_id].body, physicsClientId=self.client)
        return Pose.from_arrays(np.array(position), np.array(orientation))

    def place_object(self, object_id: str, pose: Pose) -> None:
        self.p.resetBasePositionAndOrientation(self.objects[object_id].body, list(pose.position), list(pose.orientation), physicsClientId=self.client)

    def carry(self, robot: WorldRobot, object_id: str, grip: Pose) -> None:
        """The held part where the flange holds it (`grip`: the part in the flange frame)."""
        p, c = self.p, self.client
        state = p.getLinkState(robot.body, robot.flange, computeForwardKinematics=True, physicsClientId=c)
        at, turned = p.multiplyTransforms(state[4], state[5], grip.position, grip.orientation)
        p.resetBasePositionAndOrientation(self.objects[object_id].body, at, turned, physicsClientId=c)

    def supported(self, object_id: str) -> bool:
        """Whether something touches the object (within SUPPORT_GAP) below its centre."""
        item = self.objects[object_id]
        centre = self.object_pose(object_id).p
        others = [o.body for o in self.objects.values() if o.id != object_id] + [self.table]
        for body in others:
            for point in self.p.getClosestPoints(item.body, body, SUPPORT_GAP, physicsClientId=self.client):
                if point[5][2] < centre[2] - 1e-4:
                    return True
        return False

    def settle(self, object_id: str) -> Pose:
        """A released object that rests on something (or is pressed into it: snap fits and
        studs are not modelled) stays where it is; one with nothing under it falls under
        gravity until it comes to rest (everything else stays put)."""
        if self.supported(object_id):
            return self.object_pose(object_id)
        p, c, item = self.p, self.client, self.objects[object_id]
        p.changeDynamics(item.body, -1, mass=item.mass, physicsClientId=c)
        p.resetBaseVelocity(item.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        for step in range(SETTLE_STEPS):
            p.stepSimulation(physicsClientId=c)
            if step > 10 and np.linalg.norm(p.getBaseVelocity(item.body, physicsClientId=c)[0]) < SETTLE_SPEED:
                break
        p.setGravity(0, 0, 0, physicsClientId=c)
        p.changeDynamics(item.body, -1, mass=0.0, physicsClientId=c)
        p.resetBaseVelocity(item.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        return self.object_pose(object_id)

    def colour(self, object_id: str, kind: str) -> None:
        self.p.changeVisualShape(self.objects[object_id].body, -1, rgbaColor=list(COLOURS[kind]), physicsClientId=self.client)

    # -- queries

    def contact(
        self, robot: WorldRobot, allowed: set[str], clearance: Clearance, held: Held | None = None,
        shared: frozenset[tuple[int, int]] = frozenset(), tool_only: bool = False, links_only: bool = False,
    ) -> Contact | None:  # fmt: skip
        """The first of the arm's links, its tool's bodies and the part it carries (`held`)
        that comes closer to anything than `clearance` allows, then the arm with itself.
        `allowed`: objects the tool and the part may touch (the motion's work object);
        `shared`: (part, tool body) pairs of a part another gripper holds too;
        `tool_only` / `links_only`: only the tool's bodies / only the arm's links."""
        movers, gripping = self._movers(robot, clearance, held, tool_only)
        if links_only:
            movers = [m for m in movers if m[0] == robot.body]
        exempt = self._exempt_rule(robot, gripping, {self.objects[o].body for o in allowed if o in self.objects}, shared)
        hit = self._first_contact(movers, exempt)
        if hit is not None or tool_only:
            return hit
        return self._self_contact(robot, clearance.self_collision)

    def _movers(self, robot: WorldRobot, clearance: Clearance, held: Held | None, tool_only: bool) -> tuple[list[tuple[int, int, str, float]], set[int]]:
        movers: list[tuple[int, int, str, float]] = []
        if not tool_only:
            movers = [(robot.body, link, label, clearance.arm) for link, label in robot.link_labels]
        gripping: set[int] = set()
        if robot.mounted is not None:
            tool = robot.tools[robot.mounted]
            gripping |= set(tool.bodies)
            label = f"tool '{tool.device.id}'"
            movers += [(b, -1, label, clearance.tool) for b in tool.bodies]
        if held is not None:  # a part another arm carries is that arm's to check
            body = self.objects[held.object_id].body
            gripping.add(body)
            if held.carries and not tool_only:
                movers.append((body, -1, f"held '{held.object_id}'", clearance.held))
        return movers, gripping

    def _exempt_rule(self, robot: WorldRobot, gripping: set[int], allowed: set[int], shared: frozenset[tuple[int, int]]):
        """Contacts that are part of the job: the tool with its flange and with what it holds,
        the tool and the held part with the motion's work object; a robot standing on the table."""

        def exempt(body: int, link: int, other: int, other_link: int) -> bool:
            if other == body and body == robot.body:
                return True  # self-collision is checked on its own
            if body in gripping and (other in gripping or other in allowed):
                return True
            if body in gripping and other == robot.body and other_link in robot.flange_links:
                return True
            if body == robot.body and other in gripping and link in robot.flange_links:
                return True
            if (body, other) in shared or (other, body) in shared:
                return True
            return body == robot.body and link in robot.standing and other == self.table

        return exempt

    def _first_contact(self, movers: list[tuple[int, int, str, float]], exempt) -> Contact | None:
        p, c = self.p, self.client
        for body, link, label, margin in movers:
            reach = max(margin, 0.0)
            low, high = p.getAABB(body, link, physicsClientId=c)
            low, high = [v - reach for v in low], [v + reach for v in high]
            for other, other_link in p.getOverlappingObjects(low, high, physicsClientId=c) or []:
                if exempt(body, link, other, other_link):
                    continue
                points = p.getClosestPoints(body, other, reach, link, other_link, physicsClientId=c)
                if not points:
                    continue
                distance = min(pt[8] for pt in points)
                if distance < margin:
                    return Contact(label, self.name_of(other, other_link), float(distance), other_robot=self._owner.get(other))
        return None

    def _self_contact(self, robot: WorldRobot, margin: float) -> Contact | None:
        p, c = self.p, self.client
        reach = max(margin, 0.0)
        for a, b in robot.checked_pairs:
            points = p.getClosestPoints(robot.body, robot.body, reach, a, b, physicsClientId=c)
            if points:
                distance = min(pt[8] for pt in points)
                if distance < margin:
                    return Contact(robot.link_names[a], robot.link_names[b], float(distance), self_collision=True)
        return None

    def touching(self, body_a: int, body_b: int, distance: float) -> bool:
        return bool(self.p.getClosestPoints(body_a, body_b, distance, physicsClientId=self.client))

    def name_of(self, body: int, link: int) -> str:
        robot = self._robot_of_body.get(body)
        if robot is not None:
            return f"{robot.robot.id} {robot.link_names.get(link, str(link))}"
        return f"'{self.names.get(body, f'body {body}')}'"

    # -- a tool on its own (lowering: where the fingers fit before any arm is solved)

    def probe(self, device_id: str, tcp: Pose, opening: float, allowed: set[str], margin: float, held: str | None = None) -> Contact | None:
        """Whether the end effector alone, its TCP at `tcp` (world) and its fingers open
        `opening` m, comes closer than `margin` to anything but `allowed` (and the part
        it holds, `held`, which it carries along)."""
        tool = self._probe(device_id)
        _open(tool, opening)
        p, c = self.p, self.client
        flange = tcp.compose(tool.geometry.tcp.inverse())
        for body, (offset_p, offset_q) in zip(tool.bodies, tool.offsets):
            at, turned = p.multiplyTransforms(flange.position, flange.orientation, offset_p, offset_q)
            p.resetBasePositionAndOrientation(body, at, turned, physicsClientId=c)
        ignored = set(tool.bodies) | {self.objects[o].body for o in allowed if o in self.objects}
        if held is not None and held in self.objects:
            ignored.add(self.objects[held].body)
        movers = [(b, -1, f"tool '{device_id}'", margin) for b in tool.bodies]
        try:
            return self._first_contact(movers, lambda body, link, other, other_link: other in ignored)
        finally:
            self._park(tool)

    def _probe(self, device_id: str) -> ToolBodies:
        if device_id not in self._probes:
            tool = self._tool(self.cell.end_effector(device_id))
            self._park(tool)
            self._probes[device_id] = tool
            self.names.update({b: f"probe {device_id}" for b in tool.bodies})
        return self._probes[device_id]

    # -- pictures

    def snapshot(self, width: int = 320, height: int = 240) -> np.ndarray:
        """An RGB image (H, W, 3) of the cell from above and in front (TinyRenderer)."""
        p, c = self.p, self.client
        centre, extent = self._extent()
        view = p.computeViewMatrixFromYawPitchRoll(list(centre), max(0.8, 1.5 * extent), 35.0, -40.0, 0.0, 2, physicsClientId=c)
        projection = p.computeProjectionMatrixFOV(45.0, width / height, 0.05, 6.0, physicsClientId=c)
        image = p.getCameraImage(width, height, view, projection, renderer=p.ER_TINY_RENDERER, physicsClientId=c)[2]
        return np.asarray(image, dtype=np.uint8).reshape(height, width, 4)[..., :3]

    def _extent(self) -> tuple[np.ndarray, float]:
        """The middle of the robot bases and objects, and the size of their spread (m)."""
        points = np.array([r.robot.base.p for r in self.robots.values()] + [self.object_pose(o).p for o in self.objects]).reshape(-1, 3)
        if not len(points):
            return np.array([0.0, 0.0, 0.1]), 1.0
        low, high = points.min(axis=0), points.max(axis=0)
        centre = (low + high) / 2
        return np.array([centre[0], centre[1], 0.15]), float(np.linalg.norm(high[:2] - low[:2]))


def _open(tool: ToolBodies, width: float) -> None:
    """Set the finger offsets of a gripper for inner faces `width` apart."""
    if tool.fingers is None:
        return
    tool.opening = width
    for sign, index in zip((-1.0, 1.0), tool.fingers):
        pose = tool.geometry.tcp.compose(finger_in_tcp(tool.geometry.fingers, width, sign))
        tool.offsets[index] = (pose.position, pose.orientation)


def scene_objects(initial: dict[str, Pose], sizes: dict[str, tuple | None], masses: dict[str, float], placements: list[tuple[str, str, Pose]]) -> tuple[dict[str, ObjectShape], list[str]]:
    """The objects of the cell's model: every object with a size where it starts;
    containers (open boxes) are those the demonstration puts a part into (the part's place
    pose inside the object's box, below its top). Returns the shapes and notes on objects
    left out."""
    containers = set()
    for _part, destination, placed in placements:
        if destination not in initial or sizes.get(destination) is None:
            continue
        inside = placed.relative_to(initial[destination]).p
        half = np.array(sizes[destination]) / 2
        if np.all(np.abs(inside[:2]) < half[:2]) and -half[2] < inside[2] < half[2] - 0.002:
            containers.add(destination)
    shapes, notes = {}, []
    for object_id, pose in sorted(initial.items()):
        size = sizes.get(object_id)
        if size is None:
            notes.append(f"object '{object_id}' has no size in the cell and is left out of the scene")
            continue
        shapes[object_id] = ObjectShape(pose, tuple(size), masses.get(object_id) or 0.0, object_id in containers)
    return shapes, notes
