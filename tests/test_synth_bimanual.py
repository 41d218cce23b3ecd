"""Two-handed demonstrations: per-hand timelines, a rigid bimanual carry, the lid-box example."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from demo2prog.frontend import read_recording
from demo2prog.ir.geometry import Pose
from demo2prog.synth import SCENARIOS, NoiseModel, generate, write_demonstration

from conftest import ROOT

EXAMPLE = ROOT / "examples" / "lid_box" / "demo.mcap"
FRAME_NS = 1e9 / 30


@pytest.fixture(scope="module")
def scenario():
    return SCENARIOS["lid-box"]()


@pytest.fixture(scope="module")
def recording():
    return read_recording(str(EXAMPLE))


@pytest.fixture(scope="module")
def clean(scenario):
    """The demonstration with noise-free object poses (the hands' paths are noise-free anyway)."""
    return generate(scenario, 1, NoiseModel(object_sigma=0.0))


def _actions(recording, hand, label=None):
    return [l for l in recording.labels if l.level == "action" and l.hand == hand and (label is None or l.label == label)]


def _overlap(a, b) -> float:
    """Intersection over union of two label spans."""
    inter = min(a.end_ns, b.end_ns) - max(a.start_ns, b.start_ns)
    union = max(a.end_ns, b.end_ns) - min(a.start_ns, b.start_ns)
    return max(inter, 0) / union


def test_same_seed_same_bytes_and_bundled_example_is_current(tmp_path, scenario):
    first, second = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_demonstration(generate(scenario, 1), first)
    write_demonstration(generate(SCENARIOS["lid-box"](), 1), second)
    assert first.read_bytes() == second.read_bytes()
    assert first.read_bytes() == EXAMPLE.read_bytes(), "examples/lid_box is stale: run `make examples`"
    other = generate(scenario, 2)
    assert not np.allclose(other.paths["left"].wrist_position[:200], generate(scenario, 1).paths["left"].wrist_position[:200])


def test_both_hands_act_with_overlapping_single_hand_actions(recording, scenario):
    right, left = _actions(recording, "right"), _actions(recording, "left")
    assert [l.label for l in right] == [s.label for s in scenario.steps if s.hand in ("right", "both")]
    assert [l.label for l in left] == [s.label for s in scenario.steps if s.hand in ("left", "both")]
    for hand in ("right", "left"):
        primitives = {l.label for l in recording.labels if l.level == "primitive" and l.hand == hand}
        assert primitives == {"Idle", "Grasp", "Move", "Hold", "Release"}
        assert len(recording.hand(hand).t_ns) > 500
    singles = {hand: _actions(recording, hand, "PutInBox") for hand in ("right", "left")}
    assert len(singles["right"]) == len(singles["left"]) == 2
    # The left hand puts a toy into the box while the right hand is busy with its own.
    assert any(_overlap(r, l) > 0.3 for r in singles["right"] for l in singles["left"])
    assert 18.0 < (recording.end_ns - recording.start_ns) / 1e9 < 30.0
    assert EXAMPLE.stat().st_size < 3_000_000


def test_bimanual_action_on_both_hands(recording, clean):
    (right,), (left,) = _actions(recording, "right", "PlaceLid"), _actions(recording, "left", "PlaceLid")
    assert _overlap(right, left) >= 0.9
    assert abs(right.start_ns - left.start_ns) <= FRAME_NS  # both hands close on the lid together
    # Each hand's carry is Grasp (close, lift), Move, Hold (lower), Release.
    for label in (right, left):
        inside = [l.label for l in recording.labels if l.level == "primitive" and l.hand == label.hand and label.start_ns <= l.start_ns <= label.end_ns]
        assert inside == ["Grasp", "Move", "Hold", "Release"]
    # Both hands start the two-handed part (the reach) at the same time: the earlier one waited.
    (carry,) = clean.carries
    starts = {}
    for side, path in clean.paths.items():
        boundaries = np.concatenate([[0.0], np.cumsum([p.duration for p in path.phases])])
        first = next(i for i, p in enumerate(path.phases) if p.action_index == carry.action_index)
        starts[side] = boundaries[first - 2]  # the reach, then the approach, then closing
        assert path.phases[first - 2].primitive == path.phases[first - 1].primitive == "Idle"
    assert starts["right"] == pytest.approx(starts["left"], abs=1e-5)


def test_lid_pose_rigid_with_both_wrists_during_the_carry(clean):
    (carry,) = clean.carries
    events = {e.t_ns: e.pose for e in clean.object_events if e.object_id == carry.object_id}
    t_ns = clean.hands[0].t_ns
    assert len(carry.frames) > 30
    grips = {side: [] for side in clean.paths}
    for k in carry.frames:
        lid = events[int(t_ns[k])]
        for side, path in clean.paths.items():
            wrist = Pose.from_arrays(path.wrist_position[k], path.wrist_orientation[k])
            grips[side].append(lid.relative_to(wrist).matrix())
    for side, matrices in grips.items():
        matrices = np.array(matrices)
        assert np.abs(matrices - matrices[0]).max() < 1e-9, side
        assert np.allclose(matrices[0], carry.wrist_to_object[side].matrix(), atol=1e-9)
    # The carry is a real one: the lid is lifted, moved to the box and turned square to it.
    track = np.array([events[int(t_ns[k])].p for k in carry.frames])
    assert track[:, 2].max() - track[0, 2] > 0.1 and np.linalg.norm(track[-1, :2] - track[0, :2]) > 0.2
    first, last = events[int(t_ns[carry.frames[0]])], events[int(t_ns[carry.frames[-1]])]
    assert abs(np.degrees(2 * np.arccos(min(1.0, abs(float(np.dot(first.q, last.q))))))) > 10.0
    # The tracker's wrists follow the noise-free paths (what the carry constrains is what is written).
    for hand in clean.hands:
        error = np.linalg.norm(hand.landmarks[carry.frames, 0] - clean.paths[hand.side].wrist_position[carry.frames], axis=1)
        assert np.median(error) < 0.01


def test_lid_ends_on_the_box(recording, scenario):
    box, lid = scenario.object("box1"), scenario.object("lid1")
    final = recording.object("lid1").pose_at(recording.end_ns)
    step = next(s for s in scenario.steps if s.kind == "bimanual_carry")
    assert np.allclose(final.p, step.place.p, atol=1e-5)
    assert final.p[2] - lid.size[2] / 2 == pytest.approx(box.pose.p[2] + box.size[2] / 2, abs=1e-4)
    assert np.all(np.abs(final.p[:2] - box.pose.p[:2]) < np.asarray(box.size[:2]) / 2)
    for toy in ("block_left", "block_right", "cup_left", "cup_right"):  # the toys ended inside the box
        pose = recording.object(toy).pose_at(recording.end_ns)
        assert np.all(np.abs(pose.p - box.pose.p) < np.asarray(box.size) / 2), toy


def test_single_hand_scenarios_keep_the_resting_left_hand():
    demo = generate(SCENARIOS["kitchen"](), 1)
    assert set(demo.paths) == {"right"} and not demo.carries
    assert {l.hand for l in demo.labels} == {"right"}


def test_bad_hand_assignments_are_refused(scenario):
    steps = list(scenario.steps)
    lid = next(i for i, s in enumerate(steps) if s.kind == "bimanual_carry")
    with pytest.raises(ValueError, match="hand"):
        generate(replace(scenario, steps=[replace(steps[0], hand="middle")]), 1)
    with pytest.raises(ValueError, match="bimanual_carry"):
        generate(replace(scenario, steps=[replace(steps[lid], hand="right")]), 1)
    with pytest.raises(ValueError, match="left hand"):
        objects = [replace(o, hand_grasps={"right": o.hand_grasps["right"]}) if o.id == "lid1" else o for o in scenario.objects]
        generate(replace(scenario, objects=objects, steps=[steps[lid]]), 1)
