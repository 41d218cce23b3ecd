"""Task expansion: each task becomes robot primitives in the program of its robot.

A task's motion pattern (from its template in the ontology) selects the expansion:

- PickPlace: approach, pick, retreat, transfer, approach, place, retreat;
- PickInsert: the same with a slow final stretch onto the destination (snap-on parts);
- ToolAtTarget: the robot's own powered tool is brought onto the target and run.

Targets are TCP poses relative to the work object of the object they refer to: picks
relative to the picked part as it lay, places relative to what the part was put on.
Where tasks pass from one robot to another, the two programs take turns through the
cell's interlock signals (HandOver / AwaitTurn).
"""

from __future__ import annotations

from dataclasses import dataclass, field


from demo2prog.cell import Cell, EndEffector, ObjectSpec, Robot
from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.geometry import Pose
from demo2prog.ir.program import (
    AwaitTurn,
    GripperClose,
    GripperOpen,
    HandOver,
    Instruction,
    MoveAbsJ,
    MoveJ,
    MoveL,
    Program,
    Programs,
    SetOutput,
    SetPayload,
    Signal,
    SourceRef,
    Target,
    ToolFrame,
    WaitTime,
    WorkObject,
)
from demo2prog.ir.recording import ObjectTrack
from demo2prog.ir.tasks import Task, Tasks

PATTERNS = ("PickPlace", "PickInsert", "ToolAtTarget")
INSERT_STRETCH = 0.005  # m of the final approach of PickInsert taken at half the approach speed
GRIPPER_CLEARANCE = 0.02  # m the fingers open beyond the part's width


@dataclass
class _Builder:
    """Accumulates one robot's program."""

    robot: Robot
    cell: Cell
    program: Program
    frames: dict[tuple[str, Pose], str] = field(default_factory=dict)
    turns_given: int = 0
    turns_awaited: int = 0

    def wobj(self, object_id: str, world_pose: Pose) -> str:
        key = (object_id, world_pose.rounded(5))
        if key not in self.frames:
            taken = {w.name for w in self.program.wobjs}
            name = f"wobj_{object_id}"
            index = 2
            while name in taken:
                name, index = f"wobj_{object_id}_{index}", index + 1
            pose = world_pose.relative_to(self.robot.base).rounded(6)
            self.program.wobjs.append(WorkObject(name, object_id, pose))
            self.frames[key] = name
        return self.frames[key]

    def target(self, name: str, wobj: str, pose: Pose) -> str:
        self.program.targets.append(Target(name, wobj, pose.rounded(6)))
        return name

    def emit(self, instruction: Instruction) -> None:
        self.program.instructions.append(instruction)


def expand(tasks: Tasks, cell: Cell, objects: dict[str, ObjectTrack], specs: dict[str, ObjectSpec], demo: str) -> Programs:
    builders = {r.id: _new_builder(r, cell) for r in cell.robots if any(t.robot == r.id for t in tasks.tasks)}
    _check_interlocks(builders, cell)
    shared = len(builders) > 1
    active: Task | None = None
    for task in tasks.tasks:
        builder = builders[task.robot]
        source = _source(task, tasks.start_ns)
        if not builder.program.instructions:
            _start(builder, source, shared)
        if active is not None and active.robot != task.robot:
            _take_turns(builders[active.robot], builder, _source(active, tasks.start_ns), source)
        _expand_task(builder, task, objects, specs, source, demo)
        active = task
    for builder in builders.values():
        _go_home(builder, builder.program.instructions[-1].source)
    return Programs(source=tasks.source, cell=cell.name, programs=[builders[r.id].program for r in cell.robots if r.id in builders])


def _start(builder: _Builder, source: SourceRef, shared: bool) -> None:
    builder.emit(MoveAbsJ(builder.robot.home, builder.robot.speeds.joint, source))
    if shared:
        builder.emit(SetOutput("turn_out", False, source))


