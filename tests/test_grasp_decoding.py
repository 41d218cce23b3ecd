"""Grasp types over time: the best path through the per-frame probabilities, and the
probabilities kept in the features."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from demo2prog import handmodel, ir
from demo2prog.ir.recording import HandTrack, Recording
from demo2prog.perception import perceive
from demo2prog.perception.grasp_decoding import SWITCH_COST, decode, normalised
from demo2prog.perception.grasp_model import shipped_classifier


def _path_score(log_p: np.ndarray, path: np.ndarray, cost: float) -> float:
    return float(log_p[np.arange(len(path)), path].sum() - cost * np.count_nonzero(np.diff(path)))


def _plain_viterbi(log_p: np.ndarray, cost: float) -> np.ndarray:
    """The textbook recursion over every frame, for comparison."""
    n, k = log_p.shape
    score, back = log_p[0].copy(), np.zeros((n, k), dtype=np.int64)
    for i in range(1, n):
        moves = score[None, :] - cost * (1 - np.eye(k))  # [to, from]
        back[i] = np.argmax(moves, axis=1)
        score = moves[np.arange(k), back[i]] + log_p[i]
    path = np.zeros(n, dtype=np.int64)
    path[-1] = int(np.argmax(score))
    for i in range(n - 1, 0, -1):
        path[i - 1] = back[i, path[i]]
    return path


def _holds(rng: np.random.Generator, n: int, k: int, spread: float) -> np.ndarray:
    """Log-probabilities of holds of random classes, noisy: settled stretches and doubtful ones."""
    labels = np.repeat(rng.integers(0, k, n // 6 + 1), 6)[:n]
    scores = np.full((n, k), -12.0)
    scores[np.arange(n), labels] = 0.0
    return normalised(scores + rng.normal(0.0, spread, scores.shape))


def test_the_decoded_path_is_a_best_path():
    rng = np.random.default_rng(7)
    for _ in range(400):
        n, k, cost = int(rng.integers(1, 7)), int(rng.integers(2, 4)), float(rng.uniform(0.5, 8.0))
        log_p = normalised(np.log(rng.dirichlet(np.full(k, 0.4), n)))
        best = max(_path_score(log_p, np.array(p), cost) for p in itertools.product(range(k), repeat=n))
        assert _path_score(log_p, decode(log_p, cost), cost) == pytest.approx(best, abs=1e-9)
    for _ in range(200):  # longer, with the stretches the search skips
        log_p = _holds(rng, int(rng.integers(20, 300)), int(rng.integers(2, 8)), float(rng.uniform(0.5, 6.0)))
        cost = float(rng.uniform(1.0, 8.0))
        assert _path_score(log_p, decode(log_p, cost), cost) == pytest.approx(_path_score(log_p, _plain_viterbi(log_p, cost), cost), abs=1e-9)


def test_doubtful_frames_in_a_hold_keep_its_class_and_a_sure_change_is_followed_at_once():
    k, n = 5, 90
    probabilities = np.full((n, k), 0.005)
    probabilities[:, 2] = 0.98
    probabilities[43:47] = [0.02, 0.02, 0.31, 0.6, 0.05]  # four frames lean to class 3
    log_p = np.log(probabilities / probabilities.sum(axis=1, keepdims=True))
    assert set(np.argmax(log_p, axis=1)[43:47].tolist()) == {3}  # frame by frame it would flip
    assert set(decode(log_p).tolist()) == {2}
    probabilities[60:] = np.roll(probabilities[60:], 2, axis=1)  # from frame 60 on, sure of class 4
    labels = decode(np.log(probabilities / probabilities.sum(axis=1, keepdims=True)))
    assert labels[59] == 2 and set(labels[60:].tolist()) == {4}


def _hold(grasp: str, n: int) -> np.ndarray:
    angles = np.tile(handmodel.GRASP_SHAPES[grasp].angles(), (n, 1))
    angles += np.radians(np.random.default_rng(5).normal(0.0, 2.0, angles.shape))
    return handmodel.landmarks_local(angles, "right") * 0.09 + [0.4, 0.1, 0.2]


def test_a_hold_through_a_few_frames_the_tracker_flattens_keeps_one_class():
    """A tracker's depth collapses for a few frames in the middle of a Tripod hold (all
    landmarks squeezed towards the palm's plane): those frames are doubtful, the hold is one."""
    classifier = shipped_classifier()
    n = 90
    t_ns = np.arange(n, dtype=np.int64) * 33_333_333
    for frames in (3, 4):
        landmarks = _hold("Tripod", n)
        middle = slice(n // 2 - frames // 2, n // 2 - frames // 2 + frames)
        landmarks[middle, :, 2] = 0.2 + (landmarks[middle, :, 2] - 0.2) * 0.3
        reading = classifier.read_track(t_ns, landmarks, np.ones(n, bool), "right")
        assert np.allclose(reading.probabilities.sum(axis=1), 1.0, atol=1e-5)
        features = perceive(_recording([HandTrack("right", t_ns, landmarks, np.ones(n))]), {})
        (hand,) = features.hands
        assert len(set(hand.grasp.tolist())) == 1 and features.grasp_classes[hand.grasp[0]] == "Tripod"
        assert np.array_equal(hand.grasp, reading.labels)


def test_the_features_keep_each_frames_class_probabilities():
    from conftest import ROOT
    from demo2prog.frontend import read_recording

    recording = read_recording(str(ROOT / "examples" / "lid_box" / "demo.mcap"))
    features = perceive(recording, {})
    for hand in features.hands:
        assert hand.grasp_probabilities.shape == (len(hand.t_ns), len(features.grasp_classes))
        assert np.allclose(hand.grasp_probabilities.sum(axis=1), 1.0, atol=1e-5)
        assert np.all(hand.grasp_probability() <= hand.top_probability() + 1e-7)
        # where the model is sure, the decoded grasp is its most probable class
        sure = hand.top_probability() > 0.99
        assert np.array_equal(hand.grasp[sure], np.argmax(hand.grasp_probabilities[sure], axis=1))
    assert "grasp_probabilities" not in ir.dumps(features)  # in memory: features.json keeps its size


def test_a_higher_switch_cost_never_adds_changes():
    rng = np.random.default_rng(3)
    log_p = _holds(rng, 400, 6, 3.0)
    changes = [np.count_nonzero(np.diff(decode(log_p, cost))) for cost in (0.0, 2.0, SWITCH_COST, 12.0)]
    assert changes == sorted(changes, reverse=True)
    assert changes[0] == np.count_nonzero(np.diff(np.argmax(log_p, axis=1)))  # no cost: frame by frame


def _recording(hands: list[HandTrack]) -> Recording:
    return Recording(source="test", world_frame="world", task="", start_ns=0, end_ns=int(hands[0].t_ns[-1]), hands=hands)
