"""Program IR: robot-level primitives per robot, before a backend prints them.

Targets are expressed relative to work objects (object frames) and tools relative to
the robot flange, so a backend can print them natively. Every instruction carries a
`SourceRef` back to the demonstration segment it came from.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Union

from demo2prog.ir.codec import tagged
from demo2prog.ir.geometry import Pose


@dataclass(frozen=True)
class SourceRef:
    segment: str  # composite action id in the demonstration, e.g. "a03"
    task: str  # task id, e.g. "t03"
    start_s: float  # demonstration time range, seconds since the recording started
    end_s: float

    def describe(self) -> str:
        return f"{self.segment} {self.start_s:.2f}-{self.end_s:.2f}s"


@dataclass
class ToolFrame:
    name: str
    device: str  # gripper or tool id in the cell
    tcp: Pose  # in the robot flange frame
    mass: float  # kg, including anything the tool carries permanently
    cog: tuple[float, float, float]  # in the flange frame


@dataclass
class WorkObject:
    name: str
    object_id: str  # cell / recording object this frame belongs to
    pose: Pose  # in the robot base frame


@dataclass
class Target:
    name: str
    wobj: str  # WorkObject name
    pose: Pose  # TCP pose relative to the work object
    joints: tuple[float, ...] | None = None  # the arm's joints there, when known (taught points)


@dataclass
class MoveAbsJ:
    """Joint move to joint positions (home)."""

    OP: ClassVar[str] = "MoveAbsJ"
    joints: tuple[float, ...]  # rad
    joint_speed: float  # rad/s
    source: SourceRef


@dataclass
class MoveJ:
    OP: ClassVar[str] = "MoveJ"
    target: str
    tool: str
    tcp_speed: float  # m/s, the speed data a controller with TCP-speed moves uses
    joint_speed: float  # rad/s of the leading joint
    zone: float  # blend radius in m, 0 = stop exactly at the target
    source: SourceRef


@dataclass
class MoveL:
    OP: ClassVar[str] = "MoveL"
    target: str
    tool: str
    tcp_speed: float
    zone: float
    source: SourceRef


@dataclass
class MoveC:
    """Circular move through `via` to `target` (both relative to the same work object)."""

    OP: ClassVar[str] = "MoveC"
    via: str
    target: str
    tool: str
    tcp_speed: float
    zone: float
    source: SourceRef


@dataclass
class GripperOpen:
    OP: ClassVar[str] = "GripperOpen"
    device: str
    width: float  # m
    settle: float  # s to wait for the fingers
    source: SourceRef


@dataclass
class GripperClose:
    OP: ClassVar[str] = "GripperClose"
    device: str
    width: float  # expected finger opening on the part, m
    force: float  # N
    settle: float  # s to wait for the fingers
    source: SourceRef


@dataclass
class SetPayload:
    OP: ClassVar[str] = "SetPayload"
    tool: str  # the tool carrying the payload
    mass: float  # kg carried in addition to the tool
    cog: tuple[float, float, float]  # centre of gravity in the flange frame
    source: SourceRef


@dataclass
class SetOutput:
    OP: ClassVar[str] = "SetOutput"
    signal: str  # cell signal name
    value: bool
    source: SourceRef


@dataclass
class WaitTime:
    OP: ClassVar[str] = "WaitTime"
    seconds: float
    source: SourceRef


@dataclass
class HandOver:
    """Give the turn to the partner robot (cell interlock), then go on."""

    OP: ClassVar[str] = "HandOver"
    partner: str
    count: int  # 1-based number of this hand-over in the program
    source: SourceRef


@dataclass
class AwaitTurn:
    """Wait until the partner robot gives the turn back (cell interlock)."""

    OP: ClassVar[str] = "AwaitTurn"
    partner: str
    count: int
    source: SourceRef


Instruction = Union[MoveAbsJ, MoveJ, MoveL, MoveC, GripperOpen, GripperClose, SetPayload, SetOutput, WaitTime, HandOver, AwaitTurn]
for _cls in (MoveAbsJ, MoveJ, MoveL, MoveC, GripperOpen, GripperClose, SetPayload, SetOutput, WaitTime, HandOver, AwaitTurn):
    tagged(_cls)


@dataclass
class Signal:
    """A digital I/O line as the controller names it."""

    name: str  # cell name, e.g. "gripper_close"
    kind: str  # "output" | "input"
    controller_name: str  # RAPID signal name, e.g. "do_gripper_close"
    index: int  # UR standard digital I/O index


@dataclass
class Program:
    name: str
    robot: str
    controller: str  # "abb" | "ur" | ...
    base: Pose  # robot base in the world frame
    home: tuple[float, ...]  # joint positions, rad
    tools: list[ToolFrame] = field(default_factory=list)
    wobjs: list[WorkObject] = field(default_factory=list)
    targets: list[Target] = field(default_factory=list)
    signals: list[Signal] = field(default_factory=list)
    instructions: list[Instruction] = field(default_factory=list)

    def target(self, name: str) -> Target:
        return next(t for t in self.targets if t.name == name)

    def wobj(self, name: str) -> WorkObject:
        return next(w for w in self.wobjs if w.name == name)

    def tool(self, name: str) -> ToolFrame:
        return next(t for t in self.tools if t.name == name)

    def signal(self, name: str) -> Signal:
        return next(s for s in self.signals if s.name == name)


@dataclass
class Programs:
    source: str
    cell: str
    programs: list[Program] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
