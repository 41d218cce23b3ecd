"""The compiler driver: stage after stage, IR in and out, artifacts written atomically."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from demo2prog import backends, ir
from demo2prog.cell import Cell, load_cell
from demo2prog.diagnostics import CheckFailed, DemoError, Location, current_umask
from demo2prog.calibration import load_camera_calibration
from demo2prog.frontend import ImageOptions, TopicMap, missing_objects, read_recording, unnamed_frames_hint
from demo2prog.ir.actions import ClassifiedActions
from demo2prog.ir.features import Features
from demo2prog.ir.geometry import Pose
from demo2prog.ir.program import Programs
from demo2prog.ir.recording import ObjectTrack, Recording
from demo2prog.ir.segments import Segments
from demo2prog.ir.tasks import Tasks
from demo2prog.kb import NS, Inconsistent, KnowledgeBase, OntologySource, UnknownName, classify_actions
from demo2prog.lowering.allocation import allocate
from demo2prog.lowering.motions import expand, expand_taught
from demo2prog.lowering.tasks import Unreproducible, construct_tasks
from demo2prog.passes import PassContext, Pipeline
from demo2prog.perception import PerceptionOptions, perceive
from demo2prog.perception.hands.stage import EstimatedHands, HandStageOptions, needs_estimation, with_estimated_hands
from demo2prog.perception.markers import locate_marked_objects
from demo2prog.perception.appearance import ObjectSightings
from demo2prog.perception.objects_from_hand import INFERRED_FROM_HAND, DeclaredPart, FoundObjects, HandInferenceOptions, declared_parts, objects_from_hand
from demo2prog.segmentation import ObjectGeometry, SegmentationOptions, TableTop, segment
from demo2prog.segmentation.observed import observed

TARGETS = ("rapid", "urscript", "pddl", "crcl")
IR_FILES = ("recording", "features", "segments", "actions", "tasks", "program")


@dataclass
class CompileOptions:
    targets: tuple[str, ...] | None = None  # None: every target the cell's robots can take
    emit_ir: bool = False
    crcl_xml: bool = False
    unsupported: str = "error"  # an instruction a backend cannot write: "error" or "warn" (backends/base.py)
    reasoner: str = "hermit"
    topics: TopicMap = field(default_factory=TopicMap)
    image_fps: float | None = None  # read at most this many images a second (None: all)
    camera: str | None = None  # for a video file: the calibration (camera.yaml) of its images
    hands: HandStageOptions = field(default_factory=HandStageOptions)  # hands estimated from the images (--fov, --hand-length)
    ontologies: tuple[str, ...] = ()
    perception: PerceptionOptions = field(default_factory=PerceptionOptions)
    assume_order: bool = False  # a grasp several declared parts could be takes the first the cell declares (--assume-order)
    segmentation: SegmentationOptions = field(default_factory=SegmentationOptions)
    learned_segmentation: bool = True  # the shipped action segmenter on top of the FSM
    require_actions: bool = True  # recognising no action fails the compile (exit 1); eval and report show what was seen
    kb_store: str | None = None  # an owlready2 SQLite quadstore shared by compiles
    emit_kb: bool = False  # keep the materialised KB as Turtle (CompileResult.kb_turtle)
    passes: tuple[str, ...] | None = None  # None: the default pipeline (docs/passes.md)
    pass_options: dict[str, dict[str, str]] = field(default_factory=dict)
    print_after: tuple[str, ...] = ()  # pass names, or "all"
    printer: Callable[[str, object], None] | None = None  # gets (pass name, IR) for print_after


@dataclass
class CompileResult:
    recording: Recording
    features: Features
    segments: Segments
    actions: ClassifiedActions
    tasks: Tasks
    programs: Programs
    artifacts: dict[str, str]  # relative path -> text
    warnings: list[str]
    notes: list[str]  # informational, e.g. channels the frontend ignored
    stage_seconds: dict[str, float]
    kb_turtle: str | None = None
    written: list[str] = field(default_factory=list)  # the targets that wrote files
    unwritten: dict[str, str] = field(default_factory=dict)  # target -> why it wrote nothing (pddl without a task-level model)
    hand_frames: list | None = None  # perception/hands HandFrame per searched image; None: no image was searched for hands

    def ir_files(self) -> dict[str, str]:
        stages = {
            "recording": self.recording,
            "features": self.features,
            "segments": self.segments,
            "actions": self.actions,
            "tasks": self.tasks,
            "program": self.programs,
        }
        return {f"ir/{name}.json": ir.dumps(value) for name, value in stages.items()}


class _Timer:
    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def run(self, name: str, work: Callable):
        start = time.perf_counter()
        result = work()
        self.seconds[name] = time.perf_counter() - start
        return result


def compile_demo(demo: str, cell_path: str, options: CompileOptions | None = None) -> CompileResult:
    options = options or CompileOptions()
    timer = _Timer()
    cell = timer.run("cell", lambda: load_cell(cell_path))
    targets = _targets(options.targets, cell)
    passes = Pipeline.build(options.passes, options.pass_options, print_after=set(options.print_after), printer=options.printer)
    kb = timer.run("ontologies", lambda: _knowledge_base(demo, cell, options))
    try:
        recording = timer.run("frontend", lambda: read_stage(demo, cell, options))
        estimated = timer.run("hands", lambda: hands_stage(demo, recording, cell, options))
        with _unnamed_frames_told(with_estimated_hands(recording, estimated)):
            result = _compile(demo, cell, recording, estimated, targets, kb, passes, options, timer)
        if estimated:
            result.warnings[:0] = estimated.warnings
            result.hand_frames = estimated.frames
        return result
    finally:
        kb.close()


@contextlib.contextmanager
def _unnamed_frames_told(recording: Recording):
    """A compile that fails after reading a recording whose moving /tf frames name no
    object says so in its diagnostic: those frames are likely the parts it missed."""
    try:
        yield
    except DemoError as error:
        if recording.unnamed_frames:
            error.message = f"{error.message} ({unnamed_frames_hint(recording.unnamed_frames)})"
        raise


def _compile(
    demo: str, cell: Cell, recording: Recording, estimated: EstimatedHands | None, targets: list[str], kb: KnowledgeBase, passes: Pipeline,
    options: CompileOptions, timer: _Timer,
) -> CompileResult:
    taxonomy = taxonomy_stage(demo, recording, cell, kb)
    sighted = timer.run("appearance", lambda: appearance_stage(demo, recording, cell, taxonomy, estimated, options))
    perceived = perception_stage(demo, recording, cell, taxonomy, options, timer, sighted)
    segments = timer.run("segmentation", lambda: segmentation_stage(demo, perceived, cell, taxonomy, options))
    classified = kb_stage(demo, perceived, segments, cell, kb, taxonomy, passes, options, timer)
    lowered = lowering_stage(demo, perceived, segments, classified, cell, taxonomy, passes, timer)
    emitted = {target: timer.run(f"backend:{target}", lambda t=target: backend_stage(t, demo, cell, classified, lowered, options)) for target in targets}
    artifacts = {path: text for e in emitted.values() for path, text in e.files.items()}
    actions, tasks, programs = classified.actions, lowered.tasks or classified.tasks, lowered.programs
    warnings = compile_warnings(perceived, segments, classified, lowered, list(emitted.values()))
    result = CompileResult(recording, perceived.features, segments, actions, tasks, programs, artifacts, warnings, recording.notes, timer.seconds)
    result.written = [target for target, e in emitted.items() if not e.unwritten]
    result.unwritten = {target: e.unwritten for target, e in emitted.items() if e.unwritten}
    if options.emit_kb:
        from demo2prog.kb_export import turtle

        result.kb_turtle = timer.run("kb-export", lambda: turtle(kb.world, kb.run_iri))
    kb.save()
    if options.emit_ir:
        result.artifacts.update(result.ir_files())
    return result


@dataclass
class Recognised:
    """What a demonstration shows, before any task goes to a robot."""

    recording: Recording
    segments: Segments
    actions: ClassifiedActions


def recognise(demo: str, cell_path: str, options: CompileOptions | None = None) -> Recognised:
    """The stages up to and with the classification of the actions: what `eval` scores,
    whatever tasks, lowering and the backends would make of it."""
    options = options or CompileOptions()
    cell = load_cell(cell_path)
    Pipeline.build(options.passes, options.pass_options)  # the same diagnostics for the options as a compile
    kb = _knowledge_base(demo, cell, options)
    try:
        recording = read_stage(demo, cell, options)
        estimated = hands_stage(demo, recording, cell, options)
        with_estimated_hands(recording, estimated)
        taxonomy = taxonomy_stage(demo, recording, cell, kb)
        sighted = appearance_stage(demo, recording, cell, taxonomy, estimated, options)
        perceived = perception_stage(demo, recording, cell, taxonomy, options, sighted=sighted)
        segments = segmentation_stage(demo, perceived, cell, taxonomy, options)
        actions = classify_stage(demo, perceived, segments, cell, kb, taxonomy, options)
        kb.save()
        return Recognised(recording, segments, actions)
    finally:
        kb.close()


# ------------------------------------------------------------------------ stages
#
# Each stage is a function from the IR of the stages before it (and the cell, the
# ontologies' class hierarchy and the options) to its own IR, so that a batch build
# (demo2prog/build/) can cache each one's output and run only what changed.


@dataclass
class Taxonomy:
    """The asserted class hierarchy of every class the recording and the cell name:
    class name -> the class and its named ancestors, most specific first."""

    ancestors: dict[str, list[str]] = field(default_factory=dict)
    table: TableTop | None = None  # the work surface objects rest on when nothing known is under them
    table_class: str = ""
    grasps: dict[str, list[str]] = field(default_factory=dict)  # class name -> the grasp types its actions take it with (kb.expected_grasps)

    def __call__(self, class_name: str) -> list[str]:
        return self.ancestors[class_name]


@dataclass
class Sighted:
    """The appearance stage's output: where the colour images saw the declared parts the
    hand is to find (no wall time: the same images give the same output)."""

    sightings: dict[str, ObjectSightings]  # object id -> its sightings (none: never seen)
    notes: list[str] = field(default_factory=list)  # one per object looked for
    warnings: list[str] = field(default_factory=list)  # an object never seen; the camera's


@dataclass
class Perceived:
    """The perception stage's output: the recording as later stages see it (objects
    located from markers, notes; no hand or image data) and its per-frame features."""

    recording: Recording
    features: Features
    warnings: list[str] = field(default_factory=list)  # marker localisation, parts found by the hand


@dataclass
class Classified:
    """The KB stage's output: the classified actions and the tasks after the task passes."""

    actions: ClassifiedActions
    tasks: Tasks
    warnings: list[str] = field(default_factory=list)  # of the task passes
    no_task_model: str = ""  # why there is no task-level model to plan with ("": there is one)


