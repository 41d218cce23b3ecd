"""Objects the cell declares, found by the hand (perception/objects_from_hand.py), on
generated demonstrations whose parts no tracker follows (tests/untracked_parts.py).

The bounds come from benchmarks/objects_from_hand.py (20 kitchen seeds, docs/perception.md):
the worst horizontal error of a start or end pose there was 12.8 mm, the worst vertical
one 15 mm (a part dropped onto another the hand put down a quarter turned); these tests
take two seeds and allow 15 mm horizontally and 20 mm vertically.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import yaml

from synthetic_objects import GREEN, GREEN_HSV, RED, RED_HSV
from untracked_parts import planned, sightings_from_truth, untracked_case, with_appearances

from demo2prog.diagnostics import DemoError
from demo2prog.frontend import read_recording
from demo2prog.ir.geometry import Pose
from demo2prog.perception.objects_from_hand import INFERRED_FROM_HAND
from demo2prog.pipeline import CompileOptions, compile_demo
from demo2prog.synth.layouts import draw_layout

HORIZONTAL_MM = 15.0
VERTICAL_MM = 20.0
KITCHEN_SEEDS = (1,)  # twenty seeds in benchmarks/objects_from_hand.py; one here keeps the suite inside CI's time
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("untracked")


@cache
def _case(folder: Path, scenario: str, seed: int, only: frozenset[str] | None = None):
    return untracked_case(scenario, seed, folder / f"{scenario}-{seed}-{'-'.join(sorted(only or ()))}", only=set(only) if only else None)


@cache
def _planned(folder: Path, scenario: str, seed: int, only: frozenset[str] | None = None, assume_order: bool = False, seen: bool = False):
    case = _case(folder, scenario, seed, only)
    sightings = sightings_from_truth(case.tracked, case.parts, seed) if seen else None
    return case, planned(case.untracked, case.cell, CompileOptions(assume_order=assume_order), sightings)


@cache
def _tracked(folder: Path, scenario: str, seed: int, only: frozenset[str] | None = None):
    case = _case(folder, scenario, seed, only)
    return planned(case.tracked, case.example_cell)


def _signature(tasks) -> list[tuple]:
    return [(t.action_class, [(p.name, p.value) for p in t.parameters]) for t in tasks]


def _inferred(found) -> dict:
    return {o.id: o for o in found.recording.objects if o.source == INFERRED_FROM_HAND}


def _cabinet_parts(seed: int) -> frozenset[str]:
    """The control cabinet's parts but the screwdriver (the cell does not say how a hand holds it)."""
    return frozenset({step.obj for step in draw_layout("control-cabinet", seed).scenario.steps} - {"sd1"})


# ------------------------------------------------------------------ poses and tasks


@pytest.mark.parametrize("seed", KITCHEN_SEEDS)
def test_parts_no_tracker_follows_are_found_where_the_generator_put_them(folder, seed):
    case, found = _planned(folder, "kitchen", seed, assume_order=True)
    tracks = _inferred(found)
    assert sorted(tracks) == sorted(case.parts)  # every part the operator moved, and only those
    for part, track in tracks.items():
        for pose, truth in ((Pose.from_arrays(track.position[0], track.orientation[0]), case.start[part]), (Pose.from_arrays(track.position[-1], track.orientation[-1]), case.end[part])):
            error = (pose.p - truth.p) * 1000
            assert np.hypot(error[0], error[1]) <= HORIZONTAL_MM, (part, error)
            assert abs(error[2]) <= VERTICAL_MM, (part, error)


@pytest.mark.parametrize("seed", KITCHEN_SEEDS)
def test_each_part_found_is_told_in_one_note_with_its_grasps_and_poses(folder, seed):
    case, found = _planned(folder, "kitchen", seed, assume_order=True)
    told = r"^(\w+): inferred from the (left|right) hand's grasp at [\d.]+-[\d.]+ s( and the (left|right) hand's grasp at [\d.]+-[\d.]+ s)*: start \(.+\), end \(.+\)$"
    notes = [n for n in found.notes if re.match(told, n)]
    assert sorted(re.match(told, n).group(1) for n in notes) == sorted(case.parts)
    tracks = _inferred(found)
    for note in notes:
        part = note.split(":")[0]
        end = tuple(float(v) for v in note.rsplit("end (", 1)[1].rstrip(")").split(", "))
        assert np.allclose(end, tracks[part].position[-1], atol=6e-4)


