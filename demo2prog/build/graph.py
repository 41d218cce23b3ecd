"""The stage graph of one job (a demonstration in a cell) and each stage's cache key.

    hands ──────────────┬────────────────┐
    recording ─▶ taxonomy ─▶ (appearance) ─▶ perception ─▶ segmentation ─▶ kb ─▶ lowering ─▶ backend:<target>…
                                                                                          └─▶ ir ─▶ validate ─▶ report

(`appearance`: only in a job whose cell gives an object or class an appearance.)

`recording` (the decoded MCAP) is not stored: it is cheap to decode again and large
with images. Every other stage's output is stored in the cache under its key, a sha256
of the stage's name, the demo2prog version, a digest of the package's own code, the
digests of the outputs it reads, the options it reads and the content of the inputs it
reads: the demonstration, the cell (all of it, or only the part the stage reads), the
ontologies (docs/build.md lists them per stage).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tempfile
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from demo2prog import __version__
from demo2prog.build.cache import Cache, sha256_text
from demo2prog.build.confine import foreign_entry, is_inside, written_by_this_job
from demo2prog.build.manifest import Job
from demo2prog.diagnostics import DemoError

# Stage -> the stages whose output it reads. The recording (not stored: its key stands for
# its content, recording_digest) is the decoded file; the hands stage's hands go into it,
# so a stage that reads the recording's hands reads "hands" too (the taxonomy reads only
# its objects: a hand-stage option such as `fov` does not rerun it).
DEPENDS: dict[str, tuple[str, ...]] = {
    "hands": (),
    "taxonomy": ("recording",),
    "appearance": ("recording", "hands", "taxonomy"),
    "perception": ("recording", "hands", "taxonomy", "appearance"),
    "segmentation": ("perception", "taxonomy"),
    "kb": ("perception", "segmentation", "taxonomy"),
    "lowering": ("perception", "segmentation", "kb", "taxonomy"),
    "backend": ("kb", "lowering"),
    "ir": ("recording", "hands", "perception", "segmentation", "kb", "lowering"),
    "validate": ("perception", "segmentation", "kb", "backend", "ir"),
    "report": ("hands", "perception", "segmentation", "kb", "lowering", "backend", "validate"),
}
# Stage -> the inputs it reads ("cell-front": the cell without the robots' limits,
# speeds, home, signals and skills, nor its name and place tolerance; "cell-camera": its
# cameras, world marker and world frame: all of a cell the estimated hands depend on).
INPUTS: dict[str, tuple[str, ...]] = {
    "hands": ("demo", "cell-camera"),
    "recording": ("demo", "cell-front"),
    "taxonomy": ("cell-front", "ontologies"),
    "appearance": ("cell-front",),  # the appearances as loaded: a crop's pixels, not its file's name
    "perception": ("cell-front",),
    "segmentation": ("cell-front",),
    "kb": ("cell", "ontologies"),
    "lowering": ("cell",),
    "backend": ("cell",),
    "ir": (),
    "validate": ("cell",),
    "report": ("cell", "validation", "source-report"),
}
# Stage -> the options it reads. `image_fps` subsamples the colour images as they are
# decoded: the estimator's frames, and the images perception finds markers in.
OPTIONS: dict[str, tuple[str, ...]] = {
    "hands": ("topics", "image_fps", "fov", "hand_length"),
    "recording": ("topics", "image_fps"),
    "taxonomy": (),
    "appearance": ("fov",),  # the camera's, when the hands stage did not run
    "perception": ("confidence", "grasp_classifier", "assume_order"),
    "segmentation": ("velocity_threshold", "learned_segmentation"),
    "kb": ("reasoner", "passes", "pass_options"),
    "lowering": ("passes", "pass_options"),
    "backend": ("crcl_xml", "unsupported"),
    "ir": (),
    "validate": (),
    "report": (),
}
PRODUCES_FILES = ("backend", "ir", "validate", "report")
VALIDATED_TARGETS = ("rapid", "urscript")  # what the simulator runs (docs/validation.md)


@dataclass(frozen=True)
class JobSpec:
    """A job with everything its keys need: sent to a worker process as it is."""

    job: Job
    targets: tuple[str, ...]
    options: dict[str, Any]
    inputs: dict[str, str]  # input name -> content digest
    appearances: bool = False  # the cell gives an object or class an appearance: the job searches the images for them

    def stages(self) -> list[str]:
        stages = ["hands", "taxonomy", *(["appearance"] if self.appearances else []), "perception", "segmentation", "kb", "lowering"]
        stages += [f"backend:{t}" for t in self.targets]
        if self.options.get("emit_ir"):
            stages.append("ir")
        if self.options.get("validate") and set(self.targets) & set(VALIDATED_TARGETS):
            stages.append("validate")
        if self.options.get("report"):
            stages.append("report")
        return stages


def kind(stage: str) -> str:
    return stage.split(":", 1)[0]


def upstream(spec: JobSpec, stage: str) -> tuple[str, ...]:
    """The stages of the job whose output `stage` reads (every backend for "backend")."""
    return _upstream(tuple(spec.stages()), stage)


@lru_cache(maxsize=1024)
def _upstream(stages: tuple[str, ...], stage: str) -> tuple[str, ...]:
    return tuple(s for d in DEPENDS.get(kind(stage), ()) for s in ("recording", *stages) if kind(s) == d)


def stage_key(spec: JobSpec, stage: str, digests: dict[str, str]) -> str:
    """The cache key of a stage, from the digests of the outputs it reads."""
    name = kind(stage)
    parts = [stage, __version__, spec.inputs["source"]]
    parts += [f"{d}={digests[d]}" for d in upstream(spec, stage)]
    parts += [f"{i}={spec.inputs[i]}" for i in INPUTS[name]]
    parts += [f"{o}={json.dumps(spec.options.get(o), sort_keys=True)}" for o in OPTIONS[name]]
    if name in ("recording", "backend"):
        parts.append(f"name={Path(spec.job.demo).name}")  # artifacts and IR name the recording
    return sha256_text(*parts)


def recording_digest(spec: JobSpec) -> str:
    """The recording is not stored; its key stands for its content."""
    return stage_key(spec, "recording", {})


def outputs_key(spec: JobSpec, cache: Cache, digests: dict[str, str]) -> str:
    """What the output directory is made of."""
    produced = [f"{s}={digests[s]}" for s in spec.stages() if kind(s) in PRODUCES_FILES]
    return sha256_text(cache.relative(spec.job.output), *produced)


# ------------------------------------------------------------------------ planning


@dataclass
class Plan:
    """What a build of the job would do, from the cache alone (nothing is loaded)."""

    cached: list[str] = field(default_factory=list)
    to_run: list[str] = field(default_factory=list)  # the first of these runs; later ones may be cut off
    up_to_date: bool = False


def plan(spec: JobSpec, cache: Cache, force: bool = False) -> Plan:
    result = Plan()
    if force:
        result.to_run = spec.stages()
        return result
    keys, digests = cached_outputs(spec, cache)
    for stage in spec.stages():
        (result.cached if stage in keys else result.to_run).append(stage)
    if not result.to_run:
        result.up_to_date = output_current(spec, cache, outputs_key(spec, cache, digests))
    return result


def cached_outputs(spec: JobSpec, cache: Cache) -> tuple[dict[str, str], dict[str, str]]:
    """(stage -> key, stage -> output digest) of the stages the cache holds for the job's
    inputs as they are now; a stage after one it does not hold cannot be held."""
    keys: dict[str, str] = {}
    digests = {"recording": recording_digest(spec)}
    for stage in spec.stages():
        if any(d not in digests for d in upstream(spec, stage)):
            continue
        key = stage_key(spec, stage, digests)
        digest = cache.lookup(key)
        if digest is not None:
            keys[stage], digests[stage] = key, digest
    return keys, digests


def used_entries(spec: JobSpec, cache: Cache) -> set[Path]:
    """The cache files a build of the job reads now: its stages' keys and outputs, its stamp."""
    keys, digests = cached_outputs(spec, cache)
    used = {cache.stamp_path(spec.job.output)}
    for stage, key in keys.items():
        used |= {cache.key_path(key), cache.object_path(digests[stage])}
    return used