@dataclass
class Lowered:
    """The lowering stage's output: the robot programs after the program passes."""

    programs: Programs
    warnings: list[str] = field(default_factory=list)  # of the program passes
    tasks: Tasks | None = None  # the tasks as allocated: a task its robot could not make may have gone to another
    pose_sources: dict[str, str] = field(default_factory=dict)  # object id -> where its poses came from, if no tracker gave them (source maps)


def read_stage(demo: str, cell: Cell, options: CompileOptions) -> Recording:
    """Decode the recording and give its objects their classes from the cell; add the
    cell's fixtures that the recording does not track."""
    cell_classes = {o.id: o.owl_class for o in cell.objects}
    camera = load_camera_calibration(options.camera) if options.camera else None
    images = ImageOptions(fps=options.image_fps, camera=camera)
    declares_parts = any(o.pose is None for o in cell.objects)  # for the hand to find, unless they are fixtures (perception_stage)
    recording = read_recording(demo, options.topics, cell_classes, cell.object_frames(), images, objects_required=not declares_parts)
    _complete_objects(demo, recording, cell)
    return recording


def hands_stage(demo: str, recording: Recording, cell: Cell, options: CompileOptions) -> EstimatedHands | None:
    """The hands estimated from the colour images of a recording that has images and no
    hands (None: it has hands, or no images); `with_estimated_hands` puts them in."""
    if not needs_estimation(recording):
        return None
    from demo2prog.perception.hands.stage import estimate_hands

    return estimate_hands(demo, recording, cell, options.hands)


