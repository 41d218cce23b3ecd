"""The cell's collision model (collision/world.py) and the motion planner (collision/planner.py):
what touches what within which clearance, the tool on its own, planned detours that are
collision-free and the same in every process; and the grasp alternatives lowering tries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT

from demo2prog.ir.geometry import Pose, quat_from_rpy

CABINET_CELL = ROOT / "examples" / "control_cabinet" / "cell.yaml"
START = np.radians([-40.0, -100.0, 100.0, -90.0, -90.0, 0.0])
GOAL = np.radians([40.0, -100.0, 100.0, -90.0, -90.0, 0.0])


@pytest.fixture(scope="module")
def cell():
    from demo2prog.cell import load_cell

    return load_cell(str(CABINET_CELL))


@pytest.fixture(scope="module")
def post_world(cell):
    """The cabinet cell with a post where the UR5e's flange is halfway from START to GOAL."""
    from demo2prog.collision.world import ObjectShape, World
    from demo2prog.robots import load_robot

    model = load_robot(str(cell.robot("ur5e").urdf))
    middle = model.flange_pose((START + GOAL) / 2).p
    world = World(cell, {"post": ObjectShape(Pose((middle[0], middle[1], middle[2] / 2)), (0.1, 0.1, middle[2] + 0.1))})
    yield world, model
    world.close()


def _validity(world, clearance):
    robot = world.robot("ur5e")

    def valid(q: np.ndarray) -> bool:
        world.set_joints(robot, q)
        return world.contact(robot, set(), clearance) is None

    return valid


def test_contacts_follow_the_clearance(post_world):
    """Through the post the arm collides for both the validator and a compile; near it, a
    compile (which keeps 3 mm for the arm) sees what the validator tolerates."""
    from demo2prog.collision.world import COMPILED, VALIDATION

    world, _ = post_world
    robot = world.robot("ur5e")
    world.set_joints(robot, (START + GOAL) / 2)
    hit = world.contact(robot, set(), VALIDATION)
    assert hit is not None and "'post'" in hit.other and hit.distance < -0.001
    world.set_joints(robot, START)
    assert world.contact(robot, set(), VALIDATION) is None and world.contact(robot, set(), COMPILED) is None
    world.set_joints(robot, np.array(robot.robot.home))


def test_a_planned_detour_is_collision_free_and_the_same_in_every_process(post_world):
    """RRT-Connect round the post: every state along the planned joint lines is clear with
    the planner's clearance; planning again, after other plans in this process, gives the
    same via points (each query seeds OMPL afresh in a forked child)."""
    from demo2prog.collision.planner import JOINT_STEP, plan
    from demo2prog.collision.world import COMPILED, PLANNED
    from demo2prog.robots.ik import joint_limits

    world, model = post_world
    lower, upper = joint_limits(model)
    straight = [START + (GOAL - START) * k / 80 for k in range(81)]
    assert not all(_validity(world, COMPILED)(q) for q in straight)  # the straight joint line hits the post
    found = plan(_validity(world, PLANNED), START, GOAL, lower, upper)
    assert found is not None and len(found.waypoints) >= 3
    assert np.allclose(found.waypoints[0], START) and np.allclose(found.waypoints[-1], GOAL)
    clear = _validity(world, COMPILED)
    for a, b in zip(found.waypoints[:-1], found.waypoints[1:]):
        steps = max(1, math.ceil(float(np.abs(b - a).max()) / JOINT_STEP))
        assert all(clear(a + (b - a) * k / steps) for k in range(steps + 1))
    plan(_validity(world, PLANNED), GOAL, START, lower, upper)  # the process's generator moves on
    again = plan(_validity(world, PLANNED), START, GOAL, lower, upper)
    assert np.array_equal(again.waypoints, found.waypoints)


