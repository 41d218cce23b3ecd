"""The cell in pybullet (DIRECT mode): robots from their URDFs, the tools on their flanges,
the objects as boxes of their sizes at their initial poses, and a table at z = 0.

Robots and tools are moved kinematically (joint states are set, tool bodies follow the
flange); objects are static until a release lets one settle under gravity. Collision
queries go through the broadphase first (`getOverlappingObjects`), then
`getClosestPoints` on the candidates only, so a step costs a few dozen queries.
"""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demo2prog.cell import Cell, EndEffector, Robot
from demo2prog.ir.geometry import Pose

TABLE_SIZE = (3.0, 3.0, 0.02)
TABLE_ID = "table"
PALM_RADIUS = 0.035  # m, the gripper body between flange and fingers
FINGER_LENGTH = 0.04  # m, from the finger tips (at the TCP) towards the flange
FINGER_THICKNESS = 0.008  # m, along the closing axis
FINGER_DEPTH = 0.02  # m, across it
WALL = 0.005  # m, walls and floor of a container
TOOL_RADIUS = 0.02  # m, a powered tool (spindle) from the flange to its tip
SETTLE_STEPS = 240  # at most 1 s at pybullet's 240 Hz for a released object to come to rest
SUPPORT_GAP = 0.001  # m: a released part this close above something rests on it
SETTLE_SPEED = 0.002  # m/s below which a released object is at rest
MIN_MASS = 0.01  # kg for objects the cell gives no mass
INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
COLOURS = {"robot": (0.93, 0.55, 0.14, 1.0), "tool": (0.25, 0.25, 0.28, 1.0), "object": (0.2, 0.45, 0.8, 1.0), "moved": (0.2, 0.7, 0.3, 1.0), "table": (0.62, 0.58, 0.52, 1.0)}


@dataclass
class SceneObject:
    id: str
    body: int
    size: tuple[float, float, float]
    mass: float


@dataclass
class ToolBodies:
    """The bodies of one end effector and where each sits in the flange frame."""

    device: EndEffector
    bodies: list[int]
    offsets: list[Pose]  # body pose in the flange frame
    fingers: tuple[int, int] | None = None  # the two finger bodies of a gripper (indices into bodies)


@dataclass
class SceneRobot:
    robot: Robot
    body: int
    joints: list[int]  # pybullet joint indices of the movable joints, in order
    flange: int  # link index of tool0
    checked_pairs: list[tuple[int, int]]  # link pairs checked for self-collision
    tools: dict[str, ToolBodies] = field(default_factory=dict)
    mounted: str | None = None  # the end effector on the flange
    standing: set[int] = field(default_factory=set)  # links touching the table at home (the robot stands on it)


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