def taxonomy_stage(demo: str, recording: Recording, cell: Cell, kb: KnowledgeBase) -> Taxonomy:
    """Check that the ontologies know every object class; their ancestors."""
    _check_classes(demo, recording, cell, kb)
    names = sorted({o.owl_class for o in recording.objects} | {o.owl_class for o in cell.objects})
    table, table_class = _work_surface(recording, cell, kb)
    grasps = {o.owl_class: kb.expected_grasps(o.owl_class) for o in cell.objects if o.pose is None}
    return Taxonomy({name: kb.ancestors(name) for name in names}, table, table_class, grasps)


def appearance_stage(
    demo: str, recording: Recording, cell: Cell, taxonomy: Taxonomy, estimated: EstimatedHands | None, options: CompileOptions
) -> Sighted | None:
    """The declared parts the hand is to find that have an appearance, found in the
    recording's colour images (perception/appearance.py), with the camera and its poses the
    hands stage found if it ran (`estimated`). None: no hands, no images or no such part."""
    if not recording.hands or not recording.cameras:
        return None
    from demo2prog.perception.appearance import find_cell_objects

    parts = {p.id for p in parts_to_find(recording, cell, taxonomy)}
    camera = (estimated.camera, estimated.poses) if estimated is not None and estimated.poses is not None else None
    found = find_cell_objects(demo, recording, cell, taxonomy, fov=options.hands.fov, only=parts, camera=camera)
    if not found.sightings:
        return None
    return Sighted(found.sightings, found.notes, found.warnings)


