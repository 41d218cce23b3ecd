"""Task expansion for a dual-arm cell: two arms of one controller working side by side.

Seed 004: by default the arms run independently, each doing the work of the operator's
hand it stands for. Where a task of one arm needs what a task of the other arm did (it
picks or works on an object the other moved), both programs meet at a synchronisation
point first. A task both hands did together (motion pattern BimanualCarry) is one block
of synchronised motions: each arm takes the part where the cell's `two_arm_grasp` says,
then the master arm carries it through lift, above place and place in object frames
while the other arm, the slave, holds a fixed offset to the master's flange (a work
object moved by the master), and both let go and back off together.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from demo2prog.cell import TwoArmGrasp
from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.geometry import Pose
from demo2prog.ir.program import GripperClose, GripperOpen, JointMove, LinearMove, SetPayload, SourceRef, SyncMoveOff, SyncMoveOn, SyncPoint, WorkObject
from demo2prog.ir.tasks import Task
from demo2prog.lowering.motions import finger_opening_for, place_frame
from demo2prog.passes.reorder import moved, touched

LIFT = 0.05  # m the carried part is raised above the higher of where it lay and where it goes


@dataclass
class _Meeting:
    """The synchronisation points between the arms so far."""

    count: int = 0
    covered: dict[str, int] = field(default_factory=dict)  # arm -> tasks of the history already waited for

    def name(self) -> str:
        self.count += 1
        return f"sync{self.count}"


def expand_side_by_side(
    builders: dict, groups: list[list[Task]], objects: dict, specs: dict, source_of: Callable[[Task], SourceRef], expand_one: Callable, start: Callable,
    wait_for: set[str] = frozenset(),
) -> None:  # fmt: skip
    """Expand the task groups (time order) into the two arms' programs; the tasks in
    `wait_for` wait until the other arm's work so far is done (they ran into that arm)."""
    meeting = _Meeting()
    history: list[Task] = []
    for group in groups:
        task = group[0]
        arms = [task.robot] + ([task.partner] if task.partner else [])
        source = source_of(task)
        for arm in arms:
            if not builders[arm].program.instructions:
                start(builders[arm], source)
        _wait_for_other_arm(builders, meeting, history, task, arms, source, task.id in wait_for)
        if task.partner:
            carry_together(builders[task.robot], builders[task.partner], task, objects, specs, source)
        else:
            expand_one(builders[task.robot], group, source)
        history += group


def _wait_for_other_arm(builders: dict, meeting: _Meeting, history: list[Task], task: Task, arms: list[str], source: SourceRef, always: bool = False) -> None:
    """A synchronisation point where the task needs an object the other arm moved (or the
    other arm moved what this task touches) since the arms last met, or (`always`) where
    the other arm has worked since."""
    others = [a for a in builders if a not in arms]
    for other in others:
        since = meeting.covered.get(other, 0)
        earlier = [t for t in history[since:] if other in (t.robot, t.partner)]
        if not earlier or not (always or any(moved(e) & touched(task) or touched(e) & moved(task) for e in earlier)):
            continue
        name = meeting.name()
        pair = tuple(sorted({*arms, other}))
        for arm in pair:
            builders[arm].emit(SyncPoint(name, pair, source))
        for arm in pair:
            meeting.covered[arm] = len(history)


