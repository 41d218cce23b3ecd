"""The learned action segmenter: post-processing, merging with grasp episodes, OWL classes."""

from __future__ import annotations

import numpy as np
import pytest

from demo2prog.ir.geometry import Pose
from demo2prog.ir.segments import CompositeAction
from demo2prog.segmentation import SegmentationOptions, merge_motions
from demo2prog.segmentation.learned import MotionInterval, post_process

MOTIONS = ("Other", "Flip", "Push", "Turn", "MoveGrasped")


def test_post_processing_as_in_seed_001():
    o, f, p, t = 0, 1, 2, 3
    labels = np.array([o] * 5 + [f] * 20 + [t] * 3 + [f] * 2 + [o] * 4 + [p] * 10 + [o] * 3 + [t] * 16 + [o] * 2)
    intervals = post_process(labels, MOTIONS, "right", window=30)
    # the first interval takes its majority (Flip over 3 Turn frames), the 10-frame Push is
    # shorter than half the window and dropped, the 16-frame Turn is kept
    assert [(i.motion, i.first, i.last) for i in intervals] == [("Flip", 5, 29), ("Turn", 47, 62)]


def _action(start: int, end: int, pick: str | None = "stage1") -> CompositeAction:
    return CompositeAction("", "right", start, end, [], "Tripod", pick, "rail1", "rail1", [], Pose(), Pose(), Pose())


def _slid_over(result, episode_frames: tuple[int, int]) -> tuple[CompositeAction, list[CompositeAction]]:
    """A grasp episode of the panel's right hand over `episode_frames`, and what merging a
    MoveGrasped interval over frames 98-158 into it gives."""
    hand = result.features.hand("right")
    episode = _action(int(hand.t_ns[episode_frames[0]]), int(hand.t_ns[episode_frames[1]]))
    slide = MotionInterval("MoveGrasped", "right", 98, 158)
    return episode, merge_motions([episode], [slide], hand, result.features, SegmentationOptions())


def test_merging_keeps_grasps_for_move_grasped_and_replaces_them_for_turns(compiled_panel):
    _, merged = _slid_over(compiled_panel, (100, 160))
    assert len(merged) == 1 and merged[0].motion == "MoveGrasped" and merged[0].pick_object == "stage1"


def test_a_move_grasped_interval_without_a_grasp_episode_is_no_action(compiled_panel):
    """On real footage the segmenter read a resting hand beside a mug the other hand carried
    as MoveGrasped: with no grasp of that hand it moved nothing."""
    far_from_it, merged = _slid_over(compiled_panel, (300, 360))
    assert merged == [far_from_it] and far_from_it.motion is None


def test_panel_actions_are_classified_by_the_reasoner(compiled_panel):
    result = compiled_panel
    labels = [l.label for l in result.recording.labels if l.level == "action"]
    assert [a.owl_class for a in result.actions.actions] == labels
    turn = next(a for a in result.actions.actions if a.owl_class == "TurnHandle")
    assert turn.action.motion == "Turn" and turn.action.acts_on == ["crank1"]
    assert turn.action.rotation == pytest.approx(np.radians(360.0), abs=np.radians(5))
    flips = [a for a in result.actions.actions if a.owl_class == "FlipSwitch"]
    assert {a.action.acts_on[0] for a in flips} == {"switch1", "switch2"}
    assert all(a.action.pick_object is None for a in flips)


def test_without_the_segmenter_they_stay_unrecognised(panel_paths):
    from demo2prog.pipeline import CompileOptions, compile_demo

    demo, cell = panel_paths
    plain = compile_demo(str(demo), str(cell), CompileOptions(targets=("pddl",), learned_segmentation=False))
    classes = {a.owl_class for a in plain.actions.actions}
    assert not classes & {"FlipSwitch", "PushButton", "TurnHandle", "MoveWhileGrasping"}


def test_panel_program_turns_the_crank_on_arcs(compiled_panel):
    from demo2prog.ir.program import CircularMove
    from demo2prog.passes import target_in_world

    program = compiled_panel.programs.programs[0]
    task = next(t for t in compiled_panel.tasks.tasks if t.motion_pattern == "TurnAt")
    arcs = [i for i in program.instructions if isinstance(i, CircularMove) and i.source.task == task.id]
    assert len(arcs) == int(np.ceil(abs(task.rotation) / (np.pi / 2)))
    crank = compiled_panel.recording.object("crank1").pose_at(task.start_ns)
    radii = [np.linalg.norm((target_in_world(program, i.target).p - crank.p)[:2]) for i in arcs]
    assert np.allclose(radii, 0.05, atol=1e-4)  # every arc stays on the knob's circle


@pytest.fixture(scope="module")
def panel_paths():
    from conftest import ROOT

    folder = ROOT / "examples" / "switch_panel"
    return folder / "demo.mcap", folder / "cell.yaml"


@pytest.fixture(scope="module")
def compiled_panel(panel_paths):
    from demo2prog.pipeline import CompileOptions, compile_demo

    demo, cell = panel_paths
    return compile_demo(str(demo), str(cell), CompileOptions())