def parts_to_find(recording: Recording, cell: Cell, taxonomy: Taxonomy) -> list[DeclaredPart]:
    """The parts the cell declares without a pose that neither the recording nor a marker
    of the cell locates: the hand is to find them."""
    tracked = {o.id for o in recording.objects} | {m.object_id for m in cell.markers(taxonomy)}
    return declared_parts(cell, tracked, taxonomy, taxonomy.grasps)


def perception_stage(
    demo: str, recording: Recording, cell: Cell, taxonomy: Taxonomy, options: CompileOptions, timer: _Timer | None = None,
    sighted: Sighted | None = None,
) -> Perceived:
    """Object poses from markers (in place), then the per-frame features, with the tracks
    of the declared parts no pose source locates found by the hand (in place too), told
    apart by where the images saw them (`sighted`: the appearance stage's) if given."""
    timer = timer or _Timer()
    warnings = timer.run("markers", lambda: locate_marked_objects(demo, recording, cell, taxonomy))
    if sighted is not None:
        recording.notes.extend(sighted.notes)
        warnings += sighted.warnings
    if recording.hands:
        parts = declared_parts(cell, {o.id for o in recording.objects}, taxonomy, taxonomy.grasps)
        if not recording.objects and not parts and not recording.cameras:
            raise missing_objects(demo, options.topics)
        specs = object_specs(cell, recording.objects, taxonomy) | {p.id: cell.spec_for(p.id, taxonomy(p.owl_class)) for p in parts}
        sizes = {k: s.size for k, s in specs.items()}
        found: list[FoundObjects] = []

        def by_hand(features: Features) -> list[ObjectTrack]:
            geometry = {k: ObjectGeometry(s.size, s.tip.position if s.tip else None) for k, s in specs.items()}
            inference = HandInferenceOptions(options.segmentation, options.assume_order)
            seen = sighted.sightings if sighted is not None else None
            found.append(objects_from_hand(demo, options.topics.hands, features, parts, geometry, taxonomy.table, inference, seen))
            return found[0].tracks

        features = timer.run("perception", lambda: perceive(recording, sizes, options.perception, by_hand if parts else None, options.topics.hands))
        warnings += features.warnings
        if found:
            recording.objects = features.objects
            recording.notes.extend(found[0].notes)
            warnings += found[0].warnings
    else:  # kinesthetic teaching: the robot was led by hand
        models = _robot_models(cell)
        features = timer.run("perception", lambda: _robot_features(demo, recording, cell, models))
    later = dataclasses.replace(recording, hands=[], cameras=[], objects=list(recording.objects), notes=list(recording.notes))
    return Perceived(later, features, warnings)


def segmentation_stage(demo: str, perceived: Perceived, cell: Cell, taxonomy: Taxonomy, options: CompileOptions) -> Segments:
    """The segments; a demonstration in which nothing is recognised fails the compile
    (unless `options.require_actions` is off)."""
    specs = object_specs(cell, perceived.recording.objects, taxonomy)
    geometry = {k: ObjectGeometry(s.size, s.tip.position if s.tip else None) for k, s in specs.items()}
    if perceived.features.tcp is None:  # a hand demonstration
        segments = _segment(perceived.features, geometry, options, taxonomy, taxonomy.table)
    else:
        segments = _segment_taught(perceived.features, geometry, cell, _robot_models(cell), taxonomy.table)
    if options.require_actions and not segments.actions and not segments.taught:
        raise nothing_recognised(demo, perceived, segments, options)
    return segments


def nothing_recognised(demo: str, perceived: Perceived, segments: Segments, options: CompileOptions) -> CheckFailed:
    """One line: how long the recording is and what was seen in it (exit 1: nothing to compile)."""
    recording = perceived.recording
    seen = observed(perceived.features, segments, options.segmentation.moved_distance)
    return CheckFailed(demo, f"no action recognised in the {(recording.end_ns - recording.start_ns) / 1e9:.1f} s recording: {seen}")


