"""The hand-action FSM, hand-computed cases, and the bundled example against its labels."""

from __future__ import annotations

import numpy as np
import pytest

from demo2prog.ir.features import Features, HandFeatures
from demo2prog.ir.recording import ObjectTrack
from demo2prog.segmentation import GRASP, HOLD, IDLE, MOVE, RELEASE, ObjectGeometry, SegmentationOptions, hand_states, segment

FPS = 30


def _hand(grasp, speed, position=None) -> HandFeatures:
    n = len(grasp)
    t = (np.arange(n) * 1e9 / FPS).astype(np.int64)
    position = np.zeros((n, 3)) if position is None else position
    orientation = np.tile([0, 0, 0, 1.0], (n, 1))
    return HandFeatures("right", t, position, orientation, np.asarray(speed, float), position, np.asarray(grasp), np.full(n, -1))


EXACT = SegmentationOptions(velocity_band=0.0, shortest_move=0.0)  # the paper's plain threshold


def test_fsm_states_hand_computed():
    grasp = [0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    speed = [0.5, 0.1, 0.1, 0.2, 0.5, 0.6, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.9, 0.9]
    states = hand_states(_hand(grasp, speed), EXACT)
    expected = [IDLE, IDLE, GRASP, GRASP, MOVE, MOVE, HOLD, HOLD] + [RELEASE] * 7 + [IDLE] * 4
    # Release lasts 0.2 s (6 frames at 30 fps) after the hand reads as open.
    assert states.tolist() == expected


def test_fsm_move_hold_move_then_release_while_moving():
    grasp = [1, 1, 1, 1, 1, 1, 0, 0]
    speed = [0.1, 0.4, 0.1, 0.4, 0.4, 0.4, 0.5, 0.5]
    states = hand_states(_hand(grasp, speed), EXACT)
    assert states.tolist() == [GRASP, MOVE, HOLD, MOVE, MOVE, MOVE, RELEASE, IDLE]


def test_threshold_is_an_option():
    grasp, speed = [1, 1, 1], [0.1, 0.25, 0.1]
    options = SegmentationOptions(velocity_threshold=0.2, velocity_band=0.0, shortest_move=0.0)
    assert hand_states(_hand(grasp, speed), options).tolist() == [GRASP, MOVE, HOLD]


def test_speed_hysteresis_and_short_bursts():
    grasp = [1] * 12
    # a 2-frame burst (67 ms) is noise; then a move that dips to 0.27 m/s stays a move
    speed = [0.1, 0.35, 0.35, 0.1, 0.1, 0.4, 0.4, 0.27, 0.4, 0.4, 0.1, 0.1]
    states = hand_states(_hand(grasp, speed), SegmentationOptions())
    assert states.tolist() == [GRASP] * 5 + [MOVE] * 5 + [HOLD] * 2


def test_pick_and_place_parameters_from_object_tracks():
    n = 60
    grasp = np.array([0] * 10 + [1] * 35 + [0] * 15)
    x = np.concatenate([np.zeros(12), np.linspace(0, 0.5, 20), np.full(28, 0.5)])
    position = np.stack([x, np.zeros(n), np.full(n, 0.05)], axis=1)
    speed = np.abs(np.gradient(x, 1 / FPS))
    hand = _hand(grasp, speed, position)
    t = hand.t_ns
    part = ObjectTrack("p1", "Part", t, position, np.tile([0, 0, 0, 1.0], (n, 1)))
    table_a = ObjectTrack("a", "Fixture", t[:1], [[0.0, 0.0, 0.0]], [[0, 0, 0, 1]])
    table_b = ObjectTrack("b", "Fixture", t[:1], [[0.5, 0.0, 0.0]], [[0, 0, 0, 1]])
    features = Features("x", 0, int(t[-1]), ["NoGrasp", "Tripod"], [False, True], ["p1", "a", "b"], [hand], [part, table_a, table_b])
    geometry = {"p1": ObjectGeometry((0.02, 0.02, 0.02), None), "a": ObjectGeometry((0.2, 0.2, 0.08), None), "b": ObjectGeometry((0.2, 0.2, 0.08), None)}
    result = segment(features, geometry)
    (action,) = result.actions
    assert (action.pick_object, action.pick_support, action.place_object) == ("p1", "a", "b")
    assert action.grasp_type == "Tripod"
    assert action.place_pose.position[0] == pytest.approx(0.5)
    kinds = [p.kind.value for p in result.primitives]
    assert kinds[:5] == ["Idle", "Grasp", "Move", "Hold", "Release"]


def _overlap(a0, a1, b0, b1) -> float:
    inter = max(0, min(a1, b1) - max(a0, b0))
    return inter / (max(a1, b1) - min(a0, b0))


def test_bundled_example_actions_match_labels(compiled, scenario):
    labels = [l for l in compiled.recording.labels if l.level == "action"]
    actions = compiled.segments.actions
    assert len(actions) == len(labels) == 15
    for action, label, step in zip(actions, labels, scenario.steps):
        assert _overlap(action.start_ns, action.end_ns, label.start_ns, label.end_ns) > 0.8
        assert action.pick_object == step.obj
        assert action.grasp_type == scenario.object(step.obj).grasp_shape
        if step.tool_target:
            assert action.acts_on == [step.tool_target]
