"""Robust episodes: NoGrasp flicker and short dropouts inside a carry do not split an
action; a real put-down and re-grasp of one object stays two actions."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from demo2prog.ir.features import Features, HandFeatures
from demo2prog.ir.recording import ObjectTrack
from demo2prog.segmentation import ObjectGeometry, SegmentationOptions, segment
from demo2prog.segmentation.episodes import bridge_short_openings, openings

FPS = 30
TRANSPORT_SPEED = 0.8  # m/s: the generated carries peak at about this speed


def _actions(segments) -> list[tuple[str, str | None, str | None, tuple[str, ...]]]:
    return [(a.hand, a.pick_object, a.motion, tuple(a.acts_on)) for a in segments.actions]


def _carries(features: Features, labels, hand: HandFeatures, where: str) -> list[int]:
    """Frames of `hand` inside each labelled carry: the one nearest 0.8 m/s in each Move
    ("fast"), or the middle of each Hold that ends in a Release, the part lowered onto its
    place ("slow")."""
    spans = [l for l in labels if l.level == "primitive" and l.hand == hand.side]
    frames = []
    for span, following in zip(spans, spans[1:] + [None]):
        first, last = np.searchsorted(hand.t_ns, [span.start_ns, span.end_ns])
        if last - first < 6:
            continue
        if where == "fast" and span.label == "Move":
            frames.append(int(first + np.argmin(np.abs(hand.speed[first:last] - TRANSPORT_SPEED))))
        elif where == "slow" and span.label == "Hold" and following is not None and following.label == "Release":
            frames.append(int((first + last) // 2))
    return frames


def _flicker(features: Features, labels, where: str, count: int) -> tuple[Features, list[float]]:
    """`count` frames read as NoGrasp inside every carry of every hand; the hand speeds there."""
    hands, speeds = [], []
    for hand in features.hands:
        grasp = hand.grasp.copy()
        for frame in _carries(features, labels, hand, where):
            grasp[frame : frame + count] = 0
            speeds.append(float(hand.speed[frame]))
        hands.append(replace(hand, grasp=grasp))
    return replace(features, hands=hands), speeds


def _dropout(features: Features, labels, lost: int) -> Features:
    """`lost` frames of the hand gone in the middle of each fast carry, and the frame on
    either side of the gap read as NoGrasp."""
    hands = []
    for hand in features.hands:
        keep = np.ones(len(hand.t_ns), dtype=bool)
        grasp = hand.grasp.copy()
        for frame in _carries(features, labels, hand, "fast"):
            keep[frame : frame + lost] = False
            grasp[[frame - 1, frame + lost]] = 0
        hands.append(_frames(replace(hand, grasp=grasp), keep))
    return replace(features, hands=hands)


def _frames(hand: HandFeatures, keep: np.ndarray) -> HandFeatures:
    per_frame = ("t_ns", "position", "orientation", "speed", "grasp_point", "grasp", "nearest_object", "object_distance", "skeleton")
    return replace(hand, **{name: getattr(hand, name)[keep] for name in per_frame})


# --------------------------------------------------------------- the bundled example


@pytest.fixture(scope="module")
def cabinet(compiled, scenario):
    geometry = {o.id: ObjectGeometry(o.size, o.tip) for o in scenario.objects}
    return compiled.features, [l for l in compiled.recording.labels], geometry


def test_the_cabinet_fsm_alone_finds_the_compiled_actions(cabinet, compiled):
    features, _, geometry = cabinet
    assert [a.pick_object for a in segment(features, geometry).actions] == [a.pick_object for a in compiled.segments.actions]


@pytest.mark.parametrize("where", ["fast", "slow"])
@pytest.mark.parametrize("count", [1, 2])
def test_nograsp_flicker_in_every_cabinet_carry_splits_no_action(cabinet, where, count):
    features, labels, geometry = cabinet
    clean = segment(features, geometry)
    flickering, speeds = _flicker(features, labels, where, count)
    assert len(speeds) >= 15  # every action has a carry
    if where == "fast":
        assert np.median(speeds) == pytest.approx(TRANSPORT_SPEED, abs=0.1)
    else:
        assert max(speeds) < SegmentationOptions().velocity_threshold + 0.1
    flickered = segment(flickering, geometry)
    assert _actions(flickered) == _actions(clean)
    assert [a.place_object for a in flickered.actions] == [a.place_object for a in clean.actions]
    assert not flickered.warnings


def test_a_dropout_with_nograsp_at_its_edges_splits_no_action(cabinet):
    features, labels, geometry = cabinet
    clean = segment(features, geometry)
    dropped = _dropout(features, labels, lost=4)  # 0.13 s lost in every carry at about 0.8 m/s, beside the tracker's own losses
    new_openings = _opening_seconds(dropped) - _opening_seconds(features)
    assert len(new_openings) >= 15
    options = SegmentationOptions()
    assert all(options.shortest_opening < seconds <= options.merge_gap for _, seconds in new_openings)  # rule 2 bridges them
    assert _actions(segment(dropped, geometry)) == _actions(clean)


def _opening_seconds(features: Features) -> set[tuple[int, float]]:
    """(time the hand opened, how long) of each opening of each hand."""
    out = set()
    for hand in features.hands:
        before, after = openings(features.holding(hand))
        out |= {(int(hand.t_ns[b]), round(float(hand.t_ns[a] - hand.t_ns[b]) / 1e9, 3)) for b, a in zip(before, after)}
    return out


# ------------------------------------------ the learned segmenter: switch, crank, stage


@pytest.fixture(scope="module")
def panel():
    from demo2prog.perception import perceive
    from demo2prog.segmentation.learned import shipped_segmenter
    from demo2prog.synth import SCENARIOS, generate
    from demo2prog.synth.recording import as_recording

    scenario = SCENARIOS["switch-panel"]()
    recording = as_recording(generate(scenario, 1))
    features = perceive(recording, {o.id: o.size for o in scenario.objects})
    geometry = {o.id: ObjectGeometry(o.size, o.tip) for o in scenario.objects}
    kinds = {o.id: o.owl_class for o in scenario.objects}  # each panel class is a kind of the model's vocabulary
    return features, recording.labels, geometry, shipped_segmenter(), kinds


@pytest.mark.parametrize("count", [1, 2])
def test_flicker_while_turning_the_crank_or_sliding_the_stage_keeps_the_panel_actions(panel, count):
    features, labels, geometry, segmenter, kinds = panel
    clean = segment(features, geometry, segmenter=segmenter, object_kinds=kinds)
    flickering, speeds = _flicker(features, labels, "fast", count)
    assert len(speeds) == 4  # two turns, two slides
    motions = [a.motion for a in clean.actions]
    assert motions.count("Turn") == 2 and motions.count("MoveGrasped") == 2
    assert _actions(segment(flickering, geometry, segmenter=segmenter, object_kinds=kinds)) == _actions(clean)


# --------------------------------------------------------------- constructed episodes


def _scene(open_frames: int, carry: str, tracked: bool = True) -> tuple[Features, dict[str, ObjectGeometry]]:
    """One hand takes a cube at x = 0 and carries it along x at 0.6 m/s; then it reads as
    open for `open_frames` frames; then it carries the cube on and puts it down.

    `carry` "put down": the hand stopped at x = 0.3 m before it opened, rose 5 cm and came
    back while the cube stayed there, and closed on it again; "slow" / "fast": the hand
    kept carrying the cube at 0.1 / 0.8 m/s while it read as open. `tracked` False: the
    object tracker only saw the cube before it was picked."""
    gap_speed = {"put down": 0.0, "slow": 0.1, "fast": 0.8}[carry]
    pieces = [(5, 0.0, False), (15, 0.0, True), (15, 0.6, True), (5, gap_speed, True), (open_frames, gap_speed, False)]
    pieces += [(5, gap_speed, True), (15, 0.6, True), (10, 0.0, True), (5, 0.0, False)]
    velocity = np.concatenate([np.full(frames, v) for frames, v, _ in pieces])
    closed = np.concatenate([np.full(frames, c) for frames, _, c in pieces])
    n = len(velocity)
    x = np.concatenate([[0.0], np.cumsum(velocity[1:]) / FPS])
    opening = np.arange(sum(frames for frames, _, _ in pieces[:4]), sum(frames for frames, _, _ in pieces[:5]))
    rise = np.zeros(n)
    cube_x = x.copy()
    if carry == "put down":
        rise[opening] = 0.05 * np.sin(np.pi * np.arange(1, open_frames + 1) / (open_frames + 1))
        cube_x[opening] = x[opening[0] - 1]
    t = (np.arange(n) * 1e9 / FPS).astype(np.int64)
    palm = np.stack([x, np.zeros(n), 0.06 + rise], axis=1)
    speed = np.linalg.norm(np.gradient(palm, 1 / FPS, axis=0), axis=1)
    hand = HandFeatures("right", t, palm, np.tile([0, 0, 0, 1.0], (n, 1)), speed, palm - [0, 0, 0.04], closed.astype(np.int64), np.full(n, -1))
    cube = np.stack([cube_x, np.zeros(n), np.full(n, 0.02)], axis=1)
    track = ObjectTrack("cube", "Part", t, cube, np.tile([0, 0, 0, 1.0], (n, 1))) if tracked else ObjectTrack("cube", "Part", t[:1], cube[:1], [[0, 0, 0, 1.0]])
    bench = ObjectTrack("bench", "Fixture", t[:1], [[0.5, 0.0, -0.5]], [[0, 0, 0, 1.0]])
    features = Features("x", 0, int(t[-1]), ["NoGrasp", "Tripod"], [False, True], ["cube", "bench"], [hand], [track, bench])
    return features, {"cube": ObjectGeometry((0.04, 0.04, 0.04), None), "bench": ObjectGeometry((2.0, 2.0, 1.0), None)}


@pytest.mark.parametrize("open_frames", [12, 27])  # opening 0.43 s (within the merge gap) and 0.93 s
def test_a_real_put_down_and_regrasp_within_a_second_stays_two_actions(open_frames):
    features, geometry = _scene(open_frames, "put down")
    first, second = segment(features, geometry).actions
    assert first.pick_object == second.pick_object == "cube"
    assert first.place_object == second.pick_support == "bench"
    assert first.place_pose.position[0] == pytest.approx(0.3) == second.pick_pose.position[0]
    assert second.place_pose.position[0] == pytest.approx(0.6)
    assert (second.start_ns - first.end_ns) / 1e9 < 1.0


@pytest.mark.parametrize("carry", ["slow", "fast"])
def test_the_same_opening_while_the_cube_moves_with_the_hand_is_one_action(carry):
    features, geometry = _scene(12, carry)
    segments = segment(features, geometry)
    (action,) = segments.actions
    end = features.objects[0].position[-1]
    assert (action.pick_object, action.pick_pose.position[0]) == ("cube", pytest.approx(0.0))
    assert action.place_pose.position[0] == pytest.approx(end[0])
    assert [p.kind.value for p in segments.primitives].count("Release") == 1  # the opening is no Release


def test_openings_longer_than_the_merge_gap_always_split():
    features, geometry = _scene(27, "slow")  # 0.93 s read as open
    assert [a.pick_object for a in segment(features, geometry).actions] == ["cube", "cube"]


def test_an_untracked_object_is_judged_by_the_hand_alone():
    # a slow hand that rose 5 cm let go; a hand that opened at 0.8 m/s was carrying
    assert len(segment(*_scene(12, "put down", tracked=False)).actions) == 2
    assert len(segment(*_scene(12, "fast", tracked=False)).actions) == 1


def test_only_openings_shorter_than_the_hysteresis_are_bridged_without_evidence():
    holding = np.array([1, 1, 0, 1, 1, 0, 0, 1, 0, 0, 0, 0, 0, 1, 0], dtype=bool)
    seconds = np.arange(len(holding)) / FPS
    before, after = openings(holding)
    assert before.tolist() == [1, 4, 7] and after.tolist() == [3, 7, 13]
    bridged = bridge_short_openings(holding, seconds, 0.15)  # one and two frames (67 and 100 ms), not five (200 ms)
    assert bridged.astype(int).tolist() == [1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 1, 0]
