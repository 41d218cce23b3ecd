"""Run a manifest: plan every job from the cache, build what is out of date in a pool of
worker processes (or on a Dask cluster), report a table or JSON.

A worker process builds whole jobs, one after another, so the modules it imports (torch,
owlready2, pinocchio) and the models it loads stay warm across demonstrations.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Callable, Iterable

from demo2prog import reasoner_jvm
from demo2prog.build.cache import Cache, FileDigests, Pruned, fingerprint, sha256_text
from demo2prog.build.confine import foreign_entry, written_by_a_build
from demo2prog.build.graph import JobResult, JobSpec, Plan, build_job, plan, up_to_date_result, used_entries
from demo2prog.build.manifest import Job, Manifest
from demo2prog.diagnostics import DemoError, Location

SOURCE_SUFFIXES = {".py", ".j2", ".lark", ".pt", ".json", ".yaml", ".urdf", ".md", ".xsd", ".txt"}


@dataclass
class BuildOptions:
    jobs: int = 1
    force: bool = False
    keep_going: bool = False
    dry_run: bool = False
    cache_dir: str | None = None
    scheduler: str = "local"  # "local" (processes) or "dask"
    dask_address: str | None = None  # a running scheduler; none: a LocalCluster on 127.0.0.1
    report: bool = False
    validate: bool = False  # run the emitted programs in the simulator (the validate stage)
    prune: bool = False  # afterwards, remove from the cache what no job of the manifest uses
    extra_options: dict = field(default_factory=dict)  # e.g. emit_ir for `check --manifest`


@dataclass
class BuildSummary:
    results: list[JobResult]
    seconds: float
    dry_run: bool = False
    plans: dict[str, Plan] = field(default_factory=dict)
    pruned: Pruned | None = None

    def count(self, status: str) -> int:
        return sum(1 for r in self.results if r.status == status)

    @property
    def exit_status(self) -> int:
        return max((r.exit_status for r in self.results if r.status in ("failed", "skipped")), default=0)

    def as_json(self) -> dict:
        return {
            "jobs": [asdict(r) for r in self.results],
            "built": self.count("built"),
            "up_to_date": self.count("up-to-date"),
            "failed": self.count("failed"),
            "skipped": self.count("skipped"),
            "seconds": round(self.seconds, 3),
            "dry_run": self.dry_run,
            "pruned": None if self.pruned is None else asdict(self.pruned),
        }


# ------------------------------------------------------------------------ inputs


REPORT_CODE = ("demo2prog/report.py", "demo2prog/keyframes.py", "templates/report/")
# Code that reads stage outputs but makes none of them: changing it rebuilds nothing
# (the report's own code is in the report stage's key).
NOT_STAGE_CODE = ("demo2prog/cli.py", "demo2prog/build/runner.py", "demo2prog/build/distributed.py", "demo2prog/build/manifest.py", *REPORT_CODE)


@lru_cache(maxsize=2)
def source_digest(report: bool = False) -> str:
    """The package's own code, templates, grammars and models (not the ontologies: they
    are an input of the stages that read them); with `report`, the report's code only."""
    from demo2prog.resources import grammars_dir, templates_dir

    package = Path(__file__).resolve().parent.parent
    roots = {"demo2prog": package, "templates": templates_dir(), "grammars": grammars_dir()}
    digest = hashlib.sha256()
    for name, root in roots.items():
        for path in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in SOURCE_SUFFIXES and "__pycache__" not in p.parts):
            relative = f"{name}/{path.relative_to(root).as_posix()}"
            if relative.startswith("demo2prog/_data/"):
                continue  # a wheel's copy of templates/, grammars/ and ontology/
            if relative.startswith(REPORT_CODE if report else NOT_STAGE_CODE) != report:
                continue
            digest.update(relative.encode() + b"\0")
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