def output_current(spec: JobSpec, cache: Cache, key: str) -> bool:
    """The output directory holds what the stamp says, written from these outputs."""
    stamp = cache.stamp(spec.job.output)
    if stamp is None or stamp.get("key") != key:
        return False
    root = Path(spec.job.output)
    for relative, digest in stamp.get("files", {}).items():
        try:
            data = (root / relative).read_bytes()
        except OSError:
            return False
        if hashlib.sha256(data).hexdigest() != digest:
            return False
    return True


# ------------------------------------------------------------------------ running


@dataclass
class JobResult:
    name: str
    cell: str
    output: str
    status: str  # "built", "up-to-date", "failed" or "skipped" (not started: an earlier job failed)
    built: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)
    seconds: float = 0.0
    stage_seconds: dict[str, float] = field(default_factory=dict)
    files: int = 0
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    error: str | None = None
    exit_status: int = 0


@lru_cache(maxsize=8)
def _cell(path: str, digest: str):
    from demo2prog.cell import load_cell

    return load_cell(path)


def compile_options(options: dict[str, Any], targets: tuple[str, ...]):
    """CompileOptions from a manifest's [options]."""
    from demo2prog.frontend import TopicMap
    from demo2prog.perception import PerceptionOptions
    from demo2prog.perception.hands.stage import HandStageOptions
    from demo2prog.pipeline import CompileOptions
    from demo2prog.segmentation import SegmentationOptions

    topics = [f"{channel}={topic}" for channel, topic in options.get("topics", {}).items()]
    return CompileOptions(
        targets=targets,
        crcl_xml=options.get("crcl_xml", False),
        unsupported=options.get("unsupported", "error"),
        reasoner=options.get("reasoner", "hermit"),
        topics=TopicMap.from_options(tuple(topics)),
        image_fps=options.get("image_fps"),
        hands=HandStageOptions(fov=options.get("fov"), hand_length=options.get("hand_length")),
        ontologies=tuple(options.get("ontologies", ())),
        perception=PerceptionOptions(grasp_classifier=options.get("grasp_classifier", "lstm"), confidence_threshold=float(options.get("confidence", 0.5))),
        assume_order=options.get("assume_order", False),
        segmentation=SegmentationOptions(velocity_threshold=float(options.get("velocity_threshold", 0.3))),
        learned_segmentation=options.get("learned_segmentation", True),
        passes=tuple(options["passes"]) if "passes" in options else None,
        pass_options={name: {k: str(v) for k, v in values.items()} for name, values in options.get("pass_options", {}).items()},
    )