def _take_turns(giver: _Builder, taker: _Builder, giver_source: SourceRef, taker_source: SourceRef) -> None:
    """The robot that worked so far clears the shared space (home), then passes the turn."""
    _go_home(giver, giver_source)
    giver.turns_given += 1
    giver.emit(HandOver(taker.robot.id, giver.turns_given, giver_source))
    taker.turns_awaited += 1
    taker.emit(AwaitTurn(giver.robot.id, taker.turns_awaited, taker_source))


def _go_home(builder: _Builder, source: SourceRef) -> None:
    """Move home unless the last motion already went there."""
    motions = [i for i in builder.program.instructions if isinstance(i, (MoveAbsJ, MoveJ, MoveL))]
    if not motions or not isinstance(motions[-1], MoveAbsJ):
        builder.emit(MoveAbsJ(builder.robot.home, builder.robot.speeds.joint, source))


def _new_builder(robot: Robot, cell: Cell) -> _Builder:
    tools = [cell.end_effector(t) for t in robot.tools]
    program = Program(
        name=f"{cell.name}_{robot.id}",
        robot=robot.id,
        controller=robot.controller,
        base=robot.base,
        home=robot.home,
        tools=[_tool_frame(t) for t in tools],
        signals=_signals(robot, tools),
    )
    return _Builder(robot, cell, program)


def _tool_frame(tool: EndEffector) -> ToolFrame:
    cog = tuple(round(v / 2, 6) for v in tool.tcp.position)  # mass assumed halfway to the TCP
    return ToolFrame(f"tool_{tool.id}", tool.id, tool.tcp, tool.mass, cog)


def _signals(robot: Robot, tools: list[EndEffector]) -> list[Signal]:
    out = [Signal(s.name, s.kind, s.controller_name, s.index) for s in robot.signals.values()]
    for tool in tools:
        out += [Signal(f"{tool.id}_{s.name}", s.kind, s.controller_name, s.index) for s in tool.signals.values()]
    return sorted(out, key=lambda s: s.name)


def _check_interlocks(builders: dict[str, _Builder], cell: Cell) -> None:
    if len(builders) <= 1:
        return
    if len(builders) > 2:
        names = ", ".join(builders)
        raise DemoError(cell.path, f"tasks go to {len(builders)} robots ({names}); taking turns is supported between two")
    for builder in builders.values():
        for name in ("turn_out", "turn_in"):
            if name not in builder.robot.signals:
                raise DemoError(
                    cell.path,
                    f"robot '{builder.robot.id}' shares the tasks with another robot but has no '{name}' signal for taking turns",
                    Location(line=builder.robot.line),
                )


def _source(task: Task, start_ns: int) -> SourceRef:
    return SourceRef(task.action_id, task.id, round((task.start_ns - start_ns) / 1e9, 3), round((task.end_ns - start_ns) / 1e9, 3))


def _expand_task(builder: _Builder, task: Task, objects, specs, source: SourceRef, demo: str) -> None:
    if task.motion_pattern in ("PickPlace", "PickInsert"):
        _pick_place(builder, task, objects, specs, source)
    elif task.motion_pattern == "ToolAtTarget":
        _tool_at_target(builder, task, objects, specs, source)
    else:
        raise DemoError(
            demo,
            f"task template {task.template} asks for motion pattern '{task.motion_pattern}'; known patterns: {', '.join(PATTERNS)}",
            Location(detail=source.describe()),
        )


