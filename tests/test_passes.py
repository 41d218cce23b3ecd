"""Passes: each is pure, does what its name says, and keeps what must be kept."""

from __future__ import annotations

import copy
import re
from collections import Counter

import numpy as np
import pytest

from demo2prog.diagnostics import DemoError
from demo2prog.ir.program import CallRoutine, GripperOpen, LinearMove, Motion
from demo2prog.passes import PassContext, Pipeline, default_pipeline, target_in_world
from demo2prog.passes.batching import BatchPicks
from demo2prog.passes.cleanup import MergeRedundantMoves, SimplifyPaths
from demo2prog.passes.reorder import ReorderTasks, _travel, must_precede
from demo2prog.passes.split import SplitPrograms
from demo2prog.pipeline import CompileOptions, compile_demo

from conftest import CELL, DEMO, ROOT

NO_PASSES = ("check-cell-limits",)


@pytest.fixture(scope="module")
def raw():
    """The control-cabinet compile with only the limit check: the programs as lowering writes them."""
    return compile_demo(str(DEMO), str(CELL), CompileOptions(targets=("pddl",), passes=NO_PASSES))


@pytest.fixture(scope="module")
def context(raw):
    from demo2prog.cell import load_cell

    cell = load_cell(str(CELL))
    return PassContext(cell=cell, demo=str(DEMO), objects={o.id: o for o in raw.recording.objects})


def test_passes_do_not_change_their_input(raw, context):
    before = copy.deepcopy(raw.programs)
    for step in (MergeRedundantMoves(), SimplifyPaths(), SplitPrograms(max_instructions=20)):
        step.run(copy.deepcopy(raw.programs), context)
    assert raw.programs == before


def test_merge_moves_drops_a_second_opening_of_an_open_gripper(raw, context):
    ur = next(p for p in raw.programs.programs if p.robot == "ur5e")
    merged = next(p for p in MergeRedundantMoves().run(copy.deepcopy(raw.programs), context).programs if p.robot == "ur5e")
    before, after = _redundant_opens(ur.instructions), _redundant_opens(merged.instructions)
    assert before > 0 and after == 0
    dropped = Counter(map(repr, ur.instructions)) - Counter(map(repr, merged.instructions))
    assert sum(dropped.values()) == before and all(text.startswith("GripperOpen(") for text in dropped)
    assert _arm_path(merged) == _arm_path(ur)


def _redundant_opens(instructions) -> int:
    """Openings of a gripper already open to that width (the Robotiq of the example: another width is kept)."""
    count, opening = 0, None
    for instruction in instructions:
        if isinstance(instruction, GripperOpen):
            if opening is not None and abs(opening - instruction.width) < 1e-9:
                count += 1
            else:
                opening = instruction.width
        elif type(instruction).__name__ == "GripperClose":
            opening = None
    return count


def _arm_path(program) -> list[tuple]:
    """The sequence of places the arm goes to, without immediate repeats."""
    places = []
    for instruction in program.all_instructions():
        if isinstance(instruction, Motion) and hasattr(instruction, "target"):
            place = tuple(np.round(target_in_world(program, instruction.target).p, 9))
            if not places or places[-1] != place:
                places.append(place)
    return places


def test_simplify_paths_keeps_the_taught_path_within_tolerance():
    duplo = ROOT / "examples" / "duplo_tower"
    raw = compile_demo(str(duplo / "demo.mcap"), str(duplo / "cell.yaml"), CompileOptions(targets=("pddl",), passes=NO_PASSES))
    tolerance = 0.01  # coarser than the 4 mm lowering simplifies taught paths with
    simple = compile_demo(str(duplo / "demo.mcap"), str(duplo / "cell.yaml"), CompileOptions(targets=("pddl",), passes=("simplify-paths", "check-cell-limits"), pass_options={"simplify-paths": {"tolerance": str(tolerance)}}))
    before, after = raw.programs.programs[0], simple.programs.programs[0]
    moves = lambda p: [i for i in p.instructions if isinstance(i, LinearMove)]  # noqa: E731
    assert len(moves(after)) < len(moves(before))
    kept = np.array([target_in_world(after, m.target).p for m in moves(after)])
    for move in moves(before):  # every dropped target lies within tolerance of the simplified polyline
        point = target_in_world(before, move.target).p
        assert min(_distance_to_polyline(point, kept[k : k + 2]) for k in range(len(kept) - 1)) <= tolerance + 1e-6


def _distance_to_polyline(point, segment) -> float:
    a, b = segment
    t = np.clip(np.dot(point - a, b - a) / max(np.dot(b - a, b - a), 1e-18), 0, 1)
    return float(np.linalg.norm(point - (a + t * (b - a))))


