"""End-effector geometry as the collision model builds it.

A parallel gripper is a palm cylinder from the flange towards the TCP and two finger
plates whose tips reach the TCP, closing along the TCP x axis (the TCP z axis points
into the part): `length` from the tips towards the flange, `thickness` along the
closing axis, `depth` across it (TCP y). Any other tool (a screwdriver spindle) is a
body cylinder from the flange and a thin bit reaching the TCP (`bit: {length, radius}`).
The cell may give the real dimensions (`fingers`, `bit`, `body_radius`,
docs/cell-format.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2prog.ir.geometry import Pose
from demo2prog.paths import step_count

FINGER_LENGTH = 0.040  # m, from the finger tips (at the TCP) towards the flange
FINGER_THICKNESS = 0.008  # m, along the closing axis
FINGER_DEPTH = 0.020  # m, across it
PALM_RADIUS = 0.035  # m, the gripper body between flange and fingers
TOOL_RADIUS = 0.02  # m, the body of a powered tool (spindle)
BIT_LENGTH = 0.05  # m, its bit (a screwdriver's blade) before the TCP
BIT_RADIUS = 0.004  # m
MIN_PALM = 0.01  # m, the shortest palm or shaft modelled


@dataclass(frozen=True)
class Fingers:
    length: float = FINGER_LENGTH
    thickness: float = FINGER_THICKNESS
    depth: float = FINGER_DEPTH


@dataclass(frozen=True)
class Bit:
    length: float = BIT_LENGTH
    radius: float = BIT_RADIUS


@dataclass(frozen=True)
class ToolShape:
    """One rigid body of a tool: a box (`size`) or a cylinder (`radius`, `length`), at
    `pose` in the flange frame."""

    kind: str  # "box" | "cylinder"
    pose: Pose
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    length: float = 0.0


@dataclass(frozen=True)
class ToolGeometry:
    tcp: Pose  # in the flange frame
    fingers: Fingers | None  # None: a tool without fingers
    body_radius: float
    bit: Bit | None = None  # a tool without fingers: its bit before the TCP

    @property
    def has_fingers(self) -> bool:
        return self.fingers is not None

    def _axis(self) -> tuple[np.ndarray, float]:
        reach = float(np.linalg.norm(self.tcp.p))
        return (self.tcp.p / reach if reach > 1e-6 else np.array([0.0, 0.0, 1.0])), reach

    def body(self) -> ToolShape:
        """The palm (gripper) or the body (other tools), from the flange to the fingers or the bit."""
        axis, reach = self._axis()
        tip = self.fingers.length if self.fingers else (self.bit.length if self.bit else 0.0)
        length = max(reach - tip, MIN_PALM)
        return ToolShape("cylinder", Pose(tuple(axis * length / 2), self.tcp.orientation), radius=self.body_radius, length=length)

    def bit_shape(self) -> ToolShape | None:
        """A tool's bit: from the end of its body to the TCP."""
        if self.fingers or self.bit is None:
            return None
        axis, reach = self._axis()
        length = min(self.bit.length, reach)
        return ToolShape("cylinder", Pose(tuple(axis * (reach - length / 2)), self.tcp.orientation), radius=self.bit.radius, length=max(length, MIN_PALM))

    def finger_shapes(self, opening: float) -> list[ToolShape]:
        """The two fingers with their inner faces `opening` m apart, in the flange frame."""
        if self.fingers is None:
            return []
        f = self.fingers
        return [
            ToolShape("box", self.tcp.compose(finger_in_tcp(f, opening, sign)), size=(f.thickness, f.depth, f.length))
            for sign in (-1.0, 1.0)
        ]


def finger_in_tcp(fingers: Fingers, opening: float, sign: float) -> Pose:
    """Centre of one finger plate in the TCP frame (sign -1: the -x finger)."""
    return Pose((sign * (opening / 2 + fingers.thickness / 2), 0.0, -fingers.length / 2))


def tool_geometry(device) -> ToolGeometry:
    """The geometry of a cell end effector (demo2prog.cell.EndEffector)."""
    if device.max_width > 0:
        return ToolGeometry(device.tcp, device.fingers or Fingers(), device.body_radius or PALM_RADIUS)
    return ToolGeometry(device.tcp, None, device.body_radius or TOOL_RADIUS, device.bit or Bit())


def opening_steps(start: float, end: float, thickness: float) -> list[float]:
    """Finger openings from `start` out to `end` (m), no further apart than a finger is
    thick, so that checking each covers the volume the fingers sweep; only `end` when
    they close or stay."""
    if end <= start + 1e-9 or thickness <= 0:
        return [end]
    count = step_count(end - start, thickness)
    return [start + (end - start) * k / count for k in range(1, count + 1)]
