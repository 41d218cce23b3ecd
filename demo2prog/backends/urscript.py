"""Universal Robots URScript backend: one script per UR robot program (templates/urscript/program.script.j2).

Units are URScript's: metres, radians, seconds. Poses are p[x, y, z, rx, ry, rz] with the
orientation as a rotation vector (unit axis times angle). Work objects become pose
variables in the robot base frame, targets pose variables relative to their work object,
and every move goes to pose_trans(wobj, target). The file defines the program and then
calls it, so it runs as a script.

Blend radii are the IR's zones, clamped so that neighbouring blends cannot overlap: at most
half the distance to the previous and to the next target. A move that is not followed by
another move with the same tool stops at its target (r=0): URScript runs the next statement
as soon as a blend begins, so a gripper, I/O, payload or wait step would otherwise happen
before the robot arrives.

set_payload takes everything on the flange (tool and workpiece), whereas the IR's
SetPayload is what the tool carries in addition to itself: the backend adds the tool's mass
and combines the centres of gravity.

Identifiers are mangled to URScript's rules: letters, digits and '_', starting with a
letter, case-sensitive, at most 63 characters, no keywords and no built-in function names.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from demo2prog.backends.base import EmitContext, number, programs_for, render
from demo2prog.backends.mangle import Mangler, quote_comment
from demo2prog.diagnostics import DemoError
from demo2prog.ir.geometry import Pose
from demo2prog.ir.program import (
    AwaitTurn,
    GripperClose,
    GripperOpen,
    HandOver,
    Instruction,
    AbsJointMove,
    CircularMove,
    JointMove,
    LinearMove,
    Program,
    Signal,
    SetOutput,
    SetPayload,
    WaitTime,
)

RESERVED = frozenset(
    """def end if elif else while for in return thread run kill join global local True False
    not and or xor halt sync sleep pi break continue
    p movej movel movep movec servoj speedj speedl stopj stopl set_tcp set_payload
    set_payload_mass set_payload_cog pose_trans pose_inv pose_add pose_sub pose_dist
    set_standard_digital_out get_standard_digital_in set_standard_analog_out
    set_digital_out get_digital_in set_tool_digital_out get_tool_digital_in
    set_configurable_digital_out get_configurable_digital_in get_actual_tcp_pose
    get_actual_joint_positions get_inverse_kin get_forward_kin popup textmsg
    socket_open socket_send_string socket_close""".split()
)
MAX_IDENTIFIER = 63
JOINT_ACCEL = 1.4  # rad/s^2, every movej
LINEAR_ACCEL = 1.2  # m/s^2, every movel
STANDARD_IO = range(8)  # standard digital inputs and outputs 0-7


def rotation_vector(quaternion: Sequence[float]) -> np.ndarray:
    """Axis * angle (angle in [0, pi]) of the rotation a quaternion [x, y, z, w] describes."""
    q = np.asarray(quaternion, dtype=float)
    q = q / np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    vector = q[:3]
    sine = float(np.linalg.norm(vector))  # sin(angle / 2)
    if sine < 1e-12:
        return 2.0 * vector  # angle -> 0: axis * angle ~ 2 * vector part
    if abs(q[3]) < 1e-12 and vector[np.flatnonzero(np.abs(vector) > 1e-12)[0]] < 0:
        vector = -vector  # half turn: +axis and -axis are the same rotation; print one of them
    return vector / sine * (2.0 * math.atan2(sine, q[3]))


def pose_literal(pose: Pose) -> str:
    values = list(pose.position) + list(rotation_vector(pose.orientation))
    return "p[" + ", ".join(number(v, 6) for v in values) + "]"


def _vector(values: Sequence[float], decimals: int = 6) -> str:
    return "[" + ", ".join(number(v, decimals) for v in values) + "]"


def _floor_micrometre(value: float) -> float:
    """Round down to 6 decimals, so a clamped radius still prints at most its limit."""
    return math.floor(value * 1e6 + 1e-6) / 1e6


def blend_radii(program: Program) -> dict[int, float]:
    """Blend radius (m) per index of a JointMove/LinearMove in program.instructions."""
    positions = _base_positions(program)
    instructions = program.instructions
    radii: dict[int, float] = {}
    previous: int | None = None  # index of the last motion before the current one
    for k, i in enumerate(instructions):
        if isinstance(i, (JointMove, LinearMove)):
            radii[k] = _blend_radius(k, previous, instructions, positions)
        if isinstance(i, (AbsJointMove, JointMove, LinearMove, CircularMove)):
            previous = k
    return radii


def _blend_radius(k: int, previous: int | None, instructions: list[Instruction], positions: dict[str, np.ndarray]) -> float:
    move = instructions[k]
    following = instructions[k + 1] if k + 1 < len(instructions) else None
    if move.zone <= 0 or not isinstance(following, (JointMove, LinearMove)) or following.tool != move.tool:
        return 0.0
    before = instructions[previous] if previous is not None else None
    if not isinstance(before, (JointMove, LinearMove)):
        return 0.0  # coming from a joint target (or nowhere): the path length is unknown here
    here = positions[move.target]
    limit = min(np.linalg.norm(here - positions[before.target]), np.linalg.norm(positions[following.target] - here)) / 2
    return _floor_micrometre(min(move.zone, float(limit)))


def _base_positions(program: Program) -> dict[str, np.ndarray]:
    """TCP position of every target in the robot base frame."""
    wobjs = {w.name: w.pose for w in program.wobjs}
    return {t.name: wobjs[t.wobj].compose(t.pose).p for t in program.targets}


def _cycle_time(program: Program) -> str | None:
    if program.cycle_time is None or program.timing is None:
        return None
    t = program.timing
    return f"{number(program.cycle_time, 1)} s (moving {number(t.motion, 1)} s, time-optimal bound {number(t.optimal_motion, 1)} s; dwell {number(t.dwell, 1)} s; waiting {number(t.waiting, 1)} s)"


class URScriptBackend:
    name = "urscript"
    controllers = ("ur",)

    def emit(self, context: EmitContext) -> dict[str, str]:
        out = {}
        program_names = Mangler(MAX_IDENTIFIER, RESERVED)
        for program in programs_for(context, self.controllers):
            name = program_names(program.name)
            out[f"urscript/{name}.script"] = self.script(context, program, name)
        return out

    def script(self, context: EmitContext, program: Program, name: str) -> str:
        names = Mangler(MAX_IDENTIFIER, RESERVED | {name})
        tools = [
            {"name": names(t.name), "tcp": pose_literal(t.tcp), "comment": quote_comment(t.device), "mass": number(t.mass, 3), "cog": _vector(t.cog)}
            for t in program.tools
        ]
        wobjs = [
            {"name": names(w.name), "pose": pose_literal(w.pose), "comment": quote_comment(w.object_id)}
            for w in program.wobjs
        ]
        targets = [
            {"name": names(t.name), "pose": pose_literal(t.pose), "wobj": names(t.wobj), "joints": _vector(t.joints) if t.joints else None, "joints_name": names(f"{t.name}_q")}
            for t in program.targets
        ]
        writer = _Writer(context, program, names)
        instructions = [{"lines": writer.lines(k, i), "comment": quote_comment(_source_map(i))} for k, i in enumerate(program.instructions)]
        return render(
            "urscript/program.script.j2",
            header=quote_comment(context.header),
            robot=quote_comment(program.robot),
            base=pose_literal(program.base),
            signals=[{"name": quote_comment(s.name), "kind": s.kind, "index": s.index} for s in program.signals],
            name=name,
            joint_accel=number(JOINT_ACCEL, 3),
            linear_accel=number(LINEAR_ACCEL, 3),
            tools=tools,
            wobjs=wobjs,
            targets=targets,
            instructions=instructions,
            cycle_time=_cycle_time(program),
        )


def _accel(i, default: float) -> float:
    """The move's acceleration from time-motions (the arm's limit along its path), else the default."""
    return i.acceleration if i.acceleration else default


def _source_map(i: Instruction) -> str:
    s = i.source
    return f"{s.segment} {number(s.start_s, 2)}-{number(s.end_s, 2)}s {s.task}"


class _Writer:
    """URScript lines per IR instruction; remembers the active tool."""

    def __init__(self, context: EmitContext, program: Program, names: Mangler):
        self.context = context
        self.program = program
        self.names = names
        self.radii = blend_radii(program)
        self.signals = {s.name: s for s in program.signals}
        self.wobj_of = {t.name: names(t.wobj) for t in program.targets}
        self.joints_of = {t.name: names(f"{t.name}_q") for t in program.targets if t.joints}
        self.tool: str | None = None

    def lines(self, k: int, i: Instruction) -> list[str]:
        if isinstance(i, AbsJointMove):
            return [f"movej({_vector(i.joints)}, a={number(_accel(i, JOINT_ACCEL), 3)}, v={number(i.joint_speed, 3)})"]
        if isinstance(i, (JointMove, LinearMove)):
            return self._tool(i.tool) + [self._move(i, self.radii[k])]
        if isinstance(i, CircularMove):
            via = f"pose_trans({self.wobj_of[i.via]}, {self.names(i.via)})"
            to = f"pose_trans({self.wobj_of[i.target]}, {self.names(i.target)})"
            # mode=0: the tool keeps the orientation of the target (the knob spins in the fingers)
            return self._tool(i.tool) + [f"movec({via}, {to}, a={number(_accel(i, LINEAR_ACCEL), 3)}, v={number(i.tcp_speed, 3)}, r=0, mode=0)"]
        if isinstance(i, GripperClose):
            return [self._out(f"{i.device}_open", False), self._out(f"{i.device}_close", True), f"sleep({number(i.settle, 3)})"]
        if isinstance(i, GripperOpen):
            return [self._out(f"{i.device}_close", False), self._out(f"{i.device}_open", True), f"sleep({number(i.settle, 3)})"]
        if isinstance(i, SetPayload):
            return [self._payload(i)]
        if isinstance(i, SetOutput):
            return [self._out(i.signal, i.value)]
        if isinstance(i, WaitTime):
            return [f"sleep({number(i.seconds, 3)})"]
        if isinstance(i, HandOver):
            return [self._out("turn_out", i.count % 2 == 1)]
        if isinstance(i, AwaitTurn):
            index = self._signal("turn_in", "input").index
            return [f"while get_standard_digital_in({index}) != {i.count % 2 == 1}:", "  sync()", "end"]
        raise NotImplementedError(f"URScript backend: no translation for {type(i).__name__}")

    def _tool(self, tool: str) -> list[str]:
        if tool == self.tool:
            return []
        self.tool = tool
        return [f"set_tcp({self.names(tool)})"]

    def _move(self, i: JointMove | LinearMove, radius: float) -> str:
        where = f"pose_trans({self.wobj_of[i.target]}, {self.names(i.target)})"
        if isinstance(i, JointMove):
            # to the joints demo2prog solved (one arm configuration for the program), else to the pose
            where = self.joints_of.get(i.target, where)
            return f"movej({where}, a={number(_accel(i, JOINT_ACCEL), 3)}, v={number(i.joint_speed, 3)}, r={number(radius, 6)})"
        return f"movel({where}, a={number(_accel(i, LINEAR_ACCEL), 3)}, v={number(i.tcp_speed, 3)}, r={number(radius, 6)})"

    def _payload(self, i: SetPayload) -> str:
        tool = self.program.tool(i.tool)
        mass = tool.mass + i.mass
        if mass <= 0:
            return "set_payload(0.0)"
        cog = (tool.mass * np.array(tool.cog, dtype=float) + i.mass * np.array(i.cog, dtype=float)) / mass
        return f"set_payload({number(mass, 3)}, {_vector(cog)})"

    def _out(self, signal: str, value: bool) -> str:
        return f"set_standard_digital_out({self._signal(signal, 'output').index}, {value})"

    def _signal(self, name: str, kind: str) -> Signal:
        signal = self.signals.get(name)
        robot = quote_comment(self.program.robot)
        if signal is None:
            known = ", ".join(sorted(self.signals)) or "none"
            raise DemoError(self.context.cell.path, f"URScript for robot '{robot}' needs a signal '{quote_comment(name)}'; the program has: {quote_comment(known)}")
        if signal.kind != kind or signal.index not in STANDARD_IO:
            raise DemoError(
                self.context.cell.path,
                f"signal '{quote_comment(name)}' of robot '{robot}' must be a standard digital {kind} 0-7, not {signal.kind} {signal.index}",
            )
        return signal


BACKEND = URScriptBackend()
