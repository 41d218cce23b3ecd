"""batch-picks: with several grippers on one flange, pick several parts before placing.

Seed 002 §4.2.2: a robot carrying two vacuum grippers picks two devices, then moves to
the working area once. Consecutive pick-and-place tasks of one robot are grouped while
they are independent of each other (see reorder-tasks' precedence), each can be taken
by a different gripper of that robot that offers its skill and handles its part, and
the group is not larger than the number of such grippers. The tasks of a group keep
their order; each gets its gripper and the group's `batch` name, and the expansion
takes every part of a group before it places the first.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import permutations
from typing import ClassVar

from demo2prog.ir.tasks import Task, Tasks
from demo2prog.passes import PassContext
from demo2prog.passes.reorder import must_precede, robot_runs

BATCHABLE = {"PickPlace", "PickInsert"}


@dataclass(frozen=True)
class BatchPicks:
    name: ClassVar[str] = "batch-picks"
    stage: ClassVar[str] = "tasks"
    max_batch: int = 0  # 0: as many parts as the robot has grippers

    def run(self, tasks: Tasks, context: PassContext) -> Tasks:
        handles = {(d, o) for d, o in tasks.handles}
        count = 0
        for run in robot_runs(tasks.tasks):
            robot = context.cell.robot(tasks.tasks[run[0]].robot)
            grippers = [t for t in robot.tools if context.cell.end_effector(t).max_width]
            limit = min(len(grippers), self.max_batch or len(grippers))
            if limit < 2:
                continue
            group: list[Task] = []
            for task in [tasks.tasks[i] for i in run] + [None]:
                if task is not None and self._joins(group, task, grippers, handles, limit, context):
                    group.append(task)
                    continue
                if len(group) > 1:
                    count += 1
                    self._assign(group, grippers, handles, context, f"b{count}")
                group = [task] if task is not None and task.motion_pattern in BATCHABLE else []
        return tasks

    def _joins(self, group: list[Task], task: Task, grippers, handles, limit: int, context) -> bool:
        if not group or task.motion_pattern not in BATCHABLE or len(group) >= limit:
            return False
        if any(must_precede(earlier, task) for earlier in group):
            return False
        return _matching(group + [task], grippers, handles, context) is not None

    def _assign(self, group: list[Task], grippers, handles, context, name: str) -> None:
        devices = _matching(group, grippers, handles, context)
        for task, device in zip(group, devices):
            task.device = device
            task.batch = name


def _matching(group: list[Task], grippers: list[str], handles: set[tuple[str, str]], context) -> tuple[str, ...] | None:
    """Distinct grippers for the group's tasks, preferring each task's own; None if there are none."""
    def able(task: Task, gripper: str) -> bool:
        offers = task.skill.removesuffix("Skill") in context.cell.end_effector(gripper).skills
        return offers and (gripper, task.parameter("part")) in handles

    best = None
    for choice in permutations(grippers, len(group)):
        if all(able(t, g) for t, g in zip(group, choice)):
            kept = sum(t.device == g for t, g in zip(group, choice))
            if best is None or kept > best[0]:
                best = (kept, choice)
    return best[1] if best else None
