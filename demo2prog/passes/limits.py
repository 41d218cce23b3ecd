"""check-cell-limits: every Cartesian target inside its robot's workspace box, every TCP
speed under the cell's limit; a violation is a diagnostic with the demonstration time
range of the instruction."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.program import CARTESIAN_MOTIONS, CircularMove, Program, Programs
from demo2prog.passes import PassContext, target_in_world


@dataclass(frozen=True)
class CheckCellLimits:
    name: ClassVar[str] = "check-cell-limits"
    stage: ClassVar[str] = "programs"

    def run(self, programs: Programs, context: PassContext) -> Programs:
        for program in programs.programs:
            robot = context.cell.robot(program.robot)
            low, high = np.array(robot.limits.workspace_min), np.array(robot.limits.workspace_max)
            for instruction in program.all_instructions():
                if not isinstance(instruction, CARTESIAN_MOTIONS):
                    continue
                where = Location(detail=instruction.source.describe())
                if instruction.tcp_speed > robot.limits.max_tcp_speed + 1e-12:
                    raise DemoError(
                        context.demo,
                        f"{instruction.OP} to {instruction.target} of robot '{robot.id}': TCP speed "
                        f"{instruction.tcp_speed} m/s is above the cell's max_tcp_speed {robot.limits.max_tcp_speed} m/s",
                        where,
                    )
                for name in _targets_of(instruction):
                    _check_workspace(context.demo, program, robot, name, low, high, where)
        return programs


def _check_workspace(demo: str, program: Program, robot, name: str, low: np.ndarray, high: np.ndarray, where: Location) -> None:
    target = program.target(name)
    if program.wobj(target.wobj).moved_by:  # relative to the other arm's flange: checked through its joints
        return
    position = target_in_world(program, name).p
    below, above = position < low - 1e-9, position > high + 1e-9
    if below.any() or above.any():
        axis = int(np.flatnonzero(below | above)[0])
        bound = f"< min {low[axis]:g}" if below[axis] else f"> max {high[axis]:g}"
        raise DemoError(
            demo,
            f"target {name} of robot '{robot.id}' at ({position[0]:.3f}, {position[1]:.3f}, {position[2]:.3f}) m "
            f"is outside its workspace ({'xyz'[axis]} = {position[axis]:.3f} {bound})",
            where,
        )


def _targets_of(instruction) -> list[str]:
    return [instruction.via, instruction.target] if isinstance(instruction, CircularMove) else [instruction.target]