def carry_together(master, slave, task: Task, objects: dict, specs: dict, source: SourceRef) -> None:
    """One part, two arms: grasp, carry in synchronised motions, release, back off."""
    cell = master.cell
    part, destination = task.parameter("part"), task.parameter("destination")
    grasp = _two_arm_grasp(master.cell, specs, task, part, source)
    hands = {arm: cell.dual_arm.hand_of(builder.robot.id) for arm, builder in (("master", master), ("slave", slave))}
    offsets = {arm: grasp.offsets[hand] for arm, hand in hands.items()}
    arms = {"master": master, "slave": slave}
    ids = (master.robot.id, slave.robot.id)
    block = f"{task.id}_carry"
    mass = ((specs[part].mass or 0.0) if part in specs else 0.0) / 2
    devices = {"master": task.device, "slave": task.partner_device}
    tools = {arm: f"tool_{devices[arm]}" for arm in arms}
    back_off = Pose((0.0, 0.0, -grasp.approach))

    pick = {}
    for arm, builder in arms.items():
        wobj = builder.wobj(part, task.pick_pose)
        above = builder.target(f"{task.id}_pick_above", wobj, offsets[arm].compose(back_off))
        pick[arm] = builder.target(f"{task.id}_pick", wobj, offsets[arm])
        speeds = builder.robot.speeds
        gripper = cell.end_effector(devices[arm])
        builder.emit(JointMove(above, tools[arm], speeds.transfer, speeds.joint, speeds.blend, source))
        builder.emit(GripperOpen(gripper.id, finger_opening_for(gripper, grasp.width), gripper.actuation_time, source))
        builder.emit(SyncMoveOn(block, ids, source))

    sync_id = 1
    for arm, builder in arms.items():  # in, each to its own edge
        builder.emit(LinearMove(pick[arm], tools[arm], builder.robot.speeds.approach, 0.0, source, sync_id=sync_id))
    for arm, builder in arms.items():
        gripper = cell.end_effector(devices[arm])
        builder.emit(GripperClose(gripper.id, grasp.width, gripper.force, gripper.actuation_time, source))
        builder.emit(SetPayload(tools[arm], round(mass, 6), gripper.tcp.position, source))

    # The master carries the part through object frames; the slave keeps its offset.
    master_place_wobj, place_pose = place_frame(master, objects, task, destination)
    carry_z = max(task.pick_pose.p[2], task.place_pose.p[2]) + LIFT  # level across: the line between may not cut the lower end's surroundings
    raised_pick = Pose((task.pick_pose.p[0], task.pick_pose.p[1], carry_z), task.pick_pose.q)
    raised_place = Pose((task.place_pose.p[0], task.place_pose.p[1], carry_z), task.place_pose.q)
    master_pick_wobj = master.wobj(part, task.pick_pose)
    carried = _carried_frame(slave, master, part, tools["master"], offsets["master"])
    steps = [
        ("lift", master_pick_wobj, raised_pick.compose(offsets["master"]).relative_to(task.pick_pose), "approach"),
        ("above_place", master_place_wobj, raised_place.compose(offsets["master"]).relative_to(place_pose), "transfer"),
        ("place", master_place_wobj, task.place_pose.compose(offsets["master"]).relative_to(place_pose), "approach"),
    ]
    for step, wobj, pose, speed in steps:
        sync_id += 1
        target = master.target(f"{task.id}_{step}", wobj, pose)
        master.emit(LinearMove(target, tools["master"], getattr(master.robot.speeds, speed), 0.0, source, sync_id=sync_id))
        held = slave.target(f"{task.id}_{step}", carried, offsets["slave"])
        slave.emit(LinearMove(held, tools["slave"], getattr(slave.robot.speeds, speed), 0.0, source, sync_id=sync_id))

    sync_id += 1
    for arm, builder in arms.items():  # let go, and back off along each tool's axis
        gripper = cell.end_effector(devices[arm])
        builder.emit(GripperOpen(gripper.id, finger_opening_for(gripper, grasp.width), gripper.actuation_time, source))
        builder.emit(SetPayload(tools[arm], 0.0, (0.0, 0.0, 0.0), source))
        wobj, frame = place_frame(builder, objects, task, destination)
        placed = task.place_pose.compose(offsets[arm]).relative_to(frame)
        away = builder.target(f"{task.id}_place_above", wobj, placed.compose(back_off))
        builder.emit(LinearMove(away, tools[arm], builder.robot.speeds.approach, 0.0, source, sync_id=sync_id))
        builder.emit(SyncMoveOff(block, ids, source))


def _carried_frame(slave, master, part: str, master_tool: str, master_offset: Pose) -> str:
    """The part's frame as the master's flange carries it: a work object of the slave."""
    master_tcp = master.program.tool(master_tool).tcp
    pose = master_tcp.compose(master_offset.inverse()).rounded(6)
    name = f"wobj_{part}_on_{master.robot.id}"
    if all(w.name != name for w in slave.program.wobjs):
        slave.program.wobjs.append(WorkObject(name, part, pose, moved_by=master.robot.id))
    return name


def _two_arm_grasp(cell, specs: dict, task: Task, part: str, source: SourceRef) -> TwoArmGrasp:
    spec = specs.get(part)
    if spec is None or spec.two_arm_grasp is None:
        raise DemoError(
            cell.path,
            f"task {task.id} carries '{part}' with both arms, but the cell gives no 'two_arm_grasp' for it",
            Location(detail=source.describe()),
        )
    for device in (task.device, task.partner_device):
        gripper = cell.end_effector(device)
        if gripper.max_width and spec.two_arm_grasp.width > gripper.max_width:
            raise DemoError(
                cell.path,
                f"gripper '{gripper.id}' opens {gripper.max_width * 1000:.0f} mm, part '{part}' needs {spec.two_arm_grasp.width * 1000:.1f} mm",
                Location(detail=source.describe()),
            )
    return spec.two_arm_grasp
