"""Task construction through skills, and expansion into robot programs."""

from __future__ import annotations

import re

import pytest

from demo2prog.diagnostics import DemoError
from demo2prog.ir.program import AwaitTurn, HandOver, JointMove, LinearMove
from demo2prog.passes import target_in_world
from demo2prog.pipeline import CompileOptions, compile_demo

from conftest import CELL, DEMO


def test_tasks_reuse_action_parameters_and_match_devices(compiled):
    by_action = {t.action_id: t for t in compiled.tasks.tasks}
    classes = {a.action.id: a.owl_class for a in compiled.actions.actions}
    assert len(by_action) == 15
    for action in compiled.segments.actions:
        task = by_action[action.id]
        if classes[action.id] == "InsertTerminalBlock":
            assert (task.task_type, task.robot, task.device, task.motion_pattern) == ("InsertTerminalBlockTask", "ur5e", "gripper", "PickInsert")
            assert task.parameter("part") == action.pick_object and task.parameter("destination") == action.place_object
        elif classes[action.id] == "ScrewTighten":
            assert (task.task_type, task.robot, task.device) == ("ScrewTightenTask", "irb120", "spindle")
            assert task.parameter("target") == action.acts_on[0]
        else:
            assert task.task_type == "PickAndPlaceTask" and task.robot == "ur5e"


def test_final_state_is_the_demonstrated_one(compiled):
    final = {(f.predicate, *f.arguments) for f in compiled.tasks.final_state}
    assert ("on", "tb1", "rail1") in final and ("on", "mk1", "tb3") in final
    assert ("applied", "ScrewTightenSkill", "s3") in final
    initial = {(f.predicate, *f.arguments) for f in compiled.tasks.initial_state}
    assert ("on", "tb1", "tray_blocks") in initial


def test_place_targets_put_the_part_where_the_operator_did(compiled):
    """TCP at the place target = demonstrated place pose ∘ the cell's grasp offset."""
    ur = next(p for p in compiled.programs.programs if p.robot == "ur5e")
    task = next(t for t in compiled.tasks.tasks if t.parameter("part") == "tb4")
    from demo2prog.cell import load_cell

    grasp = load_cell(str(CELL)).class_specs["TerminalBlock"].grasp
    expected = task.place_pose.compose(grasp.offset)
    actual = target_in_world(ur, f"{task.id}_place")
    assert actual.p == pytest.approx(expected.p, abs=1e-6)


def test_robots_take_turns(compiled):
    ur, irb = (next(p for p in compiled.programs.programs if p.robot == r) for r in ("ur5e", "irb120"))
    given = [i.count for i in irb.instructions if isinstance(i, HandOver)] + [i.count for i in ur.instructions if isinstance(i, HandOver)]
    awaited = [i.count for i in ur.instructions if isinstance(i, AwaitTurn)] + [i.count for i in irb.instructions if isinstance(i, AwaitTurn)]
    assert sorted(given) == sorted(awaited) == [1, 1, 2]  # irb120 -> ur5e -> irb120 -> ur5e
    first = next(i for i in ur.instructions if isinstance(i, (JointMove, LinearMove, AwaitTurn)))
    assert isinstance(first, AwaitTurn)  # the UR waits until the screws are done


def test_every_instruction_maps_back_to_the_demonstration(compiled):
    spans = {a.id: a for a in compiled.segments.actions}
    start = compiled.recording.start_ns
    for program in compiled.programs.programs:
        for instruction in program.instructions:
            source = instruction.source
            action = spans[source.segment]
            assert source.start_s == pytest.approx((action.start_ns - start) / 1e9, abs=1e-3)


def test_workspace_limit_is_enforced(tmp_path):
    """Every part lies in the UR5e's box, so it is given the tasks; its approach and
    transfer targets above them do not."""
    text = CELL.read_text().replace("workspace: {min: [-0.1, -0.6, 0.0], max: [0.85, 0.6, 0.6]}", "workspace: {min: [-0.1, -0.6, 0.0], max: [0.85, 0.6, 0.09]}")
    cell = tmp_path / "cell.yaml"
    cell.write_text(text)
    with pytest.raises(DemoError) as error:
        compile_demo(str(DEMO), str(cell), CompileOptions(targets=("pddl",)))
    message = str(error.value)
    assert re.match(r".*demo\.mcap:a\d\d [\d.]+-[\d.]+s: target t\d\d_\w+ of robot 'ur5e' at \(.*\) m is outside its workspace \(z = 0\.\d+ > max 0\.09\)", message)


def test_speed_above_the_limit_is_rejected_with_its_line(tmp_path):
    text = CELL.read_text().replace("speeds: {transfer: 1.0,", "speeds: {transfer: 1.2,")
    cell = tmp_path / "cell.yaml"
    cell.write_text(text)
    with pytest.raises(DemoError) as error:
        compile_demo(str(DEMO), str(cell), CompileOptions(targets=("pddl",)))
    assert re.search(r"cell\.yaml:\d+:\d+: robot 'ur5e': speed 'transfer' 1\.2 m/s is above the cell's max_tcp_speed 1\.0 m/s", str(error.value))


def test_skill_nobody_offers_falls_back_to_pick_and_place(tmp_path):
    text = CELL.read_text().replace("skills: [Grasp, Release, PickAndPlace, InsertTerminalBlock]", "skills: [Grasp, Release, PickAndPlace]")
    cell = tmp_path / "cell.yaml"
    cell.write_text(text)
    result = compile_demo(str(DEMO), str(cell), CompileOptions(targets=("pddl",)))
    inserts = [t for t in result.tasks.tasks if t.action_class == "InsertTerminalBlock"]
    assert inserts and all(t.task_type == "PickAndPlaceTask" for t in inserts)
    assert any("no device of the cell offers InsertTerminalBlockSkill" in w for w in result.warnings)


def _classified(*actions):
    from demo2prog.ir.actions import ClassifiedAction, ClassifiedActions

    return ClassifiedActions("x", 0, "hermit", [], [ClassifiedAction(a, "PickAndPlace", [], a.id) for a in actions])


def _moved(action_id: str, part: str, support: str | None, place: str | None):
    from demo2prog.ir.geometry import Pose
    from demo2prog.ir.segments import CompositeAction

    return CompositeAction(action_id, "right", 0, 1, [], "Tripod", part, support, place, [], Pose(), Pose(), Pose())


def test_world_states_with_objects_on_the_table():
    """An object picked from the table starts on it, one put down on it ends there, and an
    object moved twice keeps its first support and its last place."""
    from demo2prog.lowering.tasks import _unsupported_starts, world_states

    classified = _classified(
        _moved("a1", "spoon", "table", "tray"),
        _moved("a2", "cup", "tray", "table"),
        _moved("a3", "cup", "table", "mug"),
    )
    initial, final = world_states(classified, [])
    as_set = lambda facts: {(f.predicate, *f.arguments) for f in facts}  # noqa: E731
    assert as_set(initial) == {("on", "spoon", "table"), ("on", "cup", "tray")}
    assert as_set(final) == {("on", "spoon", "tray"), ("on", "cup", "mug")}
    assert _unsupported_starts(initial, final) == []


def test_an_object_picked_from_nothing_known_is_warned_about():
    from demo2prog.lowering.tasks import _unsupported_starts, world_states

    initial, final = world_states(_classified(_moved("a1", "lamp", None, "shelf")), [])
    assert initial == [] and [f.arguments for f in final] == [["lamp", "shelf"]]
    (warning,) = _unsupported_starts(initial, final)
    assert warning.startswith("lamp: picked up from nothing known") and "shelf" in warning