def _pick_place(builder: _Builder, task: Task, objects, specs, source: SourceRef) -> None:
    part = task.parameter("part")
    destination = task.parameter("destination")
    spec = specs[part]
    if spec.grasp is None:
        raise DemoError(
            builder.cell.path,
            f"the cell says nothing about how to grasp '{part}'; add a 'grasp' to its object class",
            Location(detail=source.describe()),
        )
    gripper = builder.cell.end_effector(task.device)
    grasp = spec.grasp
    if gripper.max_width and grasp.width > gripper.max_width:
        raise DemoError(
            builder.cell.path,
            f"gripper '{gripper.id}' opens {gripper.max_width * 1000:.0f} mm, part '{part}' needs {grasp.width * 1000:.1f} mm",
            Location(detail=source.describe()),
        )
    speeds = builder.robot.speeds
    tool = f"tool_{gripper.id}"
    pick_wobj = builder.wobj(part, task.pick_pose)
    place_frame_pose = objects[destination].pose_at(task.end_ns) if destination in objects else Pose()
    place_wobj = builder.wobj(destination, place_frame_pose) if destination in objects else builder.wobj("world", Pose())
    place_tcp = task.place_pose.compose(grasp.offset).relative_to(place_frame_pose)
    pick_tcp = grasp.offset
    retreat = Pose((0.0, 0.0, -grasp.approach))
    name = task.id
    pick_above = builder.target(f"{name}_pick_above", pick_wobj, pick_tcp.compose(retreat))
    pick = builder.target(f"{name}_pick", pick_wobj, pick_tcp)
    place_above = builder.target(f"{name}_place_above", place_wobj, place_tcp.compose(retreat))
    opening = min(gripper.max_width or grasp.width + GRIPPER_CLEARANCE, grasp.width + GRIPPER_CLEARANCE)
    emit = builder.emit
    emit(MoveJ(pick_above, tool, speeds.transfer, speeds.joint, speeds.blend, source))
    settle = gripper.actuation_time
    emit(GripperOpen(gripper.id, opening, settle, source))
    emit(MoveL(pick, tool, speeds.approach, 0.0, source))
    emit(GripperClose(gripper.id, grasp.width, gripper.force, settle, source))
    emit(SetPayload(tool, spec.mass or 0.0, gripper.tcp.position, source))
    emit(MoveL(pick_above, tool, speeds.approach, speeds.blend / 2, source))
    emit(MoveJ(place_above, tool, speeds.transfer, speeds.joint, speeds.blend, source))
    if task.motion_pattern == "PickInsert":
        near = builder.target(f"{name}_place_near", place_wobj, place_tcp.compose(Pose((0.0, 0.0, -INSERT_STRETCH))))
        emit(MoveL(near, tool, speeds.approach, 0.0, source))
        place = builder.target(f"{name}_place", place_wobj, place_tcp)
        emit(MoveL(place, tool, speeds.approach / 2, 0.0, source))
    else:
        place = builder.target(f"{name}_place", place_wobj, place_tcp)
        emit(MoveL(place, tool, speeds.approach, 0.0, source))
    emit(GripperOpen(gripper.id, opening, settle, source))
    emit(SetPayload(tool, 0.0, (0.0, 0.0, 0.0), source))
    emit(MoveL(place_above, tool, speeds.approach, speeds.blend / 2, source))


def _tool_at_target(builder: _Builder, task: Task, objects, specs, source: SourceRef) -> None:
    target_id = task.parameter("target")
    spec = specs[target_id]
    tool = builder.cell.end_effector(task.device)
    if "run" not in tool.signals:
        raise DemoError(builder.cell.path, f"tool '{tool.id}' needs a 'run' signal to work", Location(line=tool.line))
    offset = spec.place_offset or Pose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    wobj = builder.wobj(target_id, objects[target_id].pose_at(task.start_ns))
    approach = 0.05
    speeds = builder.robot.speeds
    tool_name = f"tool_{tool.id}"
    above = builder.target(f"{task.id}_tool_above", wobj, offset.compose(Pose((0.0, 0.0, -approach))))
    on = builder.target(f"{task.id}_tool_on", wobj, offset)
    emit = builder.emit
    emit(MoveJ(above, tool_name, speeds.transfer, speeds.joint, speeds.blend, source))
    emit(MoveL(on, tool_name, speeds.approach, 0.0, source))
    emit(SetOutput(f"{tool.id}_run", True, source))
    emit(WaitTime(tool.run_time, source))
    emit(SetOutput(f"{tool.id}_run", False, source))
    emit(MoveL(above, tool_name, speeds.approach, speeds.blend / 2, source))
