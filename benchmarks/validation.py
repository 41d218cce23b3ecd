"""Validation time against demonstration time for the control-cabinet and the dual-arm
lid-box examples, measured in one run (target: validating takes less time than the
demonstration did).

Compiles the example once, then times `demo2prog validate` end to end in-process:
reading the RAPID and URScript back, building the pybullet cell, running both programs,
the keyframe images, and writing the report. No thresholds: numbers for people.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from demo2prog.cell import load_cell  # noqa: E402
from demo2prog.pipeline import CompileOptions, compile_demo, write_tree  # noqa: E402
from demo2prog.validation import validate  # noqa: E402
from demo2prog.validation.inputs import read_expectation, read_programs  # noqa: E402
from demo2prog.validation.locate import Locator  # noqa: E402


def _timed(work):
    start = time.perf_counter()
    value = work()
    return time.perf_counter() - start, value


def _measure(name: str) -> None:
    example = ROOT / "examples" / name
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "out"
        write_tree(compile_demo(str(example / "demo.mcap"), str(example / "cell.yaml"), CompileOptions(emit_ir=True)).artifacts, out)
        runs = []
        for _ in range(3):
            stages = {}
            start = time.perf_counter()
            cell = load_cell(str(example / "cell.yaml"))
            stages["read programs"], programs = _timed(lambda: read_programs(out, cell))
            stages["read demonstration"], expected = _timed(lambda: read_expectation(out, cell, None))
            stages["simulate"], report = _timed(lambda: validate(programs, cell, expected, Locator(out)))
            stages["write report"], _ = _timed(lambda: write_tree(report.files(), out / "validation"))
            runs.append((time.perf_counter() - start, stages, report))
    total, stages, report = min(runs, key=lambda r: r[0])
    motions = sum(1 for r in report.instructions if r.peak_tcp_speed is not None)
    print(f"{cell.name}: {report.demonstration_s:.1f} s of demonstration, {len(report.instructions)} instructions ({motions} motions) in {len(report.programs)} programs")
    for stage, seconds in stages.items():
        print(f"  {stage:>18}: {seconds * 1000:8.1f} ms  ({seconds / total:5.1%})")
    print(f"  {'total':>18}: {total * 1000:8.1f} ms  (best of {len(runs)})")
    estimate = f" (compiler's estimate {report.estimated_cycle_time:.1f} s)" if report.estimated_cycle_time else ""
    print(f"simulated cycle time {report.cycle_time:.1f} s{estimate}; validation {'passes' if report.ok else f'fails ({len(report.failures())} failures)'}")
    print(f"validation time / demonstration time: {total / report.demonstration_s:.4f}")


def main() -> None:
    for name in ("control_cabinet", "lid_box"):  # two robots taking turns; two arms of one MultiMove controller
        _measure(name)

if __name__ == "__main__":
    main()