def kb_stage(
    demo: str, perceived: Perceived, segments: Segments, cell: Cell, kb: KnowledgeBase, taxonomy: Taxonomy,
    passes: Pipeline, options: CompileOptions, timer: _Timer | None = None,
) -> Classified:
    """The actions into the KB, one reasoner run, then tasks by SPARQL and the task passes."""
    timer = timer or _Timer()
    recording = perceived.recording
    actions = classify_stage(demo, perceived, segments, cell, kb, taxonomy, options, timer)
    specs = object_specs(cell, recording.objects, taxonomy)
    context = _pass_context(demo, cell, recording, specs)
    tasks = timer.run("tasks", lambda: _tasks(demo, kb, actions, cell, segments, recording, specs))
    tasks = timer.run("task passes", lambda: passes.run_tasks(tasks, context))
    return Classified(actions, tasks, context.warnings, _no_task_model(actions, segments))


def _no_task_model(actions: ClassifiedActions, segments: Segments) -> str:
    """Why the compile has no task-level model: no action recognised (a motion-only
    compile: no object tracked either); "" when it has one."""
    if actions.actions:
        return ""
    return "the recording tracks no object, only the taught path" if segments.taught else "no action recognised"


def classify_stage(
    demo: str, perceived: Perceived, segments: Segments, cell: Cell, kb: KnowledgeBase, taxonomy: Taxonomy,
    options: CompileOptions, timer: _Timer | None = None,
) -> ClassifiedActions:
    """The objects, the cell's capabilities and the actions into the KB; one reasoner run."""
    timer = timer or _Timer()
    recording = perceived.recording
    specs = object_specs(cell, recording.objects, taxonomy)

    def populate_and_classify() -> ClassifiedActions:
        _populate(kb, recording, cell, taxonomy.table, taxonomy.table_class)
        kb.add_capabilities(cell, specs, {o.id: o for o in recording.objects}, taxonomy.table)
        kb.add_actions(segments)
        try:
            return classify_actions(kb, segments, options.reasoner)
        except Inconsistent as problem:
            raise _inconsistency(demo, problem, segments, recording) from None

    return timer.run("kb", populate_and_classify)


def lowering_stage(
    demo: str, perceived: Perceived, segments: Segments, classified: Classified, cell: Cell, taxonomy: Taxonomy, passes: Pipeline, timer: _Timer | None = None,
) -> Lowered:
    """Tasks into robot programs (or, with no task-level model, the taught path: a
    motion-only program), then the program passes."""
    timer = timer or _Timer()
    objects = perceived.recording.objects
    specs = object_specs(cell, objects, taxonomy)
    context = _pass_context(demo, cell, perceived.recording, specs, classified.tasks)
    tracks = {o.id: o for o in objects}

    def expanded(tasks: Tasks) -> Programs:
        if segments.taught:
            return expand_taught(segments, perceived.features.tcp.robot, cell, tracks, specs, context.collision_world())
        return expand(tasks, cell, tracks, specs, demo, context.collision_world(), context.wait_for_other_arm, context.pour_turns)

    def lower(tasks: Tasks) -> Programs:
        programs = timer.run("lowering", lambda: expanded(tasks))
        return timer.run("program passes", lambda: passes.run_programs(programs, context))

    try:
        programs, tasks = allocate(classified.tasks, context, lower)
    finally:
        context.close()
    inferred = {o.id: o.source for o in objects if o.source == INFERRED_FROM_HAND}
    return Lowered(programs, context.warnings, tasks, inferred)


@dataclass
class Emitted:
    """What one backend wrote."""

    files: dict[str, str]  # relative path -> text
    warnings: list[str]  # what it could not write under `--unsupported warn` (a comment in the files)
    unwritten: str = ""  # why the target wrote nothing ("": it wrote its files)


def backend_stage(target: str, demo: str, cell: Cell, classified: Classified, lowered: Lowered, options: CompileOptions) -> Emitted:
    """One target's files; a task-level target (PDDL) writes none without a task-level model."""
    backend = backends.load(target)
    if getattr(backend, "task_level", False) and classified.no_task_model:
        return Emitted({}, [], f"no task-level model to write: {classified.no_task_model}")
    emit = backends.EmitContext(
        demo=demo, cell=cell, programs=lowered.programs, tasks=lowered.tasks or classified.tasks,
        options={"crcl_xml": str(options.crcl_xml), "unsupported": options.unsupported}, pose_sources=lowered.pose_sources,
    )  # fmt: skip
    files = backend.emit(emit)
    return Emitted(files, emit.warnings)


def compile_warnings(perceived: Perceived, segments: Segments, classified: Classified, lowered: Lowered, emitted: list[Emitted]) -> list[str]:
    """Every stage's warnings, in the order the stages ran."""
    actions, tasks, programs = classified.actions, classified.tasks, lowered.programs
    passes = classified.warnings + lowered.warnings
    unwritten = [w for e in emitted for w in e.warnings]
    return perceived.warnings + segments.warnings + actions.warnings + tasks.warnings + programs.warnings + passes + unwritten