class Inputs:
    """Content digests of the cells, ontologies and demonstrations of a build."""

    def __init__(self, cache: Cache, options: dict):
        self.cache = cache
        self.files = FileDigests(cache)
        self.options = options
        self._cells: dict[str, tuple] = {}
        self.used: set[Path] = set()  # the target lists the jobs read (for --prune)

    def cell(self, path: str):
        """(cell, full digest, front digest, ontologies digest) of a cell file, loaded once."""
        if path not in self._cells:
            from demo2prog.cell import load_cell
            from demo2prog.kb import BASE_ONTOLOGIES
            from demo2prog.resources import ontology_dir

            cell = load_cell(path)
            urdfs = [self.files.digest(r.urdf) for r in cell.robots]
            front = _front(cell)
            calibrations = {frame: replace(c, path="") for frame, c in cell.cameras.items()}
            camera = sha256_text(fingerprint((calibrations, cell.world_marker, cell.world_frame)))
            ontologies = [ontology_dir() / f"{n}.owl" for n in BASE_ONTOLOGIES] + list(cell.ontologies) + [Path(o) for o in self.options.get("ontologies", ())]
            self._cells[path] = (
                cell,
                sha256_text(fingerprint(_without_path(cell)), *urdfs),
                sha256_text(fingerprint(front), *urdfs),
                sha256_text(*(f"{p.name}={self.files.digest(p)}" for p in ontologies)),
                camera,
            )
        return self._cells[path]

    def spec(self, job: Job, options: dict) -> JobSpec:
        cell, full, front, ontologies, camera = self.cell(job.cell)
        targets = self._targets(job, cell, full)
        inputs = {
            "source": source_digest(),
            "source-report": source_digest(report=True),
            "demo": self.files.digest(job.demo),
            "cell": full,
            "cell-front": front,
            "cell-camera": camera,
            "ontologies": ontologies,
            "validation": self._validation(job.output) if options.get("report") and not options.get("validate") else "",
        }
        return JobSpec(job, targets, options, inputs, appearances=cell.gives_appearances())

    def _targets(self, job: Job, cell, cell_digest: str) -> tuple[str, ...]:
        """The targets of a job: the ones it asks for, checked against the cell's robots,
        or every one they take. Remembered in the cache (finding them imports every backend)."""
        import json

        key = sha256_text(source_digest(), cell_digest, json.dumps(job.targets))
        path = self.cache.root / "targets" / key[:2] / key
        self.used.add(path)
        try:
            return tuple(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError):
            pass
        from demo2prog.build.cache import write_atomic
        from demo2prog.pipeline import _targets

        targets = tuple(_targets(job.targets, cell))
        write_atomic(path, json.dumps(targets).encode("utf-8"))
        return targets

    def _validation(self, output: str) -> str:
        folder = Path(output) / "validation"
        if not folder.is_dir():
            return "none"
        files = sorted(p for p in folder.rglob("*") if p.is_file())
        return sha256_text(*(f"{p.relative_to(folder)}={self.files.digest(p)}" for p in files))

    def save(self) -> None:
        self.files.save()


def _without_path(cell):
    import dataclasses

    return dataclasses.replace(cell, path="")


def _front(cell):
    """What the stages before the KB read of a cell: not the robots' motion parameters."""
    import dataclasses

    robots = [dataclasses.replace(r, limits=None, speeds=None, home=(), signals={}, skills=[], controller="") for r in cell.robots]
    return dataclasses.replace(cell, path="", name="", place_tolerance=0.0, notes=[], robots=robots)


# ------------------------------------------------------------------------ running


def run_build(manifest: Manifest, options: BuildOptions, on_result: Callable[[JobResult], None] | None = None) -> BuildSummary:
    start = time.perf_counter()
    cache = Cache(options.cache_dir or manifest.cache)
    cache.check_writable()
    flags = {name: True for name in ("report", "validate") if getattr(options, name)}
    job_options = dict(manifest.options) | options.extra_options | flags
    inputs = Inputs(cache, job_options)
    specs, results = [], []
    for job in manifest.jobs:
        try:
            specs.append(inputs.spec(job, job_options))
        except DemoError as error:
            if not options.keep_going:
                raise
            results.append(JobResult(job.name, job.cell_name, job.output, "failed", error=str(error), exit_status=error.exit_status))
    inputs.save()
    _refuse_foreign_outputs(manifest, specs, cache)
    plans = {spec.job.output: plan(spec, cache, options.force) for spec in specs}
    if options.dry_run:
        pruned = _prune(specs, cache, inputs, dry_run=True) if options.prune else None
        return BuildSummary(results, time.perf_counter() - start, dry_run=True, plans=plans, pruned=pruned)
    todo, rewrite = [], []
    for spec in specs:
        current = plans[spec.job.output]
        if current.up_to_date:
            results.append(up_to_date_result(spec, cache, current.cached))
            if on_result:
                on_result(results[-1])
        else:
            (todo if current.to_run else rewrite).append(spec)
    # Every stage cached, only the output directory to write: not worth a worker.
    results += _sequential(rewrite, str(cache.root), options, on_result)
    if any(r.status == "failed" for r in results) and not options.keep_going:
        results += [_skipped(spec) for spec in todo]
    else:
        results += _execute(todo, str(cache.root), options, on_result)
    order = {job.output: i for i, job in enumerate(manifest.jobs)}
    results.sort(key=lambda r: order.get(r.output, len(order)))
    pruned = _prune(specs, cache, inputs) if options.prune else None
    return BuildSummary(results, time.perf_counter() - start, plans=plans, pruned=pruned)


def _refuse_foreign_outputs(manifest: Manifest, specs: list[JobSpec], cache: Cache) -> None:
    """Before anything is built: an output folder that holds what no build writes (the
    project, someone's files, a symbolic link) is not replaced; a located DemoError."""
    from demo2prog.backends import available

    targets = tuple(available())
    for spec in specs:
        output = Path(spec.job.output)
        if not output.is_dir():
            continue  # nothing to replace (a link or a file there: the manifest refused it)
        stamped = set((cache.stamp(spec.job.output) or {}).get("files", {}))
        foreign = foreign_entry(output, written_by_a_build(targets, stamped))
        if foreign is not None:
            where = Location(line=spec.job.line) if spec.job.line else None
            raise DemoError(manifest.path, f"job '{spec.job.name}': its output {spec.job.output} holds {foreign}, which no build writes: not replacing it", where)


