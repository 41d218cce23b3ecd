"""Compile-time figures for the bundled example, measured in one run.

Prints each stage's time and the ratio of compile time to demonstration length. No
thresholds here: the numbers are for people, tests never assert on time.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from demo2prog.pipeline import CompileOptions, compile_demo  # noqa: E402


def main() -> None:
    demo = ROOT / "examples" / "control_cabinet" / "demo.mcap"
    cell = ROOT / "examples" / "control_cabinet" / "cell.yaml"
    runs = []
    for _ in range(3):
        start = time.perf_counter()
        result = compile_demo(str(demo), str(cell), CompileOptions())
        runs.append((time.perf_counter() - start, result))
    total, result = min(runs, key=lambda r: r[0])
    duration = (result.recording.end_ns - result.recording.start_ns) / 1e9
    frames = sum(len(h.t_ns) for h in result.recording.hands)
    print(f"control-cabinet: {duration:.1f} s of demonstration, {frames} hand frames, {len(result.segments.actions)} actions")
    for stage, seconds in result.stage_seconds.items():
        print(f"  {stage:>18}: {seconds * 1000:8.1f} ms  ({seconds / total:5.1%})")
    print(f"  {'total':>18}: {total * 1000:8.1f} ms  (best of {len(runs)})")
    print(f"compile time / demonstration time: {total / duration:.4f}")
    perception = result.stage_seconds["perception"]
    print(f"perception throughput: {frames / perception:,.0f} hand frames/s")


if __name__ == "__main__":
    main()