def object_specs(cell: Cell, objects: list[ObjectTrack], taxonomy: Taxonomy) -> dict:
    """Object id -> its spec, merged from the cell's classes and the object itself."""
    return {o.id: cell.spec_for(o.id, taxonomy(o.owl_class)) for o in objects}


def _pass_context(demo: str, cell: Cell, recording: Recording, specs: dict, tasks: Tasks | None = None) -> PassContext:
    return PassContext(cell=cell, demo=demo, objects={o.id: o for o in recording.objects}, specs=specs, recording=recording, tasks=tasks)


def _knowledge_base(demo: str, cell: Cell, options: CompileOptions) -> KnowledgeBase:
    sources = _ontology_sources(cell, options.ontologies)
    if not options.kb_store:
        return KnowledgeBase(sources)
    # In a shared store each demonstration has its own namespace, named by its content.
    try:
        digest = hashlib.sha1(Path(demo).read_bytes()).hexdigest()[:12]
    except OSError:
        raise DemoError(demo, "no such file") from None
    return KnowledgeBase(sources, store=options.kb_store, run_iri=f"http://demo2prog.org/run/{digest}#")


def _tasks(demo: str, kb: KnowledgeBase, actions: ClassifiedActions, cell: Cell, segments: Segments, recording: Recording, specs: dict) -> Tasks:
    try:
        return construct_tasks(kb, actions, cell, {o.id: o for o in recording.objects}, specs)
    except Unreproducible as problem:
        raise DemoError(demo, problem.reason, Location(detail=_span(segments, recording, problem.action_id))) from None


def _span(segments: Segments, recording: Recording, action_id: str) -> str:
    action = next(a for a in segments.actions if a.id == action_id)
    return f"{action_id} {recording.seconds(action.start_ns):.2f}-{recording.seconds(action.end_ns):.2f}s"


def _inconsistency(demo: str, problem: Inconsistent, segments: Segments, recording: Recording) -> DemoError:
    """One line: what contradicts what, and where in the demonstration if an action is involved."""
    actions = {a.id for a in segments.actions}
    spans = [_span(segments, recording, i) for i in problem.individuals if i in actions]
    because = "; ".join(problem.axioms) if problem.axioms else "no explanation available"
    involved = ", ".join(problem.individuals) or "none named"
    return DemoError(
        demo,
        f"the demonstration contradicts the ontologies ({problem.reasoner}): {because} [involves {involved}]",
        Location(detail=", ".join(spans)) if spans else None,
    )


def _robot_models(cell: Cell) -> dict:
    from demo2prog.robots import load_robot

    return {robot.id: load_robot(str(robot.urdf)) for robot in cell.robots}


def _robot_features(demo: str, recording: Recording, cell: Cell, models: dict) -> Features:
    from demo2prog.perception.kinesthetic import robot_track

    track = robot_track(recording, cell, demo, models)
    return Features(
        source=recording.source, start_ns=recording.start_ns, end_ns=recording.end_ns,
        grasp_classes=[], prehensile=[], object_ids=[o.id for o in recording.objects],
        objects=recording.objects, classifier="kinesthetic", tcp=track,
    )


def _segment_taught(features: Features, geometry: dict[str, ObjectGeometry], cell: Cell, models: dict, table: TableTop | None) -> Segments:
    from demo2prog.segmentation.kinesthetic import segment_taught

    robot = cell.robot(features.tcp.robot)
    tool = cell.end_effector(robot.tools[0]).tcp if robot.tools else Pose()
    return segment_taught(features, geometry, models[robot.id], robot.base, tool, table=table)


def _segment(
    features: Features, geometry: dict[str, ObjectGeometry], options: CompileOptions, ancestors: Callable[[str], list[str]], table: TableTop | None
) -> Segments:
    """The FSM, and the learned segmenter unless switched off (--no-learned-segmenter)."""
    if not options.learned_segmentation:
        return segment(features, geometry, options.segmentation, table=table)
    from demo2prog.segmentation.learned import object_kind, shipped_segmenter

    segmenter = shipped_segmenter()
    kinds = {o.id: object_kind(ancestors(o.owl_class), segmenter.object_kinds) for o in features.objects}
    return segment(features, geometry, options.segmentation, segmenter, kinds, table=table)


