"""split-programs: a long program becomes a main routine calling parts.

Programs of more than `max_instructions` instructions are cut, at task boundaries, into
routines `part_1`, `part_2`, ... of at most that many instructions each (a single task
longer than that stays whole); the main routine calls them in order. Controllers and
pendants handle, show and edit such programs better than one routine of thousands of
lines.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from demo2prog.ir.program import CallRoutine, Program, Programs, Routine
from demo2prog.passes import PassContext


@dataclass(frozen=True)
class SplitPrograms:
    name: ClassVar[str] = "split-programs"
    stage: ClassVar[str] = "programs"
    max_instructions: int = 400

    def run(self, programs: Programs, context: PassContext) -> Programs:
        for program in programs.programs:
            if not program.routines and len(program.instructions) > self.max_instructions:
                self._split(program)
        return programs

    def _split(self, program: Program) -> None:
        parts: list[list] = [[]]
        for block in _task_blocks(program.instructions):
            if parts[-1] and len(parts[-1]) + len(block) > self.max_instructions:
                parts.append([])
            parts[-1] += block
        program.routines = [Routine(f"part_{k}", part) for k, part in enumerate(parts, 1)]
        program.instructions = [CallRoutine(r.name, r.instructions[0].source) for r in program.routines]


def _task_blocks(instructions: list) -> list[list]:
    """Consecutive instructions of the same task."""
    blocks: list[list] = []
    for instruction in instructions:
        if blocks and blocks[-1][-1].source.task == instruction.source.task:
            blocks[-1].append(instruction)
        else:
            blocks.append([instruction])
    return blocks
