"""Batch-build figures, measured in one run (issue 9's targets, for people to read).

- a no-op rebuild of COUNT demonstrations (target: under 1 s): `demo2prog build` in a
  fresh process, end to end, on a manifest whose every job is up to date;
- the speed-up of -j 2 over -j 1 on a full build of 2N demonstrations (target: close
  to 2 on 2 free cores);
- full build time for N and 2N demonstrations at -j 1 and their ratio (target: 2.0,
  linear).

The demonstrations are synthetic (`demo2prog synth`, varying seeds of one scenario),
written under a temporary directory that is removed afterwards.

    python benchmarks/build.py [--count 100] [--n 4] [--scenario duplo-tower] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

# As a user runs it: bytecode caching on (this machine's shell may switch it off).
ENVIRONMENT = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"} | {"PYTHONPATH": str(ROOT)}
CELLS = {"duplo-tower": "duplo_tower", "control-cabinet": "control_cabinet", "kitchen": "kitchen", "switch-panel": "switch_panel"}


def generate(scenario: str, folder: Path, count: int, first_seed: int = 100) -> list[Path]:
    from demo2prog.synth import SCENARIOS, generate as generate_hands, write_demonstration
    from demo2prog.synth.kinesthetic import KINESTHETIC_SCENARIOS, generate_kinesthetic, write_kinesthetic

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for seed in range(first_seed, first_seed + count):
        path = folder / f"{scenario}-{seed}.mcap"
        if not path.exists():
            if scenario in KINESTHETIC_SCENARIOS:
                write_kinesthetic(generate_kinesthetic(KINESTHETIC_SCENARIOS[scenario](), seed), path)
            else:
                write_demonstration(generate_hands(SCENARIOS[scenario](), seed), path)
        paths.append(path)
    return paths


def manifest(folder: Path, name: str, demos: list[Path], cell: Path) -> Path:
    file = folder / f"{name}.toml"
    entries = "\n".join(f'[[demo]]\nfile = "{d}"\ncell = "{cell}"\n' for d in demos)
    file.write_text(f'[build]\noutput = "{folder / name}/{{demo}}"\ncache = "{folder / (name + "-cache")}"\n\n{entries}', encoding="utf-8")
    return file


def build(file: Path, jobs: int = 1, *extra: str) -> float:
    """Seconds for `demo2prog build` in a fresh process (imports included)."""
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "demo2prog.cli", "build", "--manifest", str(file), "-j", str(jobs), "--json", *extra],
        capture_output=True, text=True, env=ENVIRONMENT,
    )
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"build of {file} failed:\n{done.stderr[-2000:]}")
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=100, help="demonstrations in the no-op rebuild")
    parser.add_argument("--n", type=int, default=4, help="N for the full builds of N and 2N demonstrations")
    parser.add_argument("--scenario", default="duplo-tower", choices=sorted(CELLS))
    parser.add_argument("--keep", help="work in this directory and keep it (demonstrations are reused)")
    args = parser.parse_args()
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="demo2prog-build-bench-"))
    cell = ROOT / "examples" / CELLS[args.scenario] / "cell.yaml"
    try:
        print(f"cores: {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}; scenario {args.scenario}; work in {folder}")
        started = time.perf_counter()
        demos = generate(args.scenario, folder / "demos", max(args.count, 2 * args.n))
        print(f"generated {len(demos)} demonstrations in {time.perf_counter() - started:.1f} s")

        many = manifest(folder, "noop", demos[: args.count], cell)
        full = build(many, 2)
        noop = [build(many, 1) for _ in range(3)]
        print(f"no-op rebuild of {args.count} demonstrations: {min(noop):.2f} s (best of 3, fresh process each; "
              f"the first full build at -j 2 took {full:.1f} s) -> target < 1 s: {'met' if min(noop) < 1 else 'NOT met'}")

        small = manifest(folder, "n", demos[: args.n], cell)
        double = manifest(folder, "2n", demos[: 2 * args.n], cell)
        parallel = manifest(folder, "2n-j2", demos[: 2 * args.n], cell)
        t_n = build(small, 1)
        t_2n = build(double, 1)
        t_2n_j2 = build(parallel, 2)
        print(f"load average now {os.getloadavg()[0]:.1f} (other work on the machine slows -j 2 most)")
        print(f"full build, -j 1: {args.n} demonstrations {t_n:.1f} s, {2 * args.n} demonstrations {t_2n:.1f} s; "
              f"ratio {t_2n / t_n:.2f} (linear: 2.00; the fixed start-up cost pulls it below)")
        print(f"full build of {2 * args.n} demonstrations: -j 1 {t_2n:.1f} s, -j 2 {t_2n_j2:.1f} s; speed-up {t_2n / t_2n_j2:.2f}x "
              f"(target close to 2x on 2 free cores)")
    finally:
        if not args.keep:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