def _prune(specs: list[JobSpec], cache: Cache, inputs: Inputs, dry_run: bool = False) -> Pruned:
    """Everything in the cache that a build of these jobs would not read now goes."""
    used = set(inputs.used)
    for spec in specs:
        used |= used_entries(spec, cache)
    return cache.prune(used, dry_run=dry_run)


def _execute(specs: list[JobSpec], cache_root: str, options: BuildOptions, on_result: Callable | None) -> list[JobResult]:
    if not specs:
        return []
    if options.scheduler == "dask":
        from demo2prog.build.distributed import run_on_dask

        return run_on_dask(specs, cache_root, options, on_result)
    if options.jobs <= 1:
        return _sequential(specs, cache_root, options, on_result)
    return _pool(specs, cache_root, options, on_result)


def _sequential(specs: list[JobSpec], cache_root: str, options: BuildOptions, on_result: Callable | None) -> list[JobResult]:
    with reasoner_jvm.keep_warm():
        return _one_after_another(specs, cache_root, options, on_result)


def _one_after_another(specs: list[JobSpec], cache_root: str, options: BuildOptions, on_result: Callable | None) -> list[JobResult]:
    results = []
    for index, spec in enumerate(specs):
        result = build_job(spec, cache_root, options.force)
        results.append(result)
        if on_result:
            on_result(result)
        if result.status == "failed" and not options.keep_going:
            results += [_skipped(s) for s in specs[index + 1:]]
            break
    return results


def _worker_init() -> None:
    """One compute thread per worker: the workers are the parallelism; and a warm HermiT JVM."""
    reasoner_jvm.enable_for_process()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


def _pool(specs: list[JobSpec], cache_root: str, options: BuildOptions, on_result: Callable | None) -> list[JobResult]:
    import multiprocessing

    context = multiprocessing.get_context("spawn")  # no inherited locks or JVM state
    results: list[JobResult] = []
    with ProcessPoolExecutor(max_workers=options.jobs, mp_context=context, initializer=_worker_init) as pool:
        pending: dict[Future, JobSpec] = {pool.submit(build_job, spec, cache_root, options.force): spec for spec in specs}
        stopping = False
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                spec = pending.pop(future)
                result = _skipped(spec) if future.cancelled() else future.result()
                results.append(result)
                if on_result:
                    on_result(result)
                if result.status == "failed" and not options.keep_going and not stopping:
                    stopping = True
                    for other in pending:
                        other.cancel()
    return results


def _skipped(spec: JobSpec) -> JobResult:
    job = spec.job
    return JobResult(job.name, job.cell_name, job.output, "skipped", error="not built: an earlier job failed (use --keep-going)", exit_status=0)


def plan_lines(summary: BuildSummary, specs_order: Iterable[str]) -> list[str]:
    lines = []
    for output in specs_order:
        current = summary.plans.get(output)
        if current is None:
            continue
        if current.up_to_date:
            lines.append(f"{output}: up to date")
        else:
            lines.append(f"{output}: would run {', '.join(current.to_run)}" + (f" (cached: {', '.join(current.cached)})" if current.cached else ""))
    return lines


def table(summary: BuildSummary) -> str:
    """The summary table printed after a build."""
    rows = [("job", "cell", "status", "stages run", "cached", "warnings", "seconds")]
    for r in summary.results:
        rows.append((r.name, r.cell, r.status, str(len(r.built)), str(len(r.cached)), str(len(r.warnings)), f"{r.seconds:.2f}"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) if i < 3 else cell.rjust(w) for i, (cell, w) in enumerate(zip(row, widths))) for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    counts = f"{summary.count('built')} built, {summary.count('up-to-date')} up to date, {summary.count('failed')} failed"
    if summary.count("skipped"):
        counts += f", {summary.count('skipped')} skipped"
    lines.append(f"{counts} in {summary.seconds:.2f} s")
    if summary.pruned is not None:
        lines.append(prune_line(summary.pruned, summary.dry_run))
    return "\n".join(lines)


def prune_line(pruned: Pruned, dry_run: bool = False) -> str:
    removed = "would remove" if dry_run else "removed"
    return (f"cache: {removed} {pruned.removed_files} files ({pruned.removed_bytes / 1e6:.1f} MB) no job of the manifest uses; "
            f"kept {pruned.kept_files} ({pruned.kept_bytes / 1e6:.1f} MB)")


def progress(total: int, enabled: bool):
    """A progress bar on stderr (a tty only), fed with each finished job."""
    import click

    if not enabled or not sys.stderr.isatty() or total == 0:
        return None
    return click.progressbar(length=total, label="building", file=sys.stderr, show_pos=True)
