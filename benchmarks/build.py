"""Batch-build figures, measured in one run (issue 9's targets, for people to read).

- a no-op rebuild of COUNT demonstrations (target: under 1 s): `demo2prog build` in a
  fresh process, end to end, on a manifest whose every job is up to date;
- full build time for N and 2N demonstrations at -j 1, in a process that has done its
  imports (a build of one other demonstration first), and their ratio (target: 2.0,
  linear);
- the speed-up of -j 2 over -j 1 on a full build of COUNT and of 2N demonstrations, end
  to end in fresh processes (target: close to 2 on 2 free cores), beside what two CPU-bound
  processes gain over one on this machine (the most any -j 2 can give here);
- a dry run (load the manifest, plan every job; nothing compiles) of JOBS and 10 x JOBS
  jobs, in jobs per second, and the ratio of their times (target: 10, linear; issue 15:
  3,000 jobs took over 150 s, the manifest's line lookups being quadratic).

The demonstrations are synthetic (`demo2prog synth`, varying seeds of one scenario),
written under a temporary directory that is removed afterwards; the dry run's jobs are
links to one bundled example.

    python benchmarks/build.py [--count 100] [--n 16] [--scenario duplo-tower] [--keep DIR]
    python benchmarks/build.py --only dry-run [--jobs 300]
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


CPU_SECONDS: dict[str, float] = {}  # manifest name -> CPU seconds of its last build (all processes)


def build(file: Path, jobs: int = 1, *extra: str) -> float:
    """Seconds for `demo2prog build` in a fresh process (imports included)."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "demo2prog.cli", "build", "--manifest", str(file), "-j", str(jobs), "--json", *extra],
        capture_output=True, text=True, env=ENVIRONMENT,
    )
    seconds = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU_SECONDS[file.stem] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode != 0:
        raise SystemExit(f"build of {file} failed:\n{done.stderr[-2000:]}")
    return seconds


def in_process(file: Path) -> float:
    """Seconds for a build in this process (its imports already done by an earlier one)."""
    from demo2prog.build.manifest import load_manifest
    from demo2prog.build.runner import BuildOptions, run_build

    start = time.perf_counter()
    summary = run_build(load_manifest(str(file)), BuildOptions())
    if summary.exit_status:
        raise SystemExit(f"build of {file} failed: {[r.error for r in summary.results if r.error]}")
    return time.perf_counter() - start


def dry_run_seconds(folder: Path, jobs: int, cell: Path) -> float:
    """Seconds for `build --dry-run` of `jobs` jobs in this process: the manifest read and
    every job planned (demonstrations are links to one example: one digest, no compile)."""
    from demo2prog.build.manifest import load_manifest
    from demo2prog.build.runner import BuildOptions, run_build

    demos = folder / "links"
    demos.mkdir(parents=True, exist_ok=True)
    for index in range(jobs):
        link = demos / f"demo-{index}.mcap"
        if not link.is_symlink():
            link.symlink_to(ROOT / "examples" / "duplo_tower" / "demo.mcap")
    file = folder / f"dry-{jobs}.toml"
    entries = "\n".join(f'[[demo]]\nname = "job-{i}"\nfile = "links/demo-{i}.mcap"\ncell = "cell"\ntargets = ["pddl"]\n' for i in range(jobs))
    file.write_text(f'[build]\noutput = "dry/{{demo}}"\ncache = "dry-cache"\n\n[cells]\ncell = "{cell}"\n\n{entries}', encoding="utf-8")
    start = time.perf_counter()
    summary = run_build(load_manifest(str(file)), BuildOptions(dry_run=True))
    seconds = time.perf_counter() - start
    if len(summary.plans) != jobs:
        raise SystemExit(f"dry run of {file} planned {len(summary.plans)} jobs, not {jobs}")
    return seconds


def dry_run_figures(folder: Path, jobs: int, cell: Path) -> None:
    dry_run_seconds(folder, 10, cell)  # imports, the cell, the target list: once
    small = min(dry_run_seconds(folder, jobs, cell) for _ in range(3))  # other work on the machine only adds
    large = min(dry_run_seconds(folder, 10 * jobs, cell) for _ in range(3))
    print(f"dry run, in a warm process (best of 3): {jobs} jobs {small:.2f} s ({jobs / small:.0f} jobs/s), {10 * jobs} jobs {large:.2f} s "
          f"({10 * jobs / large:.0f} jobs/s); ratio {large / small:.1f} (linear: 10.0)")


