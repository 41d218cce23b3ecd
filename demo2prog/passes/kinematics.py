"""solve-kinematics: joints and configuration for every target, checked against the arm.

For each program, in the order the controller runs it, every Cartesian target is solved
with the robot's model (its URDF, pinocchio) from the joints of the previous one, in one
arm configuration for the whole program (the one nearest the home position at the first
target): no wrist flips or 2π turns between neighbouring targets. Each target keeps its
joints and its confdata (cf1, cf4, cf6, cfx). A target out of reach or outside the joint
limits (the URDF's, narrowed by the cell's `joints_deg`) is a diagnostic at the
instruction; so is a linear move that would pass a singularity or leave the limits on
its way. A configuration change the arm cannot avoid is a warning.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.geometry import Pose
from demo2prog.ir.program import CARTESIAN_MOTIONS, AbsJointMove, CircularMove, ForceControlledMove, GuardedSearch, JointMove, LinearMove, Program, Programs, SyncMoveOff, SyncMoveOn
from demo2prog.passes import PassContext

LINEAR = (LinearMove, GuardedSearch, ForceControlledMove)
TAUGHT_TOLERANCE = 0.01  # rad: a line ending this close to the taught joints reproduces them
STRAIGHT_TOLERANCE = 0.003  # m: a joint move this close to the line is the same motion


@dataclass(frozen=True)
class SolveKinematics:
    name: ClassVar[str] = "solve-kinematics"
    stage: ClassVar[str] = "programs"
    check_linear: bool = True  # follow every linear move's line through the arm's joints
    elbow: str = "any"  # "up" or "down": keep the elbow so (seed 004's arm exchange under constraint)

    def run(self, programs: Programs, context: PassContext) -> Programs:
        # Arms that follow another arm's flange are solved after the arms they follow.
        followers = {p.name for p in programs.programs if any(w.moved_by for w in p.wobjs)}
        carried: dict[tuple[str, int], Pose] = {}
        for program in sorted(programs.programs, key=lambda p: p.name in followers):
            robot = context.cell.robot(program.robot)
            if robot.urdf is None:
                programs.warnings.append(f"robot '{robot.id}' has no kinematic model (model or urdf): its targets carry no joints")
                continue
            if self.elbow not in ("any", "up", "down"):
                raise DemoError("--pass-option", f"{self.name}.elbow: '{self.elbow}' is not one of any, up, down")
            solver = _Solver(program, robot, context, self.check_linear, carried, self.elbow)
            solver.solve()
            carried.update(solver.flanges_in_world())
        return programs


def flange_in_base(program: Program, target_name: str, tool_name: str) -> Pose:
    target = program.target(target_name)
    tcp = program.tool(tool_name).tcp
    return program.wobj(target.wobj).pose.compose(target.pose).compose(tcp.inverse())


class _Solver:
    def __init__(self, program: Program, robot, context: PassContext, check_linear: bool, carried: dict | None = None, elbow: str = "any"):
        from demo2prog.robots import load_robot
        from demo2prog.robots import ik

        self.ik = ik
        self.program = program
        self.robot = robot
        self.context = context
        self.check_linear = check_linear
        self.model = load_robot(str(robot.urdf))
        limits = robot.limits
        self.lower, self.upper = self._limits(limits.joints_min, limits.joints_max)
        self.configuration = None
        self.solved: dict[str, np.ndarray] = {}
        self.elbow = elbow
        self.carried = carried or {}  # (robot, synchronised block, sync id) -> the flange of that arm in the world there

    def _limits(self, low, high):
        dof = self.model.dof
        for values in (low, high):
            if values is not None and len(values) != dof:
                raise DemoError(self.context.cell.path, f"robot '{self.robot.id}': joints_deg has {len(values)} values, the arm {dof} joints", Location(line=self.robot.limits.line))
        return low, high

    def solve(self) -> None:
        self.configuration = self._best_configuration()
        self.taught = {t.name for t in self.program.targets if t.joints is not None}
        self.replaced: dict[int, JointMove] = {}
        q = np.array(self.program.home, dtype=float)
        flange = self.model.flange_pose(q)
        block = None
        for instruction in self.program.all_instructions():
            if isinstance(instruction, (SyncMoveOn, SyncMoveOff)):
                block = instruction.name if isinstance(instruction, SyncMoveOn) else None
            if isinstance(instruction, AbsJointMove):
                q, flange = np.array(instruction.joints, dtype=float), self.model.flange_pose(instruction.joints)
                continue
            if not isinstance(instruction, CARTESIAN_MOTIONS):
                continue
            names = [instruction.via, instruction.target] if isinstance(instruction, CircularMove) else [instruction.target]
            for name in names:
                goal = self._goal(name, instruction, block)
                if isinstance(instruction, LINEAR) and self.check_linear:
                    # a linear move arrives where following the line leads the joints
                    q = self._linear(instruction, name, flange, goal, q)
                else:
                    q = self._joints(name, goal, q, instruction)
                flange = self.model.flange_pose(q)
        for routine in [self.program, *self.program.routines]:
            routine.instructions = [self.replaced.get(id(i), i) for i in routine.instructions]

    def _goal(self, name: str, instruction, block: str | None) -> Pose:
        """The flange pose in the base frame the target asks for. A target in a work object
        the other arm's flange carries (master-slave) is where that flange is at the motion
        of the same synchronised block and id, solved before this arm."""
        wobj = self.program.wobj(self.program.target(name).wobj)
        if not wobj.moved_by:
            return flange_in_base(self.program, name, instruction.tool)
        key = (wobj.moved_by, block, getattr(instruction, "sync_id", None))
        if key not in self.carried:
            raise DemoError(
                self.context.demo,
                f"target {name} of robot '{self.robot.id}' follows the flange of '{wobj.moved_by}', which makes no synchronised motion {key[2]} in block {block}",
                Location(detail=instruction.source.describe()),
            )
        target = self.program.target(name)
        tcp = self.program.tool(instruction.tool).tcp
        return self.robot.base.inverse().compose(self.carried[key]).compose(wobj.pose).compose(target.pose).compose(tcp.inverse())

    def flanges_in_world(self) -> dict[tuple[str, str, int], Pose]:
        """Where this arm's flange is at the end of each of its synchronised motions."""
        out = {}
        block = None
        for instruction in self.program.all_instructions():
            if isinstance(instruction, (SyncMoveOn, SyncMoveOff)):
                block = instruction.name if isinstance(instruction, SyncMoveOn) else None
            elif block is not None and isinstance(instruction, CARTESIAN_MOTIONS) and getattr(instruction, "sync_id", None) is not None:
                joints = self.program.target(instruction.target).joints
                if joints is not None:
                    out[(self.robot.id, block, instruction.sync_id)] = self.robot.base.compose(self.model.flange_pose(np.array(joints)))
        return out

    def _goals(self) -> list[tuple[str, Pose, tuple | None]]:
        """Every Cartesian target the arm goes to, in order, with the taught joints if any."""
        out = []
        for instruction in self.program.all_instructions():
            if not isinstance(instruction, CARTESIAN_MOTIONS) or self.program.wobj(self.program.target(instruction.target).wobj).moved_by:
                continue
            names = [instruction.via, instruction.target] if isinstance(instruction, CircularMove) else [instruction.target]
            out += [(n, flange_in_base(self.program, n, instruction.tool), self.program.target(n).joints) for n in names]
        return out

    def _best_configuration(self):
        """The arm configuration of the whole program: of the taught joints if there are
        any, else the one that reaches the most targets with the least joint travel from
        home (not merely the solution nearest home at the first target)."""
        goals = self._goals()
        taught = next((joints for _, _, joints in goals if joints is not None), None)
        if taught is not None:
            return self.ik.configuration(self.model, np.array(taught))
        if not goals:
            return None if self.elbow == "any" else self.ik.Configuration(elbow=self.elbow)
        home = np.array(self.program.home, dtype=float)
        flanges = [goal for _, goal, _ in goals]
        best = None
        for index in range(8):
            wanted = self.ik.Configuration.from_index(index)
            if self.elbow != "any" and wanted.elbow != self.elbow:
                continue
            solution = self.ik.solve_path(self.model, flanges, home, configuration=wanted, lower=self.lower, upper=self.upper)
            joints = solution.array()
            reached = ~np.isnan(joints).any(axis=1)
            path = np.vstack([home, joints[reached]])
            travel = float(np.abs(np.diff(path, axis=0)).sum())
            score = (len(solution.unreachable) + len(solution.configuration_changes), travel)
            if best is None or score < best[0]:
                best = (score, wanted)
        return best[1]

    def _joints(self, name: str, goal: Pose, previous: np.ndarray, instruction) -> np.ndarray:
        target = self.program.target(name)
        if name in self.solved:
            return self.solved[name]
        if target.joints is not None:  # taught: the arm was there
            q = np.array(target.joints, dtype=float)
        else:
            solution = self.ik.solve_path(self.model, [goal], previous, configuration=self.configuration, lower=self.lower, upper=self.upper)
            if solution.unreachable:
                reason = solution.unreachable[0]
                raise DemoError(self.context.demo, f"target {name} of robot '{self.robot.id}' cannot be reached ({reason})", Location(detail=instruction.source.describe()))
            if solution.configuration_changes and self.elbow not in ("any", solution.configurations[0].elbow):
                raise DemoError(self.context.demo, f"target {name} of robot '{self.robot.id}' cannot be reached with the elbow {self.elbow} (solve-kinematics.elbow)", Location(detail=instruction.source.describe()))
            if solution.configuration_changes:
                self.program_warning(f"{instruction.source.describe()}: robot '{self.robot.id}' changes its arm configuration at {name} ({self.configuration} -> {solution.configurations[0]})")
            q = solution.joints[0]
            if self.configuration is None:
                self.configuration = solution.configurations[0]
        self.configuration = self.configuration or self.ik.configuration(self.model, q)
        self._record(name, q)
        return q

    def _linear(self, instruction, name: str, start: Pose, goal: Pose, q: np.ndarray) -> np.ndarray:
        """Follow the line; a taught target the line would reach with other joints than the
        arm had there (a wrist turned the other way round), or not at all, is reached with
        a joint move to the taught joints instead."""
        taught = np.array(self.program.target(name).joints) if name in self.taught else None
        if taught is None:
            q = self._follow_line(instruction, start, goal, q)
            self._record(name, q)
            return q
        try:
            end = self.ik.interpolate_linear(self.model, start, goal, q, lower=self.lower, upper=self.upper)[-1]
            turned = np.abs((end - taught + np.pi) % (2 * np.pi) - np.pi)  # a whole turn of a joint is the same pose
            if float(turned.max()) < TAUGHT_TOLERANCE:
                self._record(name, taught)
                return end
            why = f"its line would end with axis {int(np.argmax(turned)) + 1} turned {np.degrees(turned.max()):.0f} degrees from the taught joints"
        except self.ik.CartesianMoveError as error:
            why = f"its line cannot be followed ({error.reason})"
        speeds = self.robot.speeds
        self.replaced[id(instruction)] = JointMove(instruction.target, instruction.tool, instruction.tcp_speed, speeds.joint, instruction.zone, instruction.source, instruction.sync_id)
        deviation = self._joint_move_deviation(q, taught, start, goal, instruction.tool)
        if deviation > STRAIGHT_TOLERANCE:  # not the same path any more: say so
            self.program_warning(f"{instruction.source.describe()}: the taught linear move to {name} is made a joint move ({deviation * 1000:.0f} mm off the line): {why}")
        self._record(name, taught)
        return taught

    def _joint_move_deviation(self, q0: np.ndarray, q1: np.ndarray, start: Pose, goal: Pose, tool: str) -> float:
        """How far the TCP of a joint move q0 -> q1 strays from the straight line."""
        tcp = self.program.tool(tool).tcp
        a, b = start.compose(tcp).p, goal.compose(tcp).p
        worst = 0.0
        for f in np.linspace(0.0, 1.0, 13):
            p = self.model.flange_pose(q0 + f * (q1 - q0)).compose(tcp).p
            t = np.clip(np.dot(p - a, b - a) / max(float(np.dot(b - a, b - a)), 1e-18), 0.0, 1.0)
            worst = max(worst, float(np.linalg.norm(p - (a + t * (b - a)))))
        return worst

    def _record(self, name: str, q: np.ndarray) -> None:
        """The target's joints (taught ones stay) and their confdata, once."""
        if name not in self.solved:
            target = self.program.target(name)
            if target.joints is None:
                target.joints = tuple(round(float(v), 6) for v in q)
            target.config = self.ik.abb_confdata(self.model, np.array(target.joints))
            self.solved[name] = np.array(target.joints)

    def _follow_line(self, instruction, start: Pose, goal: Pose, q: np.ndarray) -> np.ndarray:
        try:
            return self.ik.interpolate_linear(self.model, start, goal, q, lower=self.lower, upper=self.upper)[-1]
        except self.ik.CartesianMoveError as error:
            raise DemoError(
                self.context.demo,
                f"{instruction.OP} of robot '{self.robot.id}' to {instruction.target} cannot be made in a straight line: {error.reason}",
                Location(detail=instruction.source.describe()),
            ) from None

    def program_warning(self, message: str) -> None:
        self.context.warnings.append(message)
