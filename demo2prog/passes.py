"""Program passes: pure functions Programs -> Programs with a name and options.

Passes run in order after lowering; `compile --emit-ir` writes the program after the
last pass. The cell's limits are enforced here, with the demonstration time range of
the offending instruction in the diagnostic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from demo2prog.cell import Cell
from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.program import CircularMove, JointMove, LinearMove, Program, Programs


class Pass(Protocol):
    name: str

    def run(self, programs: Programs) -> Programs: ...


def target_in_world(program: Program, target_name: str):
    """World pose of a program target (base ∘ work object ∘ target)."""
    target = program.target(target_name)
    return program.base.compose(program.wobj(target.wobj).pose).compose(target.pose)


@dataclass(frozen=True)
class CheckCellLimits:
    """Every Cartesian target inside its robot's workspace box, every speed under the TCP limit."""

    cell: Cell
    demo: str
    name: str = "check-cell-limits"

    def run(self, programs: Programs) -> Programs:
        for program in programs.programs:
            robot = self.cell.robot(program.robot)
            low, high = np.array(robot.limits.workspace_min), np.array(robot.limits.workspace_max)
            for instruction in program.instructions:
                if not isinstance(instruction, (JointMove, LinearMove, CircularMove)):
                    continue
                where = Location(detail=instruction.source.describe())
                if instruction.tcp_speed > robot.limits.max_tcp_speed + 1e-12:
                    raise DemoError(
                        self.demo,
                        f"{instruction.OP} to {instruction.target} of robot '{robot.id}': TCP speed "
                        f"{instruction.tcp_speed} m/s is above the cell's max_tcp_speed {robot.limits.max_tcp_speed} m/s",
                        where,
                    )
                for name in _targets_of(instruction):
                    self._check_workspace(program, robot, name, low, high, where)
        return programs

    def _check_workspace(self, program: Program, robot, name: str, low: np.ndarray, high: np.ndarray, where: Location) -> None:
        position = target_in_world(program, name).p
        below, above = position < low - 1e-9, position > high + 1e-9
        if below.any() or above.any():
            axis = int(np.flatnonzero(below | above)[0])
            bound = f"< min {low[axis]:g}" if below[axis] else f"> max {high[axis]:g}"
            raise DemoError(
                self.demo,
                f"target {name} of robot '{robot.id}' at ({position[0]:.3f}, {position[1]:.3f}, {position[2]:.3f}) m "
                f"is outside its workspace ({'xyz'[axis]} = {position[axis]:.3f} {bound})",
                where,
            )


def _targets_of(instruction) -> list[str]:
    return [instruction.via, instruction.target] if isinstance(instruction, CircularMove) else [instruction.target]


def run_passes(programs: Programs, passes: list[Pass]) -> Programs:
    for step in passes:
        programs = step.run(programs)
    return programs