def test_the_tool_on_its_own_sees_the_neighbours(cell):
    """A probe of the gripper at a TCP pose: fingers opened onto a neighbour hit it, opened
    wide enough to pass outside it they do not; the part taken is allowed."""
    from demo2prog.collision.world import COMPILED, ObjectShape, World

    block = (0.045, 0.0062, 0.04)
    objects = {"tb1": ObjectShape(Pose((0.5, -0.0085, 0.04)), block), "tb2": ObjectShape(Pose((0.5, 0.0, 0.04)), block)}
    across_the_rail = Pose((0.5, 0.0, 0.048), tuple(quat_from_rpy(math.pi, 0.0, math.pi / 2)))  # closing along the rail
    with World(cell, objects) as world:
        narrow = world.probe("gripper", across_the_rail, 0.0102, {"tb2"}, COMPILED.tool)
        assert narrow is not None and "'tb1'" in str(narrow)
        assert world.probe("gripper", across_the_rail, 0.085, {"tb2"}, COMPILED.tool) is None
        along = Pose((0.5, 0.0, 0.048), tuple(quat_from_rpy(math.pi, 0.0, 0.0)))  # closing across the rail: the blocks' ends
        assert world.probe("gripper", along, 0.049, {"tb2"}, COMPILED.tool) is None


def test_grasp_alternatives_follow_the_part_and_the_cell():
    from demo2prog.cell import GraspSpec, ObjectSpec
    from demo2prog.lowering.grasps import alternatives, symmetry, turn_degrees

    grasp = GraspSpec(Pose((0.0, 0.0, 0.008), tuple(quat_from_rpy(math.pi, 0.0, 0.0))), 0.06, 0.045)
    block = ObjectSpec(size=(0.045, 0.0062, 0.04), grasp=grasp)
    cube = ObjectSpec(size=(0.04, 0.04, 0.04), grasp=grasp)
    assert symmetry(block) == 2 and [turn_degrees(block, g) for g in alternatives(block)] == [0.0, 180.0]
    assert symmetry(cube) == 4 and [abs(turn_degrees(cube, g)) for g in alternatives(cube)] == [0.0, 90.0, 90.0, 180.0]
    declared = ObjectSpec(size=(0.045, 0.0062, 0.04), grasp=GraspSpec(grasp.offset, 0.06, 0.045, symmetry=1))
    assert alternatives(declared) == [declared.grasp]
    for turned in alternatives(cube):  # the TCP stays where it is, turned about its own z axis
        assert np.allclose(turned.offset.p, grasp.offset.p) and abs(turned.offset.matrix()[2, 2] - grasp.offset.matrix()[2, 2]) < 1e-9


def test_the_cell_reads_tool_dimensions_and_symmetry(tmp_path):
    from demo2prog.cell import load_cell
    from demo2prog.diagnostics import DemoError

    text = CABINET_CELL.read_text()
    text = text.replace("    max_width: 0.085\n", "    max_width: 0.085\n    fingers: {depth: 0.006}\n", 1)
    text = text.replace("    run_time: 1.5                   # s per screw\n", "    run_time: 1.5\n    bit: {length: 0.03, radius: 0.003}\n", 1)
    text = text.replace("approach: 0.06, width: 0.045}\n  GroundTerminalBlock:", "approach: 0.06, width: 0.045, symmetry: 4}\n  GroundTerminalBlock:", 1)
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    cell = load_cell(str(path))
    assert cell.end_effector("gripper").fingers.depth == 0.006 and cell.end_effector("gripper").fingers.thickness == 0.008
    assert (cell.end_effector("spindle").bit.length, cell.end_effector("spindle").bit.radius) == (0.03, 0.003)
    assert cell.class_specs["TerminalBlock"].grasp.symmetry == 4
    path.write_text(text.replace("symmetry: 4", "symmetry: 2.5"))
    with pytest.raises(DemoError, match="grasp 'symmetry' is a whole number"):
        load_cell(str(path))
    path.write_text(text.replace("fingers: {depth: 0.006}", "fingers: {dpeth: 0.006}"))
    with pytest.raises(DemoError, match="unknown field 'dpeth' under 'fingers'"):
        load_cell(str(path))
