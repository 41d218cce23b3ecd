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


def test_objects_on_nothing_tracked_rest_on_the_table():
    """The table is the support of last resort: at its height, under the whole cell."""
    from demo2prog.ir.geometry import Pose
    from demo2prog.ir.segments import CompositeAction
    from demo2prog.segmentation import TableTop, rest_on_table

    def action(part, support, place, z_pick, z_place):
        return CompositeAction("", "right", 0, 1, [], "Tripod", part, support, place, [], Pose((0.3, 0.0, z_pick)), Pose((0.5, 0.0, z_place)), Pose())

    geometry = {"cube": ObjectGeometry((0.04, 0.04, 0.04), None)}
    actions = [
        action("cube", None, None, 0.02, 0.021),  # from the table to the table
        action("cube", "tray", "rail", 0.04, 0.05),  # tracked supports stay
        action("cube", None, None, 0.30, 0.02),  # held up high on nothing tracked: no support; put on the table
        action("cube", None, None, 0.12, -0.05),  # bottom 3 cm above a table at 0.07 m (more than the gap): none; below it: none
    ]
    rest_on_table(actions, geometry, TableTop("bench", 0.0), SegmentationOptions())
    assert [(a.pick_support, a.place_object) for a in actions[:3]] == [("bench", "bench"), ("tray", "rail"), (None, "bench")]
    rest_on_table(actions[3:], geometry, TableTop("bench", 0.07), SegmentationOptions())
    assert (actions[3].pick_support, actions[3].place_object) == (None, None)


def test_segment_puts_a_part_lifted_off_the_table_on_it():
    n = 60
    grasp = np.array([0] * 10 + [1] * 35 + [0] * 15)
    x = np.concatenate([np.zeros(12), np.linspace(0, 0.5, 20), np.full(28, 0.5)])
    position = np.stack([x, np.zeros(n), np.full(n, 0.76)], axis=1)  # a table top at 0.75 m
    hand = _hand(grasp, np.abs(np.gradient(x, 1 / FPS)), position)
    part = ObjectTrack("p1", "Part", hand.t_ns, position, np.tile([0, 0, 0, 1.0], (n, 1)))
    features = Features("x", 0, int(hand.t_ns[-1]), ["NoGrasp", "Tripod"], [False, True], ["p1"], [hand], [part])
    from demo2prog.segmentation import TableTop

    geometry = {"p1": ObjectGeometry((0.02, 0.02, 0.02), None)}
    (action,) = segment(features, geometry, table=TableTop("table", 0.75)).actions
    assert (action.pick_support, action.place_object) == ("table", "table")
    (alone,) = segment(features, geometry).actions
    assert (alone.pick_support, alone.place_object) == (None, None)