class Scene:
    """A pybullet DIRECT client holding the cell. Close it (or use `with`)."""

    def __init__(self, cell: Cell, objects: dict[str, tuple[Pose, tuple[float, float, float], float]], containers: set[str] = frozenset()):
        from demo2prog.synth.render import _pybullet

        self.p = _pybullet()
        self.cell = cell
        self.client = self.p.connect(self.p.DIRECT)
        self._files = Path(tempfile.mkdtemp(prefix="demo2prog-validate-"))
        self.table = self._box(TABLE_SIZE, Pose((0.5, 0.0, -TABLE_SIZE[2] / 2)), 0.0, COLOURS["table"])
        self.objects: dict[str, SceneObject] = {}
        for object_id, (pose, size, mass) in sorted(objects.items()):
            body = self._open_box(size, pose) if object_id in containers else self._box(size, pose, 0.0, COLOURS["object"])
            self.objects[object_id] = SceneObject(object_id, body, size, max(mass, MIN_MASS))
        self.robots = {robot.id: self._robot(robot) for robot in cell.robots}
        self.names = {self.table: TABLE_ID} | {o.body: o.id for o in self.objects.values()}
        for robot in self.robots.values():
            self.names[robot.body] = robot.robot.id
            for tool in robot.tools.values():
                self.names.update({b: tool.device.id for b in tool.bodies})

    def __enter__(self) -> "Scene":
        return self

    def __exit__(self, *_) -> None:
        self.close()

    def close(self) -> None:
        import shutil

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

    def _robot(self, robot: Robot) -> SceneRobot:
        from demo2prog.robots import FLANGE

        urdf = _visual_urdf(Path(robot.urdf), self._files)
        p, c = self.p, self.client
        body = p.loadURDF(str(urdf), list(robot.base.position), list(robot.base.orientation), useFixedBase=True, physicsClientId=c)
        joints, flange = [], -1
        for index in range(p.getNumJoints(body, physicsClientId=c)):
            info = p.getJointInfo(body, index, physicsClientId=c)
            if info[2] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC):
                joints.append(index)
            if info[12].decode() == FLANGE:
                flange = index
        scene_robot = SceneRobot(robot, body, joints, flange, [])
        for device_id in robot.tools:
            scene_robot.tools[device_id] = self._tool(self.cell.end_effector(device_id))
        scene_robot.mounted = robot.tools[0] if robot.tools else None
        self.set_joints(scene_robot, np.array(robot.home))
        scene_robot.checked_pairs = self._self_pairs(scene_robot)
        scene_robot.standing = {pt[3] for pt in p.getClosestPoints(body, self.table, 0.0, physicsClientId=c)}
        for device_id, tool in scene_robot.tools.items():
            if device_id != scene_robot.mounted:
                self._park(tool)
        return scene_robot

    def _tool(self, device: EndEffector) -> ToolBodies:
        """A gripper: a palm cylinder and two fingers whose tips reach the TCP. Any other
        tool: one cylinder from the flange to the TCP."""
        tcp = device.tcp
        reach = float(np.linalg.norm(tcp.p))
        axis = tcp.p / reach if reach > 1e-6 else np.array([0.0, 0.0, 1.0])
        if device.max_width > 0:
            palm_length = max(reach - FINGER_LENGTH, 0.01)
            palm = Pose(tuple(axis * palm_length / 2), tcp.orientation)
            bodies = [self._cylinder(PALM_RADIUS, palm_length, palm)]
            offsets = [palm]
            for _ in range(2):
                bodies.append(self._box((FINGER_THICKNESS, FINGER_DEPTH, FINGER_LENGTH), Pose(), 0.0, COLOURS["tool"]))
                offsets.append(Pose())
            tool = ToolBodies(device, bodies, offsets, (1, 2))
            self.set_fingers(tool, device.max_width)
            return tool
        shaft = Pose(tuple(axis * reach / 2), tcp.orientation)
        return ToolBodies(device, [self._cylinder(TOOL_RADIUS, max(reach, 0.01), shaft)], [shaft])

    def set_fingers(self, tool: ToolBodies, width: float) -> None:
        """Finger inner faces `width` apart along the TCP x axis, tips at the TCP."""
        if tool.fingers is None:
            return
        for sign, index in zip((-1.0, 1.0), tool.fingers):
            centre = Pose((sign * (width / 2 + FINGER_THICKNESS / 2), 0.0, -FINGER_LENGTH / 2))
            tool.offsets[index] = tool.device.tcp.compose(centre)

    def _park(self, tool: ToolBodies) -> None:
        """A tool not on the flange stands far away (tool changers are not modelled)."""
        for body in tool.bodies:
            self.p.resetBasePositionAndOrientation(body, [0.0, 0.0, -50.0], [0, 0, 0, 1], physicsClientId=self.client)

    def _self_pairs(self, robot: SceneRobot) -> list[tuple[int, int]]:
        """Link pairs checked for self-collision: neither neighbours nor next-but-one in
        the chain (their shapes meet at the joints), and apart at the home position (pairs
        touching there touch by construction of the model)."""
        p, c = self.p, self.client
        links = [-1] + list(range(p.getNumJoints(robot.body, physicsClientId=c)))
        parents = {i: p.getJointInfo(robot.body, i, physicsClientId=c)[16] for i in links[1:]}
        pairs = []
        for a in links:
            for b in links:
                if b <= a or parents.get(b) == a or parents.get(a) == b or parents.get(parents.get(b, -2), -3) == a:
                    continue
                if not p.getClosestPoints(robot.body, robot.body, 0.0, a, b, physicsClientId=c):
                    pairs.append((a, b))
        return pairs

    # -- state

    def set_joints(self, robot: SceneRobot, q: np.ndarray) -> None:
        for index, value in zip(robot.joints, q):
            self.p.resetJointState(robot.body, index, float(value), physicsClientId=self.client)
        if robot.mounted is not None:
            flange = self.flange_pose(robot)
            tool = robot.tools[robot.mounted]
            for body, offset in zip(tool.bodies, tool.offsets):
                pose = flange.compose(offset)
                self.p.resetBasePositionAndOrientation(body, list(pose.position), list(pose.orientation), physicsClientId=self.client)

    def mount(self, robot: SceneRobot, device_id: str) -> None:
        if robot.mounted == device_id or device_id not in robot.tools:
            return
        if robot.mounted is not None:
            self._park(robot.tools[robot.mounted])
        robot.mounted = device_id

    def flange_pose(self, robot: SceneRobot) -> Pose:
        state = self.p.getLinkState(robot.body, robot.flange, computeForwardKinematics=True, physicsClientId=self.client)
        return Pose.from_arrays(np.array(state[4]), np.array(state[5]))

    def object_pose(self, object_id: str) -> Pose:
        position, orientation = self.p.getBasePositionAndOrientation(self.objects[object_id].body, physicsClientId=self.client)
        return Pose.from_arrays(np.array(position), np.array(orientation))

    def place_object(self, object_id: str, pose: Pose) -> None:
        self.p.resetBasePositionAndOrientation(self.objects[object_id].body, list(pose.position), list(pose.orientation), physicsClientId=self.client)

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

    def overlapping(self, body: int, link: int = -1) -> list[tuple[int, int]]:
        low, high = self.p.getAABB(body, link, physicsClientId=self.client)
        return list(self.p.getOverlappingObjects(low, high, physicsClientId=self.client) or [])

    def penetration(self, body_a: int, link_a: int, body_b: int, link_b: int, margin: float) -> float | None:
        """The deepest penetration (m, positive) of two shapes beyond `margin`, or None."""
        points = self.p.getClosestPoints(body_a, body_b, 0.0, link_a, link_b, physicsClientId=self.client)
        depth = max((-pt[8] for pt in points), default=0.0)
        return depth if depth > margin else None

    def touching(self, body_a: int, body_b: int, distance: float) -> bool:
        return bool(self.p.getClosestPoints(body_a, body_b, distance, physicsClientId=self.client))

    def link_name(self, robot: SceneRobot, link: int) -> str:
        if link < 0:
            return self.p.getBodyInfo(robot.body, physicsClientId=self.client)[0].decode()
        return self.p.getJointInfo(robot.body, link, physicsClientId=self.client)[12].decode()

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
