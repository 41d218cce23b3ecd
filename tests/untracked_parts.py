"""Generated demonstrations whose parts no tracker follows, and cells that declare them.

For tests/test_objects_from_hand.py and benchmarks/objects_from_hand.py: a random layout
of a scenario (`demo2prog synth SCENARIO --layout random --seed N`) written twice, with its
object poses on /demo/objects and with none (`--objects-on none`), or with none of some
parts only; and a variant of the example's cell, made here from
examples/<scenario>/cell.yaml (which stays as it is), that declares the untracked parts
without a pose, in the order the operator first takes them, and, when nothing is
tracked, gives the fixtures the poses the layout put them at. The generator's truth is
where each part started and where its last step put it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from demo2prog.ir.geometry import Pose, rpy_from_quat

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class UntrackedCase:
    seed: int
    tracked: Path  # the recording with /demo/objects
    untracked: Path  # the same demonstration with no object channel
    example_cell: Path  # the example's cell, for the tracked recording
    cell: Path  # the variant cell: fixtures with their poses, parts without
    parts: list[str]  # the parts the steps move, in the order they are first taken
    start: dict[str, Pose]  # part -> where it lay before it was first taken
    end: dict[str, Pose]  # part -> where its last step put it
    sizes: dict[str, tuple[float, float, float]]  # part -> its box


def untracked_case(
    scenario_name: str, seed: int, folder: Path, order: list[str] | None = None, only: set[str] | None = None, colours: dict | None = None
) -> UntrackedCase:
    """A random layout of `scenario_name` at `seed`, tracked and untracked, in `folder`.
    `order`: the parts in the order the variant cell declares them (default: as first taken).
    `only`: leave only these parts untracked (the others keep their poses on /demo/objects).
    `colours` (object id -> RGBA; may be empty): the untracked recording also carries RGB-D
    images of the scene (synth --render), these objects in these colours."""
    from demo2prog.synth import generate, write_demonstration
    from demo2prog.synth.layouts import draw_layout
    from demo2prog.synth.render import OVERHEAD_CAMERA, render_demonstration
    from demo2prog.synth.writer import RenderedImages

    drawn = draw_layout(scenario_name, seed)
    scenario = drawn.scenario
    demo = generate(scenario, seed, drawn.operator.noise, hand_length=drawn.operator.hand_length)
    folder.mkdir(parents=True, exist_ok=True)
    tracked, untracked = folder / f"{scenario_name}-{seed}-tracked.mcap", folder / f"{scenario_name}-{seed}-untracked.mcap"
    write_demonstration(demo, tracked)
    parts = [p for p in dict.fromkeys(step.obj for step in scenario.steps) if only is None or p in only]
    images = None if colours is None else RenderedImages(OVERHEAD_CAMERA, render_demonstration(demo, colours=colours))
    if only is None:
        write_demonstration(demo, untracked, object_channel="none", images=images)
    else:
        write_demonstration(replace(demo, object_events=[e for e in demo.object_events if e.object_id not in only]), untracked, images=images)
    end = {step.obj: step.place for step in scenario.steps}
    example = ROOT / "examples" / scenario_name.replace("-", "_") / "cell.yaml"
    cell = folder / f"{scenario_name}-{seed}-cell.yaml"
    cell.write_text(yaml.safe_dump(_variant(example, scenario, order or parts, only is not None), sort_keys=False), encoding="utf-8")
    start = {o.id: o.pose for o in scenario.objects if o.id in parts}
    sizes = {o.id: o.size for o in scenario.objects if o.id in parts}
    return UntrackedCase(seed, tracked, untracked, example, cell, parts, start, end, sizes)


def with_appearances(case: UntrackedCase, hsv: dict[str, list[int]]) -> Path:
    """The case's variant cell with a colour appearance (object id -> OpenCV HSV range) for
    some of its objects, written beside it."""
    cell = yaml.safe_load(case.cell.read_text(encoding="utf-8"))
    for object_id, colour in hsv.items():
        cell["objects"][object_id]["appearance"] = {"hsv": list(colour)}
    path = case.cell.with_name(case.cell.stem + "-appearances.yaml")
    path.write_text(yaml.safe_dump(cell, sort_keys=False), encoding="utf-8")
    return path


def _variant(example: Path, scenario, parts: list[str], tracked: bool) -> dict:
    """The example's cell with its ontologies found from anywhere and the parts declared
    by class alone; the fixtures at their layout poses unless the recording still
    `tracked` them."""
    cell = yaml.safe_load(example.read_text(encoding="utf-8"))
    cell["ontologies"] = [str(example.parent / o) if o.endswith(".owl") else o for o in cell.get("ontologies", [])]
    declared = dict(cell.get("objects") or {})
    moved = {step.obj for step in scenario.steps}
    for obj in scenario.objects:
        entry = dict(declared.get(obj.id, {"class": obj.owl_class}))
        if obj.id in parts:
            entry.pop("pose", None)  # the example's cell may place a part for production (control-cabinet's screwdriver)
        elif obj.id not in moved and not tracked:
            entry["pose"] = _pose_yaml(obj.pose)
        entry.setdefault("size", list(obj.size))
        declared[obj.id] = entry
    cell["objects"] = {**{p: declared[p] for p in parts}, **{k: v for k, v in declared.items() if k not in parts}}
    return cell


def _pose_yaml(pose: Pose) -> dict:
    return {"position": [round(float(v), 6) for v in pose.position], "rpy_deg": [round(float(np.degrees(a)), 4) for a in rpy_from_quat(pose.q)]}


@dataclass
class Planned:
    """A compile up to the tasks (the stages before lowering): what the hand found, the tasks."""

    recording: object  # ir.recording.Recording, with the objects found by the hand
    notes: list[str]
    warnings: list[str]
    tasks: list  # ir.tasks.Task


def planned(demo: Path, cell_path: Path, options=None, sightings=None) -> Planned:
    """The stages of a compile up to the task passes (pipeline.py), whatever lowering makes
    of the tasks; `sightings` (object id -> ObjectSightings) for the objects found by the
    hand (None: the appearance stage's)."""
    from demo2prog import pipeline
    from demo2prog.cell import load_cell
    from demo2prog.passes import Pipeline

    options = options or pipeline.CompileOptions()
    cell = load_cell(str(cell_path))
    kb = pipeline._knowledge_base(str(demo), cell, options)
    try:
        recording = pipeline.read_stage(str(demo), cell, options)
        taxonomy = pipeline.taxonomy_stage(str(demo), recording, cell, kb)
        if sightings is None:  # the images' own, if the recording has images and the cell appearances
            sighted = pipeline.appearance_stage(str(demo), recording, cell, taxonomy, None, options)
        else:
            sighted = pipeline.Sighted(dict(sightings))
        perceived = pipeline.perception_stage(str(demo), recording, cell, taxonomy, options, sighted=sighted)
        segments = pipeline.segmentation_stage(str(demo), perceived, cell, taxonomy, options)
        classified = pipeline.kb_stage(str(demo), perceived, segments, cell, kb, taxonomy, Pipeline.build(), options)
    finally:
        kb.close()
    warnings = perceived.warnings + segments.warnings + classified.actions.warnings + classified.tasks.warnings
    return Planned(recording, list(recording.notes), warnings, classified.tasks.tasks)


def sightings_from_truth(tracked: Path, parts: list[str], seed: int, fps: float = 3.0, noise: float = 0.003):
    """Sightings of `parts` as images at `fps` would give them: where the tracked recording
    has each part, `noise` m off (seeded), score 0.9 (what perception/appearance.py gives
    from real images; here from the generator's truth, to test how the hand uses them)."""
    from demo2prog.frontend import read_recording
    from demo2prog.perception.appearance import ObjectSightings

    recording = read_recording(str(tracked))
    rng = np.random.default_rng(seed)
    t_ns = np.arange(recording.start_ns, recording.end_ns, int(1e9 / fps))
    tracks = {o.id: o for o in recording.objects}
    return {
        part: ObjectSightings(
            part, t_ns, tracks[part].positions_at(t_ns) + rng.normal(0.0, noise, (len(t_ns), 3)), np.full(len(t_ns), 0.9), np.zeros(len(t_ns), dtype=bool)
        )
        for part in parts
    }