SPIN = "import time; t = time.perf_counter(); sum(i * i for i in range(12_000_000)); print(time.perf_counter() - t)"


def two_process_ceiling() -> float:
    """How much faster two CPU-bound Python processes finish than one does twice, here (best of 3)."""
    def spin(copies: int) -> float:
        start = time.perf_counter()
        running = [subprocess.Popen([sys.executable, "-c", SPIN], stdout=subprocess.DEVNULL) for _ in range(copies)]
        for process in running:
            process.wait()
        return time.perf_counter() - start

    return max(2 * spin(1) / spin(2) for _ in range(3))  # other tenants only ever lower it


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=100, help="demonstrations in the no-op rebuild")
    parser.add_argument("--n", type=int, default=16, help="N for the full builds of N and 2N demonstrations")
    parser.add_argument("--scenario", default="duplo-tower", choices=sorted(CELLS))
    parser.add_argument("--keep", help="work in this directory and keep it (demonstrations are reused)")
    parser.add_argument("--jobs", type=int, default=300, help="JOBS for the dry runs of JOBS and 10 x JOBS jobs")
    parser.add_argument("--only", choices=["dry-run"], help="measure only this")
    args = parser.parse_args()
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="demo2prog-build-bench-"))
    cell = ROOT / "examples" / CELLS[args.scenario] / "cell.yaml"
    try:
        print(f"cores: {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}; scenario {args.scenario}; work in {folder}")
        dry_run_figures(folder, args.jobs, ROOT / "examples" / "duplo_tower" / "cell.yaml")
        if args.only == "dry-run":
            return
        started = time.perf_counter()
        demos = generate(args.scenario, folder / "demos", max(args.count, 2 * args.n + 1))
        print(f"generated {len(demos)} demonstrations in {time.perf_counter() - started:.1f} s")

        many = manifest(folder, "noop", demos[: args.count], cell)
        full = build(many, 2)
        noop = [build(many, 1) for _ in range(3)]
        print(f"no-op rebuild of {args.count} demonstrations: {min(noop):.2f} s (best of 3, fresh process each) "
              f"-> target < 1 s: {'met' if min(noop) < 1 else 'NOT met'}")
        serial_all = build(many, 1, "--force")
        print(f"full build of {args.count} demonstrations, fresh process: -j 1 {serial_all:.1f} s, -j 2 {full:.1f} s; "
              f"speed-up {serial_all / full:.2f}x")

        small = manifest(folder, "n", demos[: args.n], cell)
        double = manifest(folder, "2n", demos[: 2 * args.n], cell)
        parallel = manifest(folder, "2n-j2", demos[: 2 * args.n], cell)
        warm = manifest(folder, "warm-up", demos[2 * args.n: 2 * args.n + 1], cell)
        in_process(warm)  # imports and models loaded: what is left is the work per demonstration
        t_n, t_2n = in_process(small), in_process(double)
        print(f"full build, -j 1, in a warm process: {args.n} demonstrations {t_n:.1f} s, {2 * args.n} demonstrations {t_2n:.1f} s; "
              f"ratio {t_2n / t_n:.2f} (linear: 2.00)")
        serial, both = build(double, 1, "--force"), build(parallel, 2)
        ceiling = two_process_ceiling()
        print(f"full build of {2 * args.n} demonstrations, fresh process: -j 1 {serial:.1f} s, -j 2 {both:.1f} s; "
              f"speed-up {serial / both:.2f}x (target close to 2x on 2 free cores; each worker imports torch, owlready2, "
              f"pinocchio and starts a warm HermiT JVM once)")
        print(f"for comparison, two CPU-bound processes here finish {ceiling:.2f}x as fast as one does twice "
              f"(best of 3; this VM's second core varies with other tenants' load)")
        cores_serial, cores_both = CPU_SECONDS["2n"] / serial, CPU_SECONDS["2n-j2"] / both
        print(f"cores busy on average (CPU time / wall time): -j 1 {cores_serial:.2f}, -j 2 {cores_both:.2f}; "
              f"load average now {os.getloadavg()[0]:.1f} (other work on the machine takes from -j 2 first)")
    finally:
        if not args.keep:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
