"""Perception: confidence filtering, smoothing, grasp classification, interacted objects."""

from __future__ import annotations

import numpy as np
import pytest

from demo2prog import handmodel
from demo2prog.perception.grasp import default_classifier, majority_filter
from demo2prog.ir.recording import ObjectTrack
from demo2prog.perception import PerceptionOptions, perceive
from demo2prog.perception.filters import hampel, moving_average
from demo2prog.perception.interaction import nearest_objects


def test_hampel_replaces_outliers_and_keeps_the_rest():
    rng = np.random.default_rng(0)
    signal = np.cumsum(rng.normal(0, 0.001, (200, 3)), axis=0)
    spiky = signal.copy()
    spiky[[20, 90, 150]] += 0.2
    cleaned = hampel(spiky, 15, 3.0)
    assert np.abs(cleaned[[20, 90, 150]] - signal[[20, 90, 150]]).max() < 0.01
    untouched = np.setdiff1d(np.arange(200), [20, 90, 150])
    assert np.mean(np.all(cleaned[untouched] == spiky[untouched], axis=1)) > 0.9


def test_moving_average_window_three():
    signal = np.array([[0.0], [3.0], [0.0], [3.0]])
    assert np.allclose(moving_average(signal, 3)[:, 0], [1.0, 1.0, 2.0, 2.0])


def test_majority_filter_removes_single_frame_flicker():
    labels = np.array([0, 0, 0, 2, 0, 0, 1, 1, 1, 1, 0, 1, 1])
    assert majority_filter(labels, 3, 3).tolist() == [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1]


def test_classifier_on_noisy_hands_of_both_sides_and_sizes():
    rng = np.random.default_rng(42)
    classifier = default_classifier()
    correct = total = 0
    for index, name in enumerate(handmodel.GRASP_NAMES):
        angles = handmodel.GRASP_SHAPES[name].angles() + np.radians(rng.normal(0, 5, (60, 20)))
        for side, size in (("right", 0.08), ("left", 0.10)):
            points = handmodel.landmarks_local(angles, side) * size + rng.normal(0, 0.0025, (60, 21, 3))
            predicted = np.argmax(classifier.log_likelihood(points), axis=1)
            correct += int(np.sum(predicted == index))
            total += len(predicted)
    assert correct / total >= 0.95


def test_nearest_object_uses_boxes_and_threshold():
    t = np.array([0, 1], dtype=np.int64)
    track = ObjectTrack("box", "Part", t[:1], [[0.0, 0.0, 0.0]], [[0, 0, 0, 1]])
    far = ObjectTrack("far", "Part", t[:1], [[1.0, 0.0, 0.0]], [[0, 0, 0, 1]])
    tips = np.array([[[0.06, 0.0, 0.0], [0.07, 0.0, 0.0]], [[0.5, 0.0, 0.0], [0.5, 0.0, 0.0]]])
    sizes = {"box": (0.1, 0.1, 0.1)}
    nearest = nearest_objects(tips, t, [track, far], sizes, threshold=0.03)
    assert nearest.tolist() == [0, -1]  # 1 cm from the box surface; then nowhere near


def test_perceive_drops_low_confidence_frames(recording):
    features = perceive(recording, {}, PerceptionOptions(confidence_threshold=0.5))
    right = features.hand("right")
    track = recording.hand("right")
    assert right.frames_total == len(track.t_ns)
    assert right.frames_dropped == int(np.sum(track.score < 0.5))
    assert len(right.t_ns) == right.frames_total - right.frames_dropped
    assert features.grasp_classes[0] == "NoGrasp"
    # A resting hand is slow; a transporting hand exceeds the FSM's 0.3 m/s.
    assert np.median(features.hand("left").speed) < 0.05
    assert right.speed.max() > 0.6


def test_interaction_hysteresis_and_lock_while_holding():
    from demo2prog.perception.interaction import interacted_objects

    n = 8
    t = np.arange(n, dtype=np.int64)
    a = ObjectTrack("a", "Part", t[:1], [[0.0, 0.0, 0.0]], [[0, 0, 0, 1]])
    b = ObjectTrack("b", "Part", t[:1], [[0.3, 0.0, 0.0]], [[0, 0, 0, 1]])
    x = np.array([0.06, 0.02, 0.045, 0.07, 0.045, 0.26, 0.28, 0.3])  # fingertip x
    tips = np.stack([x, np.zeros(n), np.zeros(n)], axis=1)[:, None]
    idle = np.zeros(n, bool)
    got, distance = interacted_objects(tips, t, [a, b], {}, idle, enter=0.03, leave=0.05)
    # a: in at 2 cm, kept at 4.5 cm (between the thresholds), out at 7 cm, not back at 4.5 cm;
    # b (a point: no size given): not yet at 4 cm, in from 2 cm
    assert got.tolist() == [-1, 0, 0, -1, -1, -1, 1, 1]
    assert distance[1] == pytest.approx(0.02) and np.isinf(distance[0])
    holding = np.array([False, True, True, True, True, True, True, False])
    locked, _ = interacted_objects(tips, t, [a, b], {}, holding, enter=0.03, leave=0.05)
    assert locked.tolist() == [-1, 0, 0, 0, 0, 0, 0, 1]