class JobGraph:
    """Runs the stages of one job that the cache does not hold, in order."""

    def __init__(self, spec: JobSpec, cache: Cache, force: bool = False):
        self.spec, self.cache, self.force = spec, cache, force
        self.job = spec.job
        self.cell = _cell(self.job.cell, spec.inputs["cell"])
        self.options = compile_options(spec.options, spec.targets)
        self.digests: dict[str, str] = {"recording": recording_digest(spec)}
        self.values: dict[str, Any] = {}
        self._read_recording = None
        self.result = JobResult(self.job.name, self.job.cell_name, self.job.output, "built")

    def run(self) -> JobResult:
        start = time.perf_counter()
        for stage in self.spec.stages():
            key = stage_key(self.spec, stage, self.digests)
            digest = None if self.force else self.cache.lookup(key)
            if digest is None:
                began = time.perf_counter()
                value = self._compute(stage)
                self.result.stage_seconds[stage] = time.perf_counter() - began
                digest = self.cache.store(key, value)
                self.values[stage] = value
                self.result.built.append(stage)
            else:
                self.result.cached.append(stage)
            self.digests[stage] = digest
        self._write()
        self.result.seconds = time.perf_counter() - start
        return self.result

    def value(self, stage: str) -> Any:
        if stage not in self.values:
            self.values[stage] = self._recording() if stage == "recording" else self.cache.load(self.digests[stage])
        return self.values[stage]

    def _recording(self):
        from demo2prog.perception.hands.stage import with_estimated_hands

        return with_estimated_hands(self._read(), self.value("hands"))

    def _read(self):
        """The recording as the frontend reads it, read once for the hands and the recording."""
        from demo2prog.pipeline import read_stage

        if self._read_recording is None:
            self._read_recording = read_stage(self.job.demo, self.cell, self.options)
        return self._read_recording

    def _kb(self):
        from demo2prog.pipeline import _knowledge_base

        return _knowledge_base(self.job.demo, self.cell, self.options)

    def _passes(self):
        from demo2prog.passes import Pipeline

        return Pipeline.build(self.options.passes, self.options.pass_options)

    def _compute(self, stage: str) -> Any:
        from demo2prog import pipeline

        demo, cell, options = self.job.demo, self.cell, self.options
        name = kind(stage)
        if name == "hands":  # None when the recording has its hands (or no images)
            return pipeline.hands_stage(demo, self._read(), cell, options)
        if name == "taxonomy":
            kb = self._kb()
            try:
                return pipeline.taxonomy_stage(demo, self.value("recording"), cell, kb)
            finally:
                kb.close()
        if name == "appearance":  # None when there is nothing to look for in the images
            return pipeline.appearance_stage(demo, self.value("recording"), cell, self.value("taxonomy"), self.value("hands"), options)
        if name == "perception":
            sighted = self.value("appearance") if self.spec.appearances else None
            return pipeline.perception_stage(demo, self.value("recording"), cell, self.value("taxonomy"), options, sighted=sighted)
        if name == "segmentation":
            return pipeline.segmentation_stage(demo, self.value("perception"), cell, self.value("taxonomy"), options)
        if name == "kb":
            kb = self._kb()
            try:
                taxonomy = self.value("taxonomy")
                return pipeline.kb_stage(demo, self.value("perception"), self.value("segmentation"), cell, kb, taxonomy, self._passes(), options)
            finally:
                kb.close()
        if name == "lowering":
            return pipeline.lowering_stage(demo, self.value("perception"), self.value("segmentation"), self.value("kb"), cell, self.value("taxonomy"), self._passes())
        if name == "backend":
            return pipeline.backend_stage(stage.split(":", 1)[1], demo, cell, self.value("kb"), self.value("lowering"), options)
        if name == "ir":
            return self._ir_files()
        if name == "validate":
            return self._validation()
        if name == "report":
            return {"report.html": self._report()}
        raise ValueError(stage)

    def _full_recording(self):
        """The recording as compile_demo has it at the end: objects from markers too."""
        recording = self.value("recording")
        later = self.value("perception").recording
        return dataclasses.replace(recording, objects=later.objects, notes=later.notes)

    def _ir_files(self) -> dict[str, str]:
        from demo2prog import ir

        classified, lowered = self.value("kb"), self.value("lowering")
        stages = {
            "recording": self._full_recording(),
            "features": self.value("perception").features,
            "segments": self.value("segmentation"),
            "actions": classified.actions,
            "tasks": classified.tasks,
            "program": lowered.programs,
        }
        return {f"ir/{name}.json": ir.dumps(value) for name, value in stages.items()}

    def _files(self, *kinds: str) -> dict[str, str | bytes]:
        files: dict[str, str | bytes] = {}
        for stage in self.spec.stages():
            if kind(stage) in kinds:
                files.update(self.value(stage).files if kind(stage) == "backend" else self.value(stage))
        return files

    def _backends(self) -> list:
        return [self.value(stage) for stage in self.spec.stages() if kind(stage) == "backend"]

    def _validation(self) -> dict[str, bytes]:
        """OUT/validation/ as `compile --validate` writes it: the emitted files, written to
        a scratch directory, read back and run in the simulator."""
        from demo2prog.pipeline import write_tree
        from demo2prog.validation import expectation, validate
        from demo2prog.validation.inputs import read_programs
        from demo2prog.validation.locate import Locator

        with tempfile.TemporaryDirectory(prefix="demo2prog-validate-") as scratch:
            out = Path(scratch) / "out"
            write_tree(self._files("backend", "ir"), out)
            expected = expectation(self.value("perception").recording, self.value("kb").tasks, self.cell, self.value("segmentation").taught)
            report = validate(read_programs(out, self.cell), self.cell, expected, Locator(out))
        return {f"validation/{name}": data for name, data in report.files().items()}

    def _report(self) -> str:
        from demo2prog.keyframes import key_instants
        from demo2prog.report import ReportData, render, searched_keyframes

        artifacts = self._files("backend")
        perceived, segments, classified, lowered = self.value("perception"), self.value("segmentation"), self.value("kb"), self.value("lowering")
        data = ReportData.from_stages(self.job.demo, self.cell, perceived, segments, classified, lowered, artifacts, self.warnings()[0], self.unwritten())
        if (hands := self.value("hands")) is not None:
            data.keyframes = searched_keyframes(perceived.recording.cameras[0], key_instants(segments, classified.actions), hands.frames)
        validated = self._files("validate")
        if not validated:
            written = self._files("backend", "ir")
            return render(data, Path(self.job.output) / "validation" if _kept(written, self.job.output) else None)
        with tempfile.TemporaryDirectory(prefix="demo2prog-report-") as scratch:
            for relative, content in validated.items():
                (Path(scratch) / Path(relative).name).write_bytes(content)
            return render(data, Path(scratch))

    def unwritten(self) -> dict[str, str]:
        """Target -> why it wrote nothing (PDDL without a task-level model)."""
        backends = {stage.split(":", 1)[1]: self.value(stage) for stage in self.spec.stages() if kind(stage) == "backend"}
        return {target: emitted.unwritten for target, emitted in backends.items() if emitted.unwritten}

    def warnings(self) -> tuple[list[str], list[str]]:
        from demo2prog.pipeline import compile_warnings

        perceived = self.value("perception")
        warnings = compile_warnings(perceived, self.value("segmentation"), self.value("kb"), self.value("lowering"), self._backends())
        return warnings, perceived.recording.notes

    def _write(self) -> None:
        from demo2prog.pipeline import write_tree

        files = self._files(*PRODUCES_FILES)
        key = outputs_key(self.spec, self.cache, self.digests)
        self.result.warnings, self.result.notes = self.warnings()
        if not output_current(self.spec, self.cache, key):
            refuse_to_replace(self.job, set(files) | set((self.cache.stamp(self.job.output) or {}).get("files", {})))
            write_tree(files, self.job.output, keep=_kept(files, self.job.output))
        self.result.files = len(files)
        stamp = {"key": key, "files": {path: content_digest(data) for path, data in sorted(files.items())}}
        stamp |= {"warnings": self.result.warnings, "notes": self.result.notes}
        failed = validation_failure(files)
        if failed:
            stamp["validation_failed"] = failed
            _fail_validation(self.result, failed)
        self.cache.write_stamp(self.job.output, stamp)


