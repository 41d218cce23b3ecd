"""Free space around grasps (lowering/clearance.py): the fingers open no wider than the
neighbours allow, stand-offs clear container rims, a grasp that does not fit between the
neighbours is a diagnostic."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import ROOT

from demo2prog.ir.program import GripperOpen, JointMove, LinearMove
from demo2prog.passes import target_in_world

CABINET = ROOT / "examples" / "control_cabinet"
KITCHEN = ROOT / "examples" / "kitchen"


def _compile(example):
    from demo2prog.pipeline import CompileOptions, compile_demo

    return compile_demo(str(example / "demo.mcap"), str(example / "cell.yaml"), CompileOptions(targets=("pddl",)))


@pytest.fixture(scope="module")
def cabinet():
    return _compile(CABINET)


def _opens(program, task):
    return [i.width for i in program.all_instructions() if isinstance(i, GripperOpen) and i.source.task == task]


def test_the_fingers_open_between_the_neighbours_in_the_tray(cabinet):
    """tb2 lies 60 mm from tb6 in the tray: 45 mm across the fingers leaves 15 mm, so the
    8 mm fingers open to less than the part's width + 20 mm, but more than the width + 4 mm."""
    ur = next(p for p in cabinet.programs.programs if p.robot == "ur5e")
    task = next(t for t in cabinet.tasks.tasks if t.parameter("part") == "tb2")
    pick, place = _opens(ur, task.id)
    centres = {o.id: o.pose_at(task.start_ns).p for o in cabinet.recording.objects}
    gap = abs(centres["tb6"][0] - centres["tb2"][0]) - 0.045  # along the closing axis (the block's length)
    assert 0.045 + 0.004 <= pick and pick / 2 + 0.008 <= 0.045 / 2 + gap
    assert pick < place <= 0.045 + 0.02  # on the rail nothing is beside the fingers


def test_a_stand_off_over_a_mug_clears_its_rim():
    result = _compile(KITCHEN)
    program = result.programs.programs[0]
    task = next(t for t in result.tasks.tasks if t.parameter("destination") == "mug1")
    mug = next(o for o in result.recording.objects if o.id == "mug1").pose_at(task.end_ns).p
    rim = mug[2] + 0.05  # the mug is 0.10 m tall
    moves = [i for i in program.all_instructions() if isinstance(i, (JointMove, LinearMove)) and i.source.task == task.id]
    above = next(i for i in moves if i.target == f"{task.id}_place_above")
    tcp = target_in_world(program, above.target).p  # the finger tips and the teabag hang no lower than the TCP here
    assert tcp[2] - 0.005 > rim + 0.02


def test_a_grasp_that_does_not_fit_between_the_neighbours_is_a_diagnostic(tmp_path):
    """Gripped across its 6.2 mm thickness, a block put onto the rail 8.5 mm from the one
    before leaves no room for 8 mm fingers: the fingers holding it would come down through
    the neighbour. One line naming the cell and the segment, exit 2, nothing written."""
    text = (CABINET / "cell.yaml").read_text()
    cell = tmp_path / "cell.yaml"
    cell.write_text(text.replace("rpy_deg: [180, 0, 0]}, approach: 0.06, width: 0.045}", "rpy_deg: [180, 0, 90]}, approach: 0.06, width: 0.0062}", 1))
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "demo2prog.cli", "compile", str(CABINET / "demo.mcap"), "--cell", str(cell), "-o", str(out)],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{cell}:a" in lines[0] and "letting go of" in lines[0]
    assert "the fingers holding it come down onto the place through something: tool 'gripper' hits 'tb" in lines[0]
    assert not out.exists()
    assert float(lines[0].split("(")[-1].split(" mm deep")[0]) > 0


def test_the_width_across_the_fingers_is_the_box_or_the_grasped_feature():
    import numpy as np

    from demo2prog.cell import GraspSpec, ObjectSpec
    from demo2prog.ir.geometry import Pose
    from demo2prog.lowering.motions import _across

    down = Pose((0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0))  # TCP z into the part
    quarter = Pose((0.0, 0.0, 0.0), (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)))
    block = ObjectSpec(size=(0.06, 0.02, 0.03), grasp=GraspSpec(offset=down, approach=0.05, width=0.06))
    held = down.inverse()
    assert _across(block, held) == pytest.approx(0.06)
    assert _across(block, quarter.compose(held)) == pytest.approx(0.02)  # taken turned: the narrow side
    handle = Pose((0.05, 0.0, 0.045), (0.0, 1.0, 0.0, 0.0))  # a knob above a crank's disc
    crank = ObjectSpec(size=(0.12, 0.12, 0.02), grasp=GraspSpec(offset=handle, approach=0.05, width=0.02))
    assert _across(crank, handle.inverse()) == pytest.approx(0.02)