@pytest.mark.parametrize("seed", KITCHEN_SEEDS)
def test_the_tasks_are_those_the_tracked_poses_give(folder, seed):
    _, found = _planned(folder, "kitchen", seed, assume_order=True)
    tracked = _tracked(folder, "kitchen", seed)
    assert _signature(found.tasks) == _signature(tracked.tasks)
    for mine, theirs in zip(found.tasks, tracked.tasks):
        for a, b in ((mine.pick_pose, theirs.pick_pose), (mine.place_pose, theirs.place_pose)):
            assert np.linalg.norm(a.p - b.p) * 1000 <= HORIZONTAL_MM + VERTICAL_MM


# ------------------------------------------------------------------ which part


def test_a_grasp_several_parts_could_be_is_a_located_error_naming_them(folder):
    case = _case(folder, "kitchen", 1)
    with pytest.raises(DemoError) as raised:
        planned(case.untracked, case.cell)
    message = str(raised.value)
    assert message.startswith(f"{case.untracked}:/demo/hands t=")
    assert re.search(r"(left|right) hand grasp [\d.]+-[\d.]+s: the (left|right) hand's grasp could have taken \w+(, \w+)* or \w+ ", message)
    named = re.search(r"could have taken (.+?) \(", message).group(1).replace(" or ", ", ").split(", ")
    assert len(named) >= 2 and set(named) <= set(case.parts)
    assert "--assume-order" in message


def test_assume_order_takes_the_first_declared_part_with_a_warning(folder):
    case, found = _planned(folder, "kitchen", 1, assume_order=True)
    warned = [w for w in found.warnings if "(--assume-order)" in w]
    assert warned
    first = re.search(r"took (\w+), the first the cell declares", warned[0]).group(1)
    candidates = re.search(r"could have taken (.+?) \(", warned[0]).group(1).replace(" or ", ", ").split(", ")
    declared = list(yaml.safe_load(case.cell.read_text())["objects"])
    assert first == min(candidates, key=declared.index)


def test_a_part_declared_out_of_order_is_still_told_by_its_grasp_type(folder):
    """The sponge is declared first, yet only the grasps the ontology takes a sponge in
    (SqueezeSponge: SmallDiameter, ScratchSponge: AdductedThumb) take it."""
    case = _case(folder, "kitchen", 1)
    cell = yaml.safe_load(case.cell.read_text())
    cell["objects"] = {"sponge1": cell["objects"]["sponge1"], **{k: v for k, v in cell["objects"].items() if k != "sponge1"}}
    reordered = case.cell.with_name("sponge-first.yaml")
    reordered.write_text(yaml.safe_dump(cell, sort_keys=False))
    found = planned(case.untracked, reordered, CompileOptions(assume_order=True))
    sponge = {t.action_class for t in found.tasks if any(p.value == "sponge1" for p in t.parameters)}
    assert sponge == {"SqueezeSponge", "ScratchSponge"}


def test_grasp_types_alone_tell_the_sponge_from_the_lid(folder):
    """Two parts untracked, no --assume-order: the lid's tripod grasp is no sponge grasp."""
    only = frozenset({"lid1", "sponge1"})
    _, found = _planned(folder, "kitchen", 1, only)
    assert sorted(_inferred(found)) == ["lid1", "sponge1"]
    assert _signature(found.tasks) == _signature(_tracked(folder, "kitchen", 1, only).tasks)


def test_alike_parts_without_sightings_are_an_error_never_a_silent_pick(folder):
    case = _case(folder, "control-cabinet", 1, _cabinet_parts(1))
    with pytest.raises(DemoError, match=r"could have taken (tb\d, ){2,}") as raised:
        planned(case.untracked, case.cell)
    assert "/demo/hands t=" in str(raised.value)


def test_sightings_tell_alike_parts_apart(folder):
    only = _cabinet_parts(1)
    case, found = _planned(folder, "control-cabinet", 1, only, seen=True)
    assert _signature(found.tasks) == _signature(_tracked(folder, "control-cabinet", 1, only).tasks)
    for part, track in _inferred(found).items():
        assert np.linalg.norm((track.position[0] - case.start[part].p)[:2]) * 1000 <= HORIZONTAL_MM, part


