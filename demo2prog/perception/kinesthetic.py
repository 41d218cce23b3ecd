"""Kinesthetic teaching: the robot's own joints become a TCP track in the world frame.

The robot is the cell robot whose URDF joint names are the recording's /joint_states
names (in any order). Its TCP is the flange (forward kinematics with pinocchio) composed
with its first end effector's TCP; the gripper state comes from /demo/gripper.
"""

from __future__ import annotations

import numpy as np

from demo2prog.cell import Cell, Robot
from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.features import TcpTrack
from demo2prog.ir.recording import Recording
from demo2prog.perception import quats_from_matrices
from demo2prog.perception.filters import derivative, moving_average
from demo2prog.robots import RobotModel


def robot_track(recording: Recording, cell: Cell, demo: str, models: dict[str, RobotModel]) -> TcpTrack:
    joints = recording.joints
    robot, order = _led_robot(recording, cell, demo, models)
    q = joints.position[:, order]
    model = models[robot.id]
    flange = model.flange_poses(q)  # (N, 4, 4) in the robot base frame
    tcp = cell.end_effector(robot.tools[0]).tcp.matrix() if robot.tools else np.eye(4)
    world = robot.base.matrix()[None] @ flange @ tcp[None]
    position = world[:, :3, 3]
    smoothed = moving_average(position, 5)
    speed = np.linalg.norm(derivative(smoothed, joints.t_ns), axis=1)
    closed = _gripper_closed(recording, robot, joints.t_ns, single=len(cell.robots) == 1)
    return TcpTrack(robot.id, joints.t_ns, q, position, quats_from_matrices(world[:, :3, :3]), speed, closed)


def _led_robot(recording: Recording, cell: Cell, demo: str, models: dict[str, RobotModel]) -> tuple[Robot, list[int]]:
    names = recording.joints.names
    for robot in cell.robots:
        expected = models[robot.id].joint_names
        if sorted(expected) == sorted(names):
            return robot, [names.index(n) for n in expected]
    listed = ", ".join(names)
    raise DemoError(demo, f"no robot of the cell has the joints {listed} (the recorded arm must be a cell robot)", Location(topic="/joint_states"))


def _gripper_closed(recording: Recording, robot: Robot, t_ns: np.ndarray, single: bool) -> np.ndarray:
    """Per frame: closed after a "closed" event of this robot's gripper (any event in a one-robot cell)."""
    events = [e for e in recording.gripper if single or e.arm == robot.id]
    closed = np.zeros(len(t_ns), dtype=bool)
    for event in sorted(events, key=lambda e: e.t_ns):
        closed[t_ns >= event.t_ns] = event.state == "closed"
    return closed
