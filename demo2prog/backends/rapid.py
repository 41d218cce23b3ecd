"""ABB RAPID backend: one MODULE per ABB robot program (templates/rapid/module.mod.j2).

Units are converted to RAPID's (mm, degrees, quaternions [q1..q4] = [w, x, y, z]).
Identifiers are mangled to RAPID's rules: letters, digits and '_', starting with a
letter, at most 32 characters, case-insensitive, no reserved words.
"""

from __future__ import annotations

import numpy as np

from demo2prog.backends.base import EmitContext, number, programs_for, render
from demo2prog.backends.mangle import Mangler, quote_comment
from demo2prog.ir.geometry import Pose
from demo2prog.ir.program import (
    AwaitTurn,
    GripperClose,
    GripperOpen,
    HandOver,
    AbsJointMove,
    CircularMove,
    JointMove,
    LinearMove,
    Program,
    SetOutput,
    SetPayload,
    WaitTime,
)

RESERVED = frozenset(
    """ALIAS AND BACKWARD CASE CONNECT CONST DEFAULT DIV DO ELSE ELSEIF ENDFOR ENDFUNC ENDIF
    ENDMODULE ENDPROC ENDRECORD ENDTEST ENDTRAP ENDWHILE ERROR EXIT FALSE FOR FROM FUNC GOTO IF
    INOUT LOCAL MOD MODULE NOSTEPIN NOT NOVIEW OR PERS PROC RAISE READONLY RECORD RETRY RETURN
    STEP SYSMODULE TEST THEN TO TRAP TRUE TRYNEXT UNDO VAR VIEWONLY WHILE WITH XOR
    main num bool string pos orient pose confdata extjoint robtarget jointtarget speeddata
    zonedata tooldata wobjdata loaddata signaldo signaldi tool0 wobj0 load0 fine""".split()
)
MAX_IDENTIFIER = 32
NINE_E9 = "9E+09"


def _position_mm(pose: Pose) -> str:
    return "[" + ", ".join(number(v * 1000.0, 2) for v in pose.position) + "]"


def _orient(pose: Pose) -> str:
    x, y, z, w = pose.rounded(6).orientation
    return "[" + ", ".join(number(v, 6) for v in (w, x, y, z)) + "]"


def _speed_name(tcp_speed: float) -> str:
    return f"v_{number(tcp_speed * 1000.0, 1).replace('.', 'p')}"


def _zone_name(zone: float) -> str:
    return "fine" if zone <= 0 else f"z_{number(zone * 1000.0, 1).replace('.', 'p')}"


def _speeddata(tcp_speed: float) -> str:
    # v_tcp mm/s, v_ori deg/s, v_leax mm/s, v_reax deg/s
    return f"[{number(tcp_speed * 1000.0, 1)}, 500, 5000, 1000]"


def _zonedata(zone: float) -> str:
    mm = zone * 1000.0
    # finep, pzone_tcp, pzone_ori, pzone_eax (mm), zone_ori (deg), zone_leax (mm), zone_reax (deg)
    return f"[FALSE, {number(mm, 1)}, {number(1.5 * mm, 1)}, {number(1.5 * mm, 1)}, {number(0.15 * mm, 2)}, {number(1.5 * mm, 1)}, {number(0.15 * mm, 2)}]"


def _cycle_time(program: Program) -> str | None:
    if program.cycle_time is None or program.timing is None:
        return None
    t = program.timing
    return f"{number(program.cycle_time, 1)} s (moving {number(t.motion, 1)} s, time-optimal bound {number(t.optimal_motion, 1)} s; dwell {number(t.dwell, 1)} s; waiting {number(t.waiting, 1)} s)"


def _confdata(config: tuple[int, int, int, int] | None) -> str:
    return "[" + ", ".join(str(int(v)) for v in (config or (0, 0, 0, 0))) + "]"


def _joint_target(joints: tuple[float, ...]) -> str:
    degrees = [number(np.degrees(v), 4) for v in joints]
    robax = (degrees + [NINE_E9] * 6)[:6]
    return f"[[{', '.join(robax)}], [{', '.join([NINE_E9] * 6)}]]"


