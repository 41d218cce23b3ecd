"""The robot program stage: joints and configurations for every target, speed data
within the arm's limits, and cycle times against the time-optimal bound."""

from __future__ import annotations

import re

import numpy as np
import pytest

from demo2prog.diagnostics import DemoError
from demo2prog.ir.program import JointMove, LinearMove
from demo2prog.pipeline import CompileOptions, compile_demo
from demo2prog.robots import ik, load_robot
from demo2prog.robots.dynamics import joint_dynamics
from demo2prog import timing

from conftest import CELL, DEMO, GOLDEN_EXAMPLES, ROOT


@pytest.fixture(scope="module")
def results():
    return {name: compile_demo(str(ROOT / "examples" / name / "demo.mcap"), str(ROOT / "examples" / name / "cell.yaml"), CompileOptions(targets=("pddl",))) for name in GOLDEN_EXAMPLES}


def _models(name: str):
    from demo2prog.cell import load_cell

    cell = load_cell(str(ROOT / "examples" / name / "cell.yaml"))
    return cell, {r.id: load_robot(str(r.urdf)) for r in cell.robots}


@pytest.mark.parametrize("name", GOLDEN_EXAMPLES)
def test_every_target_has_joints_that_reach_it_in_one_configuration(results, name):
    result = results[name]
    cell, models = _models(name)
    for program in result.programs.programs:
        model = models[program.robot]
        tools = {name: i.tool for i in program.all_instructions() for name in (getattr(i, "target", None), getattr(i, "via", None)) if name}
        configurations = set()
        for target in program.targets:
            assert target.joints is not None and target.config is not None, target.name
            q = np.array(target.joints)
            if program.wobj(target.wobj).moved_by:
                continue  # in the other arm's flange: tests/test_dual_arm.py checks it there
            tcp = program.tool(tools[target.name]).tcp
            reached = model.flange_pose(q).compose(tcp)
            wanted = program.wobj(target.wobj).pose.compose(target.pose)
            assert np.linalg.norm(reached.p - wanted.p) < 1e-5, target.name
            assert abs(abs(float(np.dot(reached.orientation, wanted.orientation))) - 1) < 1e-6
            assert target.config == ik.abb_confdata(model, q)
            configurations.add(str(ik.configuration(model, q)))
        assert len(configurations) == 1, (program.name, configurations)


@pytest.mark.parametrize("name", GOLDEN_EXAMPLES)
def test_cycle_time_is_near_the_bound_and_no_longer_than_the_operator(results, name):
    result = results[name]
    human = (result.recording.end_ns - result.recording.start_ns) / 1e9
    cycle, bound = result.programs.cycle_time, result.programs.optimal_cycle_time
    assert bound <= cycle <= 1.10 * bound
    assert cycle <= human
    for program in result.programs.programs:
        t = program.timing
        assert program.cycle_time == pytest.approx(t.motion + t.dwell + t.waiting, abs=0.01)


def test_speed_data_stay_within_the_cell_and_the_arm(results):
    result = results["control_cabinet"]
    cell, models = _models("control_cabinet")
    for program in result.programs.programs:
        robot = cell.robot(program.robot)
        model = models[program.robot]
        for i in program.all_instructions():
            if isinstance(i, LinearMove):
                assert i.tcp_speed <= max(robot.speeds.approach, robot.speeds.transfer) + 1e-9
            if isinstance(i, JointMove):
                assert i.joint_speed <= robot.speeds.joint + 1e-9
                assert i.joint_speed <= float(model.velocity.max()) + 1e-9


def test_joint_limits_from_the_cell_are_enforced(tmp_path):
    cell = tmp_path / "cell.yaml"
    text = CELL.read_text().replace("      max_tcp_speed: 1.0            # m/s", "      max_tcp_speed: 1.0            # m/s\n      joints_deg: {min: [-20, -360, -360, -360, -360, -360], max: [20, 360, 360, 360, 360, 360]}")
    cell.write_text(text)
    with pytest.raises(DemoError) as error:
        compile_demo(str(DEMO), str(cell), CompileOptions(targets=("pddl",)))
    assert re.search(
        r"demo\.mcap:a\d\d [\d.]+-[\d.]+s: no robot of the cell can make task t\d\d \(\w+\): ur5e: target t\d\d_\w+ of robot 'ur5e', its TCP at \([-\d., ]+\) m, [\d.]+ m from the base's axis, cannot be reached \((outside joint limits|out of reach)\)",
        str(error.value),
    )


def test_cell_accelerations_override_the_model():
    acceleration, jerk = joint_dynamics("ur5e", 6, (1.0,), None)
    assert np.allclose(acceleration, 1.0) and np.allclose(jerk, np.radians(9600))
    with pytest.raises(ValueError, match="3 values for a robot with 6 joints"):
        joint_dynamics("ur5e", 6, (1.0, 2.0, 3.0), None)


def test_cell_accelerations_for_another_arm_are_a_diagnostic(tmp_path):
    cell = tmp_path / "cell.yaml"
    text = CELL.read_text().replace("      max_tcp_speed: 1.0            # m/s", "      max_tcp_speed: 1.0            # m/s\n      joint_acceleration_deg: [100, 100]")
    cell.write_text(text)
    with pytest.raises(DemoError) as error:
        compile_demo(str(DEMO), str(cell), CompileOptions(targets=("pddl",)))
    assert re.fullmatch(r"\S*cell\.yaml:\d+: robot 'ur5e': joint_acceleration_deg and joint_jerk_deg take one value or one per joint \(2 values for a robot with 6 joints\)", str(error.value))


def test_slower_arm_means_a_longer_cycle(tmp_path):
    cell = tmp_path / "cell.yaml"
    text = CELL.read_text().replace("      max_tcp_speed: 1.0            # m/s", "      max_tcp_speed: 1.0            # m/s\n      joint_acceleration_deg: 60")
    cell.write_text(text)
    slow = compile_demo(str(DEMO), str(cell), CompileOptions(targets=("pddl",)))
    fast = compile_demo(str(DEMO), str(CELL), CompileOptions(targets=("pddl",)))
    ur = lambda r: next(p for p in r.programs.programs if p.robot == "ur5e")  # noqa: E731
    assert ur(slow).timing.motion > ur(fast).timing.motion
    moves = [i for i in ur(slow).instructions if isinstance(i, JointMove)]
    assert all(i.acceleration <= np.radians(60) + 1e-6 for i in moves)


def test_joint_speed_caps_bound_each_interval():
    """A straight 2-rad joint line, the second half capped at 0.2 rad/s: TOPP-RA takes at
    least the capped half's length at the cap."""
    limits = timing.JointLimits(np.full(6, 2.0), np.full(6, 50.0), np.full(6, 1000.0))
    direction = np.array([1.0, 0, 0, 0, 0, 0])
    waypoints = np.linspace(0, 2.0, 21)[:, None] * direction
    caps = np.where(np.arange(20) < 10, np.inf, 0.2)
    capped = timing.time_optimal(waypoints, limits, joint_speed_caps=caps, grid_points=400)
    free = timing.time_optimal(waypoints, limits, grid_points=400)
    assert capped.duration >= 1.0 / 0.2
    assert capped.duration < 1.0 / 0.2 + 1.0 / 2.0 + 0.2  # the free half at full speed, ramps short
    assert free.duration < 1.5
    t, q, qd, _ = capped.sample(0.001)
    assert np.all(np.abs(qd[q[:, 0] > 1.0 + 1e-3, 0]) <= 0.2 * 1.01)
