"""Kinesthetic teaching: via points, motion types, reference frames, actions, paths."""

from __future__ import annotations

import numpy as np
import pytest

from demo2prog.paths import MovementPrimitive, simplify
from demo2prog.pipeline import CompileOptions, compile_demo

from conftest import ROOT

DUPLO = ROOT / "examples" / "duplo_tower"


@pytest.fixture(scope="module")
def duplo():
    return compile_demo(str(DUPLO / "demo.mcap"), str(DUPLO / "cell.yaml"), CompileOptions(emit_ir=True))


def test_rdp_keeps_the_corners():
    points = np.array([[0, 0, 0], [1, 0.001, 0], [2, 0, 0], [2, 1, 0], [2, 2, 0.002]], dtype=float)
    assert simplify(points, 0.01).tolist() == [0, 2, 4]
    assert simplify(points, 0.0001).tolist() == [0, 1, 2, 3, 4]


def test_dmp_reproduces_and_follows_a_new_goal():
    t = np.linspace(0, 2, 401)
    s = t / 2
    blend = s**3 * (10 - 15 * s + 6 * s**2)
    path = np.stack([0.3 * blend, 0.1 * np.sin(np.pi * blend), 0.05 * blend**2], axis=1)
    primitive = MovementPrimitive.fit(t, path)
    same = primitive.rollout(path[0], path[-1], steps=400)
    assert np.abs(same[: len(path)] - path).max() < 0.003
    goal = path[-1] + [0.05, 0.02, 0.01]
    moved = primitive.rollout(path[0], goal)
    assert np.linalg.norm(moved[-1] - goal) < 0.002
    assert moved[:, 1].max() > 0.09  # the bump on the way is kept


def test_actions_and_classes_from_the_robot_alone(duplo):
    assert [(a.owl_class, a.action.pick_object, a.action.place_object) for a in duplo.actions.actions] == [
        ("StackDuplo", "b1", "b0"),
        ("StackDuplo", "b2", "b1"),
        ("StackDuplo", "b3", "b2"),
    ]
    assert duplo.features.tcp is not None and not duplo.features.hands


def test_via_points_motion_types_and_references(duplo):
    via = [v for a in duplo.segments.actions for v in a.taught]
    assert {v.motion for v in via} == {"joint", "linear", "free"}
    closing = [v for v in via if v.gripper == "close"]
    assert [v.reference for v in closing] == ["b1", "b2", "b3"]  # the grasp is relative to the part
    for v in via:
        if v.motion == "free":
            assert v.path and v.primitive is not None
    # straight down onto each brick: linear
    for action in duplo.segments.actions:
        close = next(k for k, v in enumerate(action.taught) if v.gripper == "close")
        assert action.taught[close].motion == "linear"


def test_program_reproduces_the_taught_points(duplo):
    from demo2prog.passes import target_in_world

    program = duplo.programs.programs[0]
    first = duplo.segments.actions[0].taught[0]
    target = program.target(f"{duplo.tasks.tasks[0].id}_via_1")
    assert target_in_world(program, target.name).p == pytest.approx(first.tcp.p, abs=1e-6)
    assert target.joints == pytest.approx(first.joints)


def test_dmp_paths_follow_a_moved_fixture(tmp_path):
    cell = (DUPLO / "cell.yaml").read_text().replace("speeds: {transfer", "free_paths: dmp\n    speeds: {transfer")
    cell += "\nobjects:\n  b0: {class: Duplo2x2, pose: {position: [0.52, 0.17, 0.0196]}}\n"
    path = tmp_path / "cell.yaml"
    path.write_text(cell)
    # The rollout as lowering writes it, before simplify-paths thins it out.
    result = compile_demo(str(DUPLO / "demo.mcap"), str(path), CompileOptions(targets=("urscript",), passes=("check-cell-limits",)))
    from demo2prog.passes import target_in_world

    program = result.programs.programs[0]
    first = result.tasks.tasks[0]
    onto = next(k for k, v in enumerate(first.taught, 1) if v.reference == "b0" and v.motion == "free")
    goal = target_in_world(program, f"{first.id}_via_{onto}").p
    assert goal[1] == pytest.approx(first.taught[onto - 1].tcp.p[1] + 0.05, abs=1e-6)  # moved with b0
    steps = [t for t in program.targets if t.name.startswith(f"{first.id}_via_{onto}_path_")]
    assert steps and np.linalg.norm(target_in_world(program, steps[-1].name).p - goal) < 0.05