def _targets(requested: tuple[str, ...] | None, cell: Cell) -> list[str]:
    known = backends.available()
    controllers = {r.controller for r in cell.robots}
    if requested is None:  # a dual-arm cell: only targets that can synchronise the arms
        chosen = [t for t in known if t in TARGETS and _applies(t, controllers) and (cell.dual_arm is None or backends.load(t).synchronises_arms)]
        if not any(backends.load(t).controllers for t in chosen):
            raise DemoError(cell.path, f"no target writes robot programs for this cell ({', '.join(sorted(controllers))} controllers{', two synchronised arms' if cell.dual_arm else ''})", Location(line=cell.dual_arm.line) if cell.dual_arm else None)
        return chosen
    for target in requested:
        if target not in known:
            raise DemoError("--target", f"unknown target '{target}'; available: {', '.join(known)}")
        if not _applies(target, controllers):
            wanted = ", ".join(backends.load(target).controllers)
            raise DemoError(cell.path, f"target '{target}' writes programs for {wanted} controllers and the cell has no such robot")
    return list(dict.fromkeys(requested))


def _applies(target: str, controllers: set[str]) -> bool:
    wanted = backends.load(target).controllers
    return not wanted or bool(controllers & set(wanted))


def _ontology_sources(cell: Cell, extra: tuple[str, ...]) -> list[OntologySource]:
    from demo2prog.kb import resolve_ontology

    sources = [OntologySource(path, cell.path) for path in cell.ontologies]
    for name in extra:
        path = resolve_ontology(name)
        if path is None:
            raise DemoError(name, "no such ontology file (and no ontology of that name ships with demo2prog)")
        sources.append(OntologySource(path, "--ontology"))
    return sources


def _complete_objects(demo: str, recording: Recording, cell: Cell) -> None:
    """Give every object its class (recording first, then cell); add the cell's fixtures
    that the recording does not track."""
    for track in recording.objects:
        if not track.owl_class:
            cell_object = cell.object(track.id)
            if cell_object is None:
                where = Location(topic=track.source, time_s=recording.seconds(int(track.t_ns[0])))
                raise DemoError(demo, f"object '{track.id}' has no class here or in the cell", where)
            track.owl_class = cell_object.owl_class
    tracked = {o.id for o in recording.objects}
    for cell_object in cell.objects:
        if cell_object.id not in tracked and cell_object.pose is not None:
            pose = cell_object.pose
            recording.objects.append(
                ObjectTrack(cell_object.id, cell_object.owl_class, np.array([recording.start_ns]), np.array([pose.position]), np.array([pose.orientation]), source="cell")
            )


def _check_classes(demo: str, recording: Recording, cell: Cell, kb: KnowledgeBase) -> None:
    """Every class the recording and the cell name is a physical object class the ontologies define."""
    for track in recording.objects:
        if track.source == "cell":
            continue  # a fixture of the cell: checked with the cell's objects
        try:
            _physical_class(kb, track.owl_class)
        except UnknownName as problem:
            where = Location(topic=track.source, time_s=recording.seconds(int(track.t_ns[0])))
            raise DemoError(demo, f"object '{track.id}': {problem}", where) from None
    for cell_object in cell.objects:
        try:
            _physical_class(kb, cell_object.owl_class)
        except UnknownName as problem:
            raise DemoError(cell.path, f"object '{cell_object.id}': {problem}", Location(line=cell_object.line)) from None


def _physical_class(kb: KnowledgeBase, name: str) -> None:
    """UnknownName unless `name` is a kind of PhysicalObject (not, say, an action class)."""
    if not kb.is_subclass(name, PHYSICAL_CLASS):
        raise UnknownName(f"class '{name}' is not a kind of PhysicalObject")


PHYSICAL_CLASS = NS["wc"] + "PhysicalObject"
TABLE_CLASS = NS["wc"] + "Table"
DEFAULT_TABLE = "table"


def _work_surface(recording: Recording, cell: Cell, kb: KnowledgeBase) -> tuple[TableTop, str]:
    """The table objects rest on when nothing known is under them, and its class: the
    object the cell's `table` names, else the cell's or the recording's one object of
    class Table, else an individual `table` of class wc:Table (docs/knowledge-base.md)."""
    classes = {o.id: o.owl_class for o in cell.objects} | {t.id: t.owl_class for t in recording.objects}
    where = Location(line=cell.table.line) if cell.table.line else None
    table_id = cell.table.id
    if table_id is None:
        tables = sorted(i for i, c in classes.items() if kb.is_subclass(c, TABLE_CLASS))
        if len(tables) > 1:
            raise DemoError(cell.path, f"objects {', '.join(tables)} are all tables; name the work surface with 'table: {{id: ...}}'")
        table_id = tables[0] if tables else DEFAULT_TABLE
    owl_class = classes.get(table_id, TABLE_CLASS)
    if not kb.is_subclass(owl_class, TABLE_CLASS):
        fix = "" if cell.table.id else "; name the work surface with 'table: {id: ...}'"
        raise DemoError(cell.path, f"the table '{table_id}' is a {owl_class}, not a Table{fix}", where)
    return TableTop(table_id, cell.table.height), owl_class


