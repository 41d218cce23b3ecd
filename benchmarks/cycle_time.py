"""Cycle times of the generated programs against their time-optimal bound and against the
human demonstration, the time each pass takes, and inverse-kinematics throughput, for
every bundled example that has a cell (examples/*/cell.yaml).

- cycle: the cell's cycle time as generated (time-motions' controller model, docs/timing.md);
- bound: the same programs with every chain of motions at TOPP-RA's time-optimal law
  along the same joint paths under the same limits;
- demo: the length of the recording the programs were compiled from.

Pass times come from one compile per example (the pipeline reports after each pass).
IK: `solve_path` over the flange poses of each program's Cartesian targets in program
order (what solve-kinematics does per target) and `interpolate_linear` along each linear
move (5 mm steps), repeated for at least half a second. No thresholds: the numbers are
for people, tests never assert on time.
"""

from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from demo2prog.pipeline import CompileOptions, compile_demo  # noqa: E402

MIN_SECONDS = 0.5  # each IK measurement repeats until it took this long


class _PassClock:
    """A printer for the pass pipeline that only notes when each pass finished."""

    def __init__(self) -> None:
        self.finished: list[tuple[str, float]] = []

    def __call__(self, name: str, ir) -> None:
        self.finished.append((name, time.perf_counter()))


def pass_seconds(clock: _PassClock, stage_seconds: dict[str, float]) -> dict[str, float]:
    """Seconds per pass: the gap between the reports of consecutive passes of a stage; the
    first pass of a stage gets what the stage took besides the others."""
    from demo2prog.passes import registry

    known = registry()
    out: dict[str, float] = {}
    for stage, total_key in (("tasks", "task passes"), ("programs", "program passes")):
        marks = [(n, t) for n, t in clock.finished if known[n].stage == stage]
        for (name, t), (_, before) in zip(marks[1:], marks):
            out[name] = t - before
        if marks:
            out[marks[0][0]] = max(0.0, stage_seconds[total_key] - sum(out.get(n, 0.0) for n, _ in marks[1:]))
    return out


def _repeat(work) -> tuple[int, float]:
    """(how many times, seconds) running `work` until MIN_SECONDS have passed."""
    count, began = 0, time.perf_counter()
    while True:
        work()
        count += 1
        elapsed = time.perf_counter() - began
        if elapsed >= MIN_SECONDS:
            return count, elapsed


def ik_rates(result, cell) -> list[tuple[str, str, int, float, int, float]]:
    """Per program: (program, model, targets, solve_path poses/s, line waypoints, interpolate_linear waypoints/s)."""
    from demo2prog.ir.program import CARTESIAN_MOTIONS, AbsJointMove, CircularMove, LinearMove
    from demo2prog.passes.kinematics import flange_in_base
    from demo2prog.robots import ik, load_robot

    rows = []
    for program in result.programs.programs:
        robot = cell.robot(program.robot)
        if robot.urdf is None:
            continue
        model = load_robot(str(robot.urdf))
        home = np.array(program.home, dtype=float)
        flanges, lines = [], []
        q = home
        for i in program.all_instructions():
            if isinstance(i, AbsJointMove):
                q = np.array(i.joints, dtype=float)
                continue
            if not isinstance(i, CARTESIAN_MOTIONS) or program.wobj(program.target(i.target).wobj).moved_by:
                continue
            names = [i.via, i.target] if isinstance(i, CircularMove) else [i.target]
            goal = flange_in_base(program, i.target, i.tool)
            flanges += [flange_in_base(program, n, i.tool) for n in names]
            if type(i) is LinearMove:
                lines.append((model.flange_pose(q), goal, q))
            q = np.array(program.target(i.target).joints, dtype=float)
        if not flanges:
            continue
        wanted = ik.configuration(model, np.array(program.target(next(t.name for t in program.targets if t.joints)).joints))
        ik.solve_path(model, flanges[:1], home, configuration=wanted)  # the model's chain and seed library, once
        count, seconds = _repeat(lambda: ik.solve_path(model, flanges, home, configuration=wanted))
        path_rate = count * len(flanges) / seconds
        waypoints = [0]

        def follow_lines() -> None:
            waypoints[0] = 0
            for start, goal, q0 in lines:
                try:
                    waypoints[0] += len(ik.interpolate_linear(model, start, goal, q0))
                except ik.CartesianMoveError:
                    pass

        count, seconds = _repeat(follow_lines) if lines else (0, 1.0)
        rows.append((program.name, robot.model, len(flanges), path_rate, waypoints[0], count * waypoints[0] / seconds))
    return rows


def main() -> None:
    from demo2prog.cell import load_cell
    from demo2prog.passes import default_pipeline

    examples = sorted(p.parent for p in (ROOT / "examples").glob("*/cell.yaml"))
    # a first compile loads the reasoner, pinocchio, toppra and ruckig: not counted
    compile_demo(str(examples[0] / "demo.mcap"), str(examples[0] / "cell.yaml"), CompileOptions(targets=("pddl",)))
    print(f"Python {platform.python_version()}, {os.cpu_count()} CPUs, {len(examples)} examples")
    rows, passes, ik_rows = [], {}, []
    for example in examples:
        clock = _PassClock()
        began = time.perf_counter()
        options = CompileOptions(print_after=("all",), printer=clock)
        result = compile_demo(str(example / "demo.mcap"), str(example / "cell.yaml"), options)
        compile_seconds = time.perf_counter() - began
        demo = (result.recording.end_ns - result.recording.start_ns) / 1e9
        cycle, bound = result.programs.cycle_time, result.programs.optimal_cycle_time
        robots = ", ".join(p.robot for p in result.programs.programs)
        rows.append((example.name, robots, demo, cycle, bound, compile_seconds))
        passes[example.name] = pass_seconds(clock, result.stage_seconds)
        ik_rows += [(example.name, *row) for row in ik_rates(result, load_cell(str(example / "cell.yaml")))]

    print("\nCycle time of the generated programs (s)")
    print("| example | robots | demo | cycle | bound | cycle / bound | cycle / demo | compile |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for name, robots, demo, cycle, bound, seconds in rows:
        ratio = f"{cycle / bound:.3f}" if cycle and bound else "-"
        to_demo = f"{cycle / demo:.2f}" if cycle else "-"
        print(f"| {name} | {robots} | {demo:.1f} | {cycle:.2f} | {bound:.2f} | {ratio} | {to_demo} | {seconds:.1f} |")

    names = default_pipeline()
    print("\nPass times (ms, one compile)")
    print("| example | " + " | ".join(names) + " |")
    print("|---|" + "---:|" * len(names))
    for example, seconds in passes.items():
        print(f"| {example} | " + " | ".join(f"{seconds[n] * 1000:.0f}" if n in seconds else "-" for n in names) + " |")

    print("\nInverse kinematics (poses/s)")
    print("| example | program | model | targets | solve_path | line waypoints | interpolate_linear |")
    print("|---|---|---|---:|---:|---:|---:|")
    for example, program, model, targets, path_rate, waypoints, line_rate in ik_rows:
        print(f"| {example} | {program} | {model} | {targets} | {path_rate:,.0f} | {waypoints} | {line_rate:,.0f} |")


if __name__ == "__main__":
    main()
