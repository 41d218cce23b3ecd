"""A readable listing of the task list or the robot programs, one line per item, for
`compile --print-after PASS` (docs/passes.md)."""

from __future__ import annotations

import dataclasses
from typing import Any

from demo2prog.backends.mangle import escape_text
from demo2prog.ir.program import Program, Programs
from demo2prog.ir.tasks import Tasks


def listing(ir: Any) -> str:
    """One line per item; names from the cell or the recording are escaped (backends/mangle.py)
    so that a name holding a line break or a control character stays on its line."""
    if isinstance(ir, Tasks):
        text = _tasks(ir)
    elif isinstance(ir, Programs):
        text = "\n".join(_program(p) for p in ir.programs)
    else:
        raise TypeError(f"no listing for {type(ir).__name__}")
    return "\n".join(escape_text(line) for line in text.split("\n"))


def _tasks(tasks: Tasks) -> str:
    lines = []
    for task in tasks.tasks:
        parameters = " ".join(f"{p.name}={p.value}" for p in task.parameters)
        batch = f" batch={task.batch}" if task.batch else ""
        lines.append(f"{task.id} ({task.action_id}) {task.task_type} {task.robot}/{task.device} {parameters}{batch}")
    return "\n".join(lines)


def _program(program: Program) -> str:
    lines = [f"program {program.name} ({program.robot}, {program.controller})"]
    lines += [f"  {_instruction(i)}" for i in program.instructions]
    for routine in program.routines:
        lines.append(f" routine {routine.name}")
        lines += [f"  {_instruction(i)}" for i in routine.instructions]
    if program.cycle_time is not None:
        lines.append(f"  ; estimated cycle time {program.cycle_time:.2f} s")
    return "\n".join(lines)


def _instruction(instruction: Any) -> str:
    fields = [f for f in dataclasses.fields(instruction) if f.name not in ("source",)]
    values = [f"{f.name}={_value(getattr(instruction, f.name))}" for f in fields if getattr(instruction, f.name) is not None]
    return f"{instruction.OP} {' '.join(values)}  ; {instruction.source.segment} {instruction.source.task}"


def _value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple):
        return "(" + ",".join(_value(v) for v in value) + ")"
    return str(value)