class RapidBackend:
    name = "rapid"
    controllers = ("abb",)

    def emit(self, context: EmitContext) -> dict[str, str]:
        out = {}
        for program in programs_for(context, self.controllers):
            module_names = Mangler(MAX_IDENTIFIER, RESERVED, case_sensitive=False)
            module = module_names(program.name)
            out[f"rapid/{module}.mod"] = self.module(context, program, module)
        return out

    def module(self, context: EmitContext, program: Program, module: str) -> str:
        names = Mangler(MAX_IDENTIFIER, RESERVED | {module}, case_sensitive=False)
        tools = [
            {
                "name": names(t.name),
                "tcp": f"[{_position_mm(t.tcp)}, {_orient(t.tcp)}]",
                "load": f"[{number(t.mass, 3)}, [{', '.join(number(v * 1000.0, 1) for v in t.cog)}], [1, 0, 0, 0], 0, 0, 0]",
                "comment": quote_comment(t.device),
            }
            for t in program.tools
        ]
        wobjs = [
            {"name": names(w.name), "uframe": f"[{_position_mm(w.pose)}, {_orient(w.pose)}]", "comment": quote_comment(w.object_id)}
            for w in program.wobjs
        ]
        targets = [
            {
                "name": names(t.name),
                "value": f"[{_position_mm(t.pose)}, {_orient(t.pose)}, {_confdata(t.config)}, [{', '.join([NINE_E9] * 6)}]]",
                "wobj": names(t.wobj),
            }
            for t in program.targets
        ]
        configured = bool(program.targets) and all(t.config is not None for t in program.targets)
        wobj_of = {t.name: names(t.wobj) for t in program.targets}
        signals = {s.name: s for s in program.signals}
        transfer = context.cell.robot(program.robot).speeds.transfer
        speeds: dict[str, str] = {}
        zones: dict[str, str] = {}
        loads: dict[str, str] = {}
        instructions = []
        for instruction in program.instructions:
            comment = f"{instruction.source.segment} {number(instruction.source.start_s, 2)}-{number(instruction.source.end_s, 2)}s {instruction.source.task}"
            line = self._instruction(instruction, program, transfer, names, wobj_of, signals, speeds, zones, loads)
            instructions.append({"lines": line, "comment": quote_comment(comment)})
        return render(
            "rapid/module.mod.j2",
            header=quote_comment(context.header),
            module=module,
            robot=quote_comment(program.robot),
            base=f"[{_position_mm(program.base)}, {_orient(program.base)}]",
            signals=[{"name": quote_comment(s.name), "kind": s.kind, "index": s.index, "controller_name": quote_comment(s.controller_name)} for s in program.signals],
            tools=tools,
            wobjs=wobjs,
            targets=targets,
            home=_joint_target(program.home),
            speeds=sorted(speeds.items()),
            zones=sorted(zones.items()),
            loads=sorted(loads.items()),
            instructions=instructions,
            configured=configured,
            cycle_time=_cycle_time(program),
        )

    def _instruction(self, i, program, transfer, names, wobj_of, signals, speeds, zones, loads) -> list[str]:
        def speed(value: float) -> str:
            name = _speed_name(value)
            speeds[name] = _speeddata(value)
            return name

        def zone(value: float) -> str:
            name = _zone_name(value)
            if name != "fine":
                zones[name] = _zonedata(value)
            return name

        def do(signal: str, value: bool) -> str:
            return f"SetDO {signals[signal].controller_name}, {int(value)};"

        if isinstance(i, AbsJointMove):
            return [f"MoveAbsJ home, {speed(transfer)}, fine, tool0;"]
        if isinstance(i, (JointMove, LinearMove)):
            verb = "MoveJ" if isinstance(i, JointMove) else "MoveL"
            return [f"{verb} {names(i.target)}, {speed(i.tcp_speed)}, {zone(i.zone)}, {names(i.tool)} \\WObj:={wobj_of[i.target]};"]
        if isinstance(i, CircularMove):
            return [f"MoveC {names(i.via)}, {names(i.target)}, {speed(i.tcp_speed)}, {zone(i.zone)}, {names(i.tool)} \\WObj:={wobj_of[i.target]};"]
        if isinstance(i, GripperClose):
            return [do(f"{i.device}_open", False), do(f"{i.device}_close", True), f"WaitTime {number(i.settle, 3)};"]
        if isinstance(i, GripperOpen):
            return [do(f"{i.device}_close", False), do(f"{i.device}_open", True), f"WaitTime {number(i.settle, 3)};"]
        if isinstance(i, SetPayload):
            if i.mass <= 0:
                return ["GripLoad load0;"]
            tool = program.tool(i.tool)
            cog_tool = tool.tcp.inverse().compose(Pose(tuple(i.cog))).p  # payload cog in the tool frame
            name = names(f"load_{number(i.mass * 1000, 1)}g")
            loads[name] = f"[{number(i.mass, 4)}, [{', '.join(number(v * 1000.0, 1) for v in cog_tool)}], [1, 0, 0, 0], 0, 0, 0]"
            return [f"GripLoad {name};"]
        if isinstance(i, SetOutput):
            return [do(i.signal, i.value)]
        if isinstance(i, WaitTime):
            return [f"WaitTime {number(i.seconds, 3)};"]
        if isinstance(i, HandOver):
            return [do("turn_out", i.count % 2 == 1)]
        if isinstance(i, AwaitTurn):
            return [f"WaitDI {signals['turn_in'].controller_name}, {i.count % 2};"]
        raise NotImplementedError(f"RAPID backend: no translation for {type(i).__name__}")


BACKEND = RapidBackend()