def test_split_programs_cuts_at_task_boundaries_and_runs_the_same(raw, context):
    split = SplitPrograms(max_instructions=30).run(copy.deepcopy(raw.programs), context)
    for original, cut in zip(raw.programs.programs, split.programs):
        assert cut.all_instructions() == original.instructions
        if len(original.instructions) > 30:
            assert cut.routines and all(isinstance(i, CallRoutine) for i in cut.instructions)
            starts = [r.instructions[0].source.task for r in cut.routines]
            ends = [r.instructions[-1].source.task for r in cut.routines]
            assert all(a != b for a, b in zip(ends, starts[1:]))  # no task cut in two


def test_reorder_shortens_travel_and_keeps_every_precedence(raw, context):
    tasks = raw.tasks
    reordered = ReorderTasks().run(copy.deepcopy(tasks), context)
    assert sorted(t.id for t in reordered.tasks) == sorted(t.id for t in tasks.tasks)
    assert _travel(reordered.tasks) <= _travel(tasks.tasks)
    position = {t.id: k for k, t in enumerate(reordered.tasks)}
    for i, a in enumerate(tasks.tasks):
        for b in tasks.tasks[i + 1 :]:
            if must_precede(a, b):
                assert position[a.id] < position[b.id], (a.id, b.id)
    # robots still take turns where they did
    assert [t.robot for t in reordered.tasks] == [t.robot for t in tasks.tasks]


def test_a_marker_strip_waits_for_its_terminal_block(raw):
    by_part = {t.parameter("part"): t for t in raw.tasks.tasks if t.parameter("part")}
    assert must_precede(by_part["tb3"], by_part["mk1"])
    assert not must_precede(by_part["tb7"], by_part["cv1"])


def test_two_grippers_take_two_parts_before_placing(tmp_path):
    cell = tmp_path / "cell.yaml"
    text = CELL.read_text().replace("end_effectors: [gripper]", "end_effectors: [gripper, gripper2]")
    text = text.replace("end_effectors:\n  gripper:", """end_effectors:
  gripper2:
    class: ParallelGripper
    skills: [Grasp, Release, PickAndPlace, InsertTerminalBlock]
    tcp: {position: [0.06, 0, 0.174]}
    mass: 0.5
    max_width: 0.05
    force: 40
    signals: {close: {output: 5}, open: {output: 6}}
  gripper:""")
    cell.write_text(text)
    result = compile_demo(str(DEMO), str(cell), CompileOptions(targets=("urscript",)))
    batches = {}
    for task in result.tasks.tasks:
        if task.batch:
            batches.setdefault(task.batch, []).append(task)
    assert batches and all(len(group) == 2 for group in batches.values())
    for group in batches.values():
        assert len({t.device for t in group}) == 2
        assert not must_precede(group[0], group[1])
    # in the program: both parts taken (two closes) before the first of them is placed
    ur = next(p for p in result.programs.programs if p.robot == "ur5e")
    first = next(iter(batches.values()))
    ops = [(type(i).__name__, i.source.task) for i in ur.instructions if type(i).__name__ in ("GripperClose", "GripperOpen")]
    closes = [k for k, (op, task) in enumerate(ops) if op == "GripperClose" and task in {t.id for t in first}]
    first_place = min(k for k, (op, task) in enumerate(ops) if op == "GripperOpen" and task == first[0].id and k > closes[0])
    assert len(closes) == 2 and closes[1] < first_place


def test_batching_needs_two_grippers(raw, context):
    assert all(t.batch is None for t in BatchPicks().run(copy.deepcopy(raw.tasks), context).tasks)


def test_pipeline_options_are_checked():
    with pytest.raises(DemoError, match="unknown pass 'nope'"):
        Pipeline.build(["nope"])
    with pytest.raises(DemoError, match="has no option 'speed'"):
        Pipeline.build(default_pipeline(), {"simplify-paths": {"speed": "1"}})
    with pytest.raises(DemoError, match="'fast' is not a valid float"):
        Pipeline.build(default_pipeline(), {"simplify-paths": {"tolerance": "fast"}})


def test_print_after_lists_the_ir(raw):
    seen = []
    compile_demo(str(DEMO), str(CELL), CompileOptions(targets=("pddl",), print_after=("merge-moves", "batch-picks"), printer=lambda name, ir: seen.append((name, ir))))
    from demo2prog.ir.listing import listing

    assert [name for name, _ in seen] == ["batch-picks", "merge-moves"]
    text = listing(seen[1][1])
    assert re.search(r"^program control-cabinet_ur5e \(ur5e, ur\)$", text, re.M)
    assert re.search(r"^  JointMove target=t03_pick_above tool=tool_gripper .*; a03 t03$", text, re.M)