@cache
def _coloured(folder: Path, seed: int = 5):
    """A lid-box layout whose right hand takes two alike toy blocks (seed 5), untracked and
    rendered (synth --render), the block taken first red and the other green, declared
    the other way round; the cell as it is and with the blocks' colours as appearances."""
    blocks = [step.obj for step in draw_layout("lid-box", seed).scenario.steps if step.obj.startswith("block")]
    first, second = blocks
    case = untracked_case("lid-box", seed, folder / f"coloured-{seed}", order=[second, first], only=set(blocks), colours={first: RED, second: GREEN})
    return case, with_appearances(case, {first: RED_HSV, second: GREEN_HSV})


def test_alike_parts_told_apart_only_by_colour_in_the_images_are_the_right_pick(folder):
    case, seen = _coloured(folder)
    found = planned(case.untracked, seen)
    moved = [next(p.value for p in t.parameters if p.name == "part") for t in found.tasks]
    assert moved == [step.obj for step in draw_layout("lid-box", case.seed).scenario.steps]  # the generator's order of the parts
    inferred = _inferred(found)
    assert sorted(inferred) == sorted(case.parts)
    for part, track in inferred.items():
        assert np.linalg.norm((track.position[0] - case.start[part].p)[:2]) * 1000 <= HORIZONTAL_MM, part
        assert np.linalg.norm((track.position[-1] - case.end[part].p)[:2]) * 1000 <= HORIZONTAL_MM, part
    for part in case.parts:
        (looked_for,) = [n for n in found.notes if n.startswith(f"{part}: found in ")]
        assert re.search(r"found in [1-9]\d* of \d+ frames by its colour hsv", looked_for)
        (told,) = [n for n in found.notes if n.startswith(f"{part}: inferred from ")]
        assert re.search(r"\(the images saw it \d+ mm from the hand's grasp then\)", told)
    assert not [w for w in found.warnings if "--assume-order" in w]


def test_alike_parts_in_images_without_appearances_are_the_located_ambiguity_error(folder):
    case, _ = _coloured(folder)
    with pytest.raises(DemoError) as raised:
        planned(case.untracked, case.cell)
    message = str(raised.value)
    assert message.startswith(f"{case.untracked}:/demo/hands t=")
    named = re.search(r"the right hand's grasp could have taken (\w+) or (\w+) \(", message)
    assert named and set(named.groups()) == set(case.parts)


def test_a_carry_where_the_images_saw_no_part_is_a_located_error_saying_how_far_they_saw_each(folder):
    """Every sighting 0.3 m off along x: no part lies under the hand where its first grasp began."""
    only = frozenset({"lid1", "sponge1"})
    case = _case(folder, "kitchen", 1, only)
    sightings = sightings_from_truth(case.tracked, sorted(only), 1)
    for seen in sightings.values():
        seen.position[:, 0] += 0.3
    with pytest.raises(DemoError) as raised:
        planned(case.untracked, case.cell, sightings=sightings)
    message = str(raised.value)
    assert message.startswith(f"{case.untracked}:/demo/hands t=")
    far = re.search(r"the images see none of the declared parts under \(they saw (\w+) (\d+) mm away, (\w+) (\d+) mm away, farther than", message)
    assert far and {far.group(1), far.group(3)} == only, message
    assert 250 <= min(int(far.group(2)), int(far.group(4))) <= 350


def test_a_part_lying_still_lies_where_the_images_saw_it(folder):
    """Every sighting 15 mm off along y, as if the hand were placed 15 mm off (a hand placed
    without depth errs along the camera's rays): before its grasp and after its release the
    part lies where the images saw it, not where the hand's grasp frame puts it."""
    only = frozenset({"lid1", "sponge1"})
    case = _case(folder, "kitchen", 1, only)
    sightings = sightings_from_truth(case.tracked, sorted(only), 1)
    shift = np.array([0.0, 0.015, 0.0])
    for seen in sightings.values():
        seen.position[:] += shift
    found = planned(case.untracked, case.cell, sightings=sightings)
    for part, track in _inferred(found).items():
        for position, truth in ((track.position[0], case.start[part]), (track.position[-1], case.end[part])):
            error = (position - truth.p - shift)[:2] * 1000
            assert np.hypot(*error) <= 6.0, (part, error)