def refuse_to_replace(job: Job, written: set[str]) -> None:
    """A DemoError unless the job's output may be replaced: a real folder inside the
    build's root holding only what the job writes or wrote (confine.py)."""
    output = Path(job.output)
    if output.is_symlink():
        raise DemoError(job.output, "not writing the output: it became a symbolic link")
    if job.root is not None and not is_inside(output, Path(job.root)):
        raise DemoError(job.output, f"not writing the output: it now resolves outside {job.root}")
    foreign = foreign_entry(output, written_by_this_job(written))
    if foreign is not None:
        raise DemoError(str(output / foreign), "not replacing the output folder: the build did not write this (move it away, or choose another output)")


def content_digest(data: str | bytes) -> str:
    """What an output file's stamp holds: the sha256 of its bytes."""
    return hashlib.sha256(data.encode("utf-8") if isinstance(data, str) else data).hexdigest()


def validation_failure(files: dict[str, str | bytes]) -> str | None:
    """The first failure of a validate stage's report, or None if it passed or did not run."""
    report = files.get("validation/report.json")
    if report is None:
        return None
    verdict = json.loads(report)
    if verdict["ok"]:
        return None
    failures = verdict["failures"]
    first = f": {failures[0]['where']}: {failures[0]['check']}: {failures[0]['message']}" if failures else ""
    return f"validation failed ({len(failures)} failure(s)){first}"


