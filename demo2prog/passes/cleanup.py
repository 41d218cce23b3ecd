"""merge-moves and simplify-paths: the same motion with fewer instructions.

merge-moves drops what changes nothing on the robot: a motion to where the arm already
is, a gripper opened again that is already open (a Robotiq, whose width the programs
set, to another width is kept: the fingers may have to close in between neighbours), a
payload set to what it is, and adds up waits that follow each other. simplify-paths removes intermediate
targets of blended linear moves (a taught free-form path) that the path keeps within
`tolerance` without.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from demo2prog.ir.program import (
    AbsJointMove,
    CircularMove,
    GripperAction,
    GripperClose,
    GripperOpen,
    JointMove,
    LinearMove,
    Motion,
    Program,
    Programs,
    SetPayload,
    WaitTime,
)
from demo2prog.passes import PassContext, target_in_world
from demo2prog.paths import simplify


@dataclass(frozen=True)
class MergeRedundantMoves:
    name: ClassVar[str] = "merge-moves"
    stage: ClassVar[str] = "programs"
    position_tolerance: float = 1e-6  # m: a target closer than this to the arm is where it is

    def run(self, programs: Programs, context: PassContext) -> Programs:
        from demo2prog.backends.urscript import is_robotiq

        widths = {e.id for e in context.cell.end_effectors if is_robotiq(e)} if context.cell is not None else set()
        for program in programs.programs:
            program.instructions = self._merged(program, widths)
            for routine in program.routines:
                routine.instructions = self._merged(program, widths, routine.instructions)
            prune_targets(program)
        return programs

    def _merged(self, program: Program, widths: set[str], instructions=None) -> list:
        """`widths`: the grippers whose opening width the programs set."""
        out: list = []
        at: tuple | None = None  # where the arm is: ("joints", q) or ("pose", position, orientation)
        grippers: dict[str, float | None] = {}  # device -> opening when known to be open, None when closed
        payloads: dict[str, tuple] = {}
        for instruction in program.instructions if instructions is None else instructions:
            if isinstance(instruction, Motion) and getattr(instruction, "sync_id", None) is not None:
                at = None  # synchronised with the other arm: kept as the pair it belongs to
            elif isinstance(instruction, Motion):
                where = self._where(program, instruction)
                if where is not None and at is not None and self._same(where, at) and not isinstance(instruction, CircularMove):
                    continue
                at = where
            elif isinstance(instruction, GripperOpen):
                opening = grippers.get(instruction.device)
                if opening is not None and (abs(opening - instruction.width) < 1e-9 or instruction.device not in widths):
                    continue
                grippers[instruction.device] = instruction.width
            elif isinstance(instruction, (GripperClose, GripperAction)):  # closed, or not known to be open
                grippers[instruction.device] = None
            elif isinstance(instruction, SetPayload):
                state = (instruction.mass, instruction.cog)
                if payloads.get(instruction.tool) == state:
                    continue
                payloads[instruction.tool] = state
            elif isinstance(instruction, WaitTime) and out and isinstance(out[-1], WaitTime):
                out[-1] = WaitTime(round(out[-1].seconds + instruction.seconds, 6), out[-1].source)
                continue
            out.append(instruction)
        return out

    def _where(self, program: Program, motion) -> tuple | None:
        if isinstance(motion, AbsJointMove):
            return ("joints", tuple(motion.joints))
        if isinstance(motion, (JointMove, LinearMove, CircularMove)):
            if program.wobj(program.target(motion.target).wobj).moved_by:
                return None  # in the other arm's flange: where depends on that arm
            pose = target_in_world(program, motion.target)
            return ("pose", motion.tool, pose.p, np.asarray(pose.orientation))
        return None  # contact motions end where contact happens

    def _same(self, a: tuple, b: tuple) -> bool:
        if a[0] != b[0]:
            return False
        if a[0] == "joints":
            return bool(np.allclose(a[1], b[1], atol=1e-9))
        same_rotation = abs(abs(float(np.dot(a[3], b[3]))) - 1.0) < 1e-9
        return a[1] == b[1] and bool(np.linalg.norm(a[2] - b[2]) < self.position_tolerance) and same_rotation


@dataclass(frozen=True)
class SimplifyPaths:
    name: ClassVar[str] = "simplify-paths"
    stage: ClassVar[str] = "programs"
    tolerance: float = 0.002  # m the simplified path may deviate from the programmed one

    def run(self, programs: Programs, context: PassContext) -> Programs:
        for program in programs.programs:
            program.instructions = self._simplified(program, program.instructions)
            for routine in program.routines:
                routine.instructions = self._simplified(program, routine.instructions)
            prune_targets(program)
        return programs

    def _simplified(self, program: Program, instructions: list) -> list:
        """Runs of blended linear moves with one tool and work object, orientation kept,
        lose the targets RDP finds unnecessary; each run keeps its first and last."""
        out: list = []
        run: list[LinearMove] = []
        for instruction in instructions + [None]:
            if instruction is not None and self._continues(program, run, instruction):
                run.append(instruction)
                continue
            out += self._thinned(program, run)
            run = [instruction] if isinstance(instruction, LinearMove) and instruction.zone > 0 and instruction.sync_id is None else []
            if instruction is not None and not run:
                out.append(instruction)
        return out

    def _continues(self, program: Program, run: list[LinearMove], instruction) -> bool:
        if not isinstance(instruction, LinearMove) or not run or instruction.sync_id is not None:
            return False
        first = run[0]
        same_frame = program.target(instruction.target).wobj == program.target(first.target).wobj and instruction.tool == first.tool
        same_speed = instruction.tcp_speed == first.tcp_speed
        same_turn = abs(abs(float(np.dot(program.target(instruction.target).pose.orientation, program.target(first.target).pose.orientation))) - 1) < 1e-6
        # the run's last move may stop (zone 0): it ends the path
        return same_frame and same_speed and same_turn and run[-1].zone > 0

    def _thinned(self, program: Program, run: list[LinearMove]) -> list[LinearMove]:
        if len(run) < 3:
            return run
        points = np.array([target_in_world(program, m.target).p for m in run])
        keep = simplify(points, self.tolerance)
        return [run[k] for k in keep]


def prune_targets(program: Program) -> None:
    """Drop the targets no instruction goes to any more."""
    used = {t for i in program.all_instructions() for t in _targets(i)}
    program.targets = [t for t in program.targets if t.name in used]


def _targets(instruction) -> list[str]:
    names = [getattr(instruction, "target", None), getattr(instruction, "via", None)]
    return [n for n in names if isinstance(n, str)]