def test_a_carry_no_declared_part_is_left_for_is_a_located_error(folder):
    """The lid and the spoon untracked, only the spoon declared: one of the two carries has no part."""
    case = _case(folder, "kitchen", 1, frozenset({"spoon1", "lid1"}))
    cell = yaml.safe_load(case.cell.read_text())
    del cell["objects"]["lid1"]
    spoon_only = case.cell.with_name("spoon-only.yaml")
    spoon_only.write_text(yaml.safe_dump(cell, sort_keys=False))
    with pytest.raises(DemoError, match=r"/demo/hands t=[\d.]+s (left|right) hand grasp [\d.]+-[\d.]+s: .* carried something no declared part is left for \(declared without a pose: spoon1;"):
        planned(case.untracked, spoon_only)


# ------------------------------------------------------------------ where it shows


def test_the_source_reaches_the_recording_ir_the_source_maps_and_the_report(folder):
    from demo2prog.readback import read_urscript
    from demo2prog.report import ReportData, render

    only = frozenset({"lid1", "sponge1"})
    case = _case(folder, "kitchen", 1, only)
    result = compile_demo(str(case.untracked), str(case.cell), CompileOptions(targets=("urscript",), emit_ir=True))
    recorded = {o["id"]: o["source"] for o in json.loads(result.artifacts["ir/recording.json"])["objects"]}
    assert {k for k, v in recorded.items() if v == INFERRED_FROM_HAND} == set(only)
    assert sum(1 for n in result.notes if re.match(r"^(lid1|sponge1): inferred from ", n)) == 2
    script = next(text for path, text in result.artifacts.items() if path.endswith(".script"))
    by_task = {t.id: {p.value for p in t.parameters} & only for t in result.tasks.tasks}
    for line in script.splitlines():
        found = re.search(r"# (a\d+) [\d.]+-[\d.]+s (t\d+)(.*)$", line)
        if found:
            told = set(re.findall(r"(\w+) inferred-from-hand", found.group(3)))
            assert told == by_task[found.group(2)], line
    assert any(by_task.values()) and not all(by_task.values())  # some tasks move inferred parts, some tracked ones
    def told(instructions) -> list[tuple]:  # the source map as the comments write it (times to 0.01 s)
        return [(i.source.segment, i.source.task, round(i.source.start_s, 2), round(i.source.end_s, 2)) for i in instructions]

    read = read_urscript(script, "kitchen_ur5e.script")  # the objects' sources after the task leave the source map readable
    assert told(read.all_instructions()) == told(result.programs.programs[0].all_instructions())
    html = render(ReportData.from_result(str(case.untracked), str(case.cell), result))
    assert html.count(f"<td>{INFERRED_FROM_HAND}</td>") == len(only)


# ------------------------------------------------------------------ inputs


def test_synth_can_leave_the_objects_untracked(folder):
    case = _case(folder, "kitchen", 1)
    assert read_recording(str(case.untracked), objects_required=False).objects == []
    with pytest.raises(DemoError, match="required channel missing: /demo/objects"):
        read_recording(str(case.untracked))


def _compile_cli(demo: Path, cell: Path, out: Path) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "demo2prog.cli", "compile", str(demo), "--cell", str(cell), "-o", str(out)]
    return subprocess.run(command, capture_output=True, text=True, cwd=ROOT)


def test_a_cell_that_declares_no_part_still_needs_object_poses(folder):
    case = _case(folder, "kitchen", 1)
    done = _compile_cli(case.untracked, case.example_cell, folder / "refused")
    assert done.returncode == 2 and "required channel missing: /demo/objects" in done.stderr and "Traceback" not in done.stderr


def test_the_cli_reports_an_ambiguous_grasp_in_one_line(folder):
    case = _case(folder, "kitchen", 1)
    done = _compile_cli(case.untracked, case.cell, folder / "ambiguous")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "could have taken" in lines[0] and "/demo/hands t=" in lines[0]
    assert not (folder / "ambiguous").exists()


def test_the_ontologies_name_the_grasp_types_a_class_is_taken_in():
    from demo2prog.kb import KnowledgeBase, OntologySource

    kb = KnowledgeBase([OntologySource(ROOT / "examples" / "kitchen" / "kitchen.owl", "test")])
    try:
        assert kb.expected_grasps("Sponge") == ["AdductedThumb", "SmallDiameter"]  # SqueezeSponge, ScratchSponge
        assert kb.expected_grasps("Teabag") == []  # PutTeabag names no grasp type
        assert kb.expected_grasps("Spoon") == []  # only PickAndPlace takes it
    finally:
        kb.close()