def _fail_validation(result: JobResult, message: str) -> None:
    """A program that does not validate fails its job as a check does (exit 1); its files are written."""
    result.status, result.error, result.exit_status = "failed", message, 1


def _kept(files: dict[str, str], output: str) -> tuple[str, ...]:
    """OUT/validation/ (written by `demo2prog validate`) stays if the programs it validated
    are the ones written now, and the build did not validate them itself."""
    root = Path(output)
    if not (root / "validation").is_dir() or any(p.startswith("validation/") for p in files):
        return ()
    for relative, text in files.items():
        if relative == "report.html":
            continue
        try:
            if (root / relative).read_text(encoding="utf-8") != text:
                return ()
        except (OSError, UnicodeDecodeError):
            return ()
    return ("validation",)


def build_job(spec: JobSpec, cache_root: str, force: bool = False) -> JobResult:
    """Build one job (in whatever process runs it); a user error fails the job, not the build."""
    start = time.perf_counter()
    try:
        return JobGraph(spec, Cache(cache_root), force).run()
    except DemoError as error:
        return _failed(spec, str(error), error.exit_status, start)
    except OSError as error:  # the file system refused: a full disk, permissions
        from demo2prog.pipeline import os_problem

        return _failed(spec, os_problem(error), 2, start)
    except Exception as error:  # a bug: the other jobs still get built
        return _failed(spec, f"internal error: {type(error).__name__}: {error}", 1, start)


def _failed(spec: JobSpec, message: str, status: int, start: float) -> JobResult:
    job = spec.job
    return JobResult(job.name, job.cell_name, job.output, "failed", seconds=time.perf_counter() - start, error=message, exit_status=status)


def up_to_date_result(spec: JobSpec, cache: Cache, stages: list[str]) -> JobResult:
    job = spec.job
    stamp = cache.stamp(job.output) or {}
    result = JobResult(
        job.name, job.cell_name, job.output, "up-to-date", cached=stages, files=len(stamp.get("files", {})),
        warnings=stamp.get("warnings", []), notes=stamp.get("notes", []),
    )
    if stamp.get("validation_failed"):
        _fail_validation(result, stamp["validation_failed"])
    return result