def _populate(kb: KnowledgeBase, recording: Recording, cell: Cell, table: TableTop, table_class: str) -> None:
    for track in recording.objects:
        kb.add_object(track.id, track.owl_class)
    if table.id not in kb.object_ids():
        kb.add_object(table.id, table_class)
    for robot in cell.robots:
        try:
            kb.add_device(robot.id, "Robot", robot.skills, None)
            for device in robot.tools:
                tool = cell.end_effector(device)
                kb.add_device(tool.id, tool.owl_class, tool.skills, robot.id)
        except UnknownName as problem:
            raise DemoError(cell.path, str(problem), Location(line=robot.line)) from None


# ------------------------------------------------------------------------ output


@contextlib.contextmanager
def _output_errors(out: str | os.PathLike):
    """A file system that refuses the output (permissions, a full disk) is a diagnostic."""
    try:
        yield
    except OSError as error:
        raise DemoError(str(out), f"cannot write: {os_problem(error)}") from None


def os_problem(error: OSError) -> str:
    """'Not a directory: out/x' rather than '[Errno 20] ...'."""
    return f"{error.strerror}: {error.filename}" if error.strerror and error.filename else str(error)


def write_file(path: str | os.PathLike, text: str) -> None:
    """Write one file atomically (a temporary file beside it, then a rename)."""
    with _output_errors(path):
        _write_file(path, text)


def _write_file(path: str | os.PathLike, text: str) -> None:
    target = Path(path)
    if target.is_dir():
        raise DemoError(str(path), "output path is a directory")
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8", newline="\n") as stream:
            stream.write(text)
        os.chmod(temporary, 0o666 & ~current_umask())
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def write_tree(files: dict[str, str | bytes], out: str | os.PathLike, keep: tuple[str, ...] = ()) -> None:
    """Write all files under `out` or none: build a sibling temporary directory, then swap it in.

    The subdirectories of `out` named in `keep` are carried over (copied) into the new tree."""
    with _output_errors(out):
        _write_tree(files, out, keep)


VALIDATION_REPORT_FILES = ("report.json", "report.txt", "keyframes.png")  # validation/report.py, in OUT/validation/


def _refuse_to_replace_foreign_files(target: Path, files: dict[str, str | bytes], keep: tuple[str, ...]) -> None:
    """An existing output is replaced only when it holds nothing but what demo2prog writes
    there (a folder per target, ir/, validation/, report.html, or this write's files):
    `-o ~` must not delete a home folder, and a link inside is never followed."""
    from demo2prog.build.confine import foreign_entry, written_by_a_build

    folders = {relative.partition("/")[0] for relative in files if "/" in relative} | set(backends.BUILTIN) | set(keep)
    foreign = foreign_entry(target, written_by_a_build(tuple(folders), set(files) | set(VALIDATION_REPORT_FILES)))
    if foreign is not None:
        raise DemoError(str(target), f"the output folder holds {foreign[:80]}, which demo2prog does not write: not replacing it (remove it, or choose another output)")


def _write_tree(files: dict[str, str | bytes], out: str | os.PathLike, keep: tuple[str, ...]) -> None:
    target = Path(out)
    if target.is_symlink():
        raise DemoError(str(out), "output path is a symbolic link: not writing through it")
    if target.exists() and not target.is_dir():
        raise DemoError(str(out), "output path exists and is not a directory")
    _refuse_to_replace_foreign_files(target, files, keep)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    os.chmod(staging, 0o777 & ~current_umask())
    try:
        for relative, text in sorted(files.items()):
            path = staging / relative
            path.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(text, bytes):  # images
                path.write_bytes(text)
            else:
                path.write_text(text, encoding="utf-8", newline="\n")
        for name in keep:
            if (target / name).is_dir() and not (staging / name).exists():
                shutil.copytree(target / name, staging / name, symlinks=True)
        if target.exists():
            retired = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
            os.replace(target, retired / "previous")
            os.replace(staging, target)
            shutil.rmtree(retired, ignore_errors=True)
        else:
            os.replace(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
