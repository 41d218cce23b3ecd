"""Left and right hands: one grasp model for both, and a side label the landmarks contradict."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from demo2prog import handmodel
from demo2prog.frontend import read_recording
from demo2prog.ir.recording import HandTrack
from demo2prog.perception import perceive
from demo2prog.perception.grasp_model import shipped_classifier
from demo2prog.perception.handedness import CLEAR, OTHER, check_side, chirality

from conftest import ROOT

HAND_EXAMPLES = ["kitchen", "lid_box"]  # both hands hold something in each
MIRROR = np.array([-1.0, 1.0, 1.0])  # x -> -x in the world: a right hand becomes a left one


@pytest.fixture(scope="module", params=HAND_EXAMPLES)
def example(request):
    return read_recording(str(ROOT / "examples" / request.param / "demo.mcap"))


@pytest.fixture(scope="module")
def truth(example):
    """The features of the example as labelled (correctly)."""
    return perceive(example, {})


def test_the_hand_model_shows_its_side_in_every_grasp():
    angles = np.stack([shape.angles() for shape in handmodel.GRASP_SHAPES.values()])
    right = handmodel.landmarks_local(angles, "right")
    turn = np.linalg.qr(np.random.default_rng(4).normal(size=(3, 3)))[0]
    turn *= np.sign(np.linalg.det(turn))  # a rotation: the side must not depend on how the hand is turned
    for side, sign in (("right", 1.0), ("left", -1.0)):
        points = handmodel.landmarks_local(angles, side) @ turn.T + [0.3, -0.2, 0.1]
        assert np.all(sign * chirality(points) >= CLEAR)
    assert np.allclose(chirality(right * MIRROR), -chirality(right))


def test_a_mirrored_right_hand_labelled_left_gets_the_same_grasp_types(example):
    """Equivariance of the shipped model: the mirror image of a right hand's sequence is a
    left hand's, and read as one it gets the right hand's labels frame by frame."""
    classifier = shipped_classifier()
    for track in example.hands:
        valid = track.score >= 0.5
        original = classifier.read_track(track.t_ns, track.landmarks, valid, track.side)
        mirrored = classifier.read_track(track.t_ns, track.landmarks * MIRROR, valid, OTHER[track.side])
        assert np.array_equal(mirrored.labels, original.labels)
        assert np.allclose(mirrored.probabilities, original.probabilities, atol=1e-5)


def test_a_hand_labelled_with_the_wrong_side_is_read_as_the_side_it_shows(example, truth):
    for track in example.hands:
        others = [h for h in example.hands if h is not track]
        features = perceive(replace(example, hands=[*others, replace(track, side=OTHER[track.side])]), {})
        hand = features.hand(track.side)
        assert sorted(h.side for h in features.hands) == sorted(h.side for h in example.hands)
        assert np.array_equal(hand.grasp, truth.hand(track.side).grasp) and np.array_equal(hand.orientation, truth.hand(track.side).orientation)
        (warning,) = features.warnings
        start, end = ((track.t_ns[[0, -1]] - example.start_ns) / 1e9).tolist()
        assert warning.startswith(f"/demo/hands: the hand labelled {OTHER[track.side]} at {start:.2f}-{end:.2f} s has a {track.side} hand's geometry")
        assert warning.endswith(f"read as the {track.side} hand")


def test_a_corrected_hand_keeps_its_label_when_another_track_has_that_side():
    recording = read_recording(str(ROOT / "examples" / "kitchen" / "demo.mcap"))
    right = recording.hand("right")
    truth = perceive(replace(recording, hands=[right]), {}).hand("right")
    twin = replace(right, side="left", landmarks=right.landmarks + [0.0, 0.5, 0.0])  # a second right hand, labelled left
    features = perceive(replace(recording, hands=[right, twin]), {})
    assert [h.side for h in features.hands] == ["right", "left"]
    assert np.array_equal(features.hand("left").grasp, truth.grasp)  # read as the right hand it is
    (warning,) = features.warnings
    assert warning.endswith("its grasps are read as a right hand's; it keeps its label (another track is the right hand)")


def test_both_labels_swapped_are_both_corrected(example, truth):
    swapped = replace(example, hands=[replace(h, side=OTHER[h.side]) for h in example.hands])
    features = perceive(swapped, {}, topic="/my/hands")
    assert sorted(h.side for h in features.hands) == ["left", "right"]
    for hand in features.hands:
        assert np.array_equal(hand.grasp, truth.hand(hand.side).grasp)
    assert len(features.warnings) == 2 and all(w.startswith("/my/hands: ") and w.endswith("hand") for w in features.warnings)
    assert not truth.warnings  # correctly labelled: nothing to say


def test_without_the_correction_the_wrong_side_loses_the_grasps(example, truth):
    """What the correction is for: the network never saw a mirrored hand, and a hand read
    as the wrong side does not hold what it held."""
    classifier = shipped_classifier()
    for track in example.hands:
        holding = truth.holding(truth.hand(track.side))
        if not holding.any():
            continue  # a hand that only rests: nothing to lose
        valid = track.score >= 0.5
        wrong = classifier.read_track(track.t_ns, track.landmarks, valid, OTHER[track.side]).labels[valid]
        assert (wrong[holding] == truth.hand(track.side).grasp[holding]).mean() < 0.5


def _track(side: str, landmarks: np.ndarray) -> HandTrack:
    n = len(landmarks)
    return HandTrack(side, np.arange(n, dtype=np.int64) * 33_333_333, landmarks, np.ones(n))


def test_a_flat_hand_shows_no_side_and_a_doubtful_one_keeps_its_label():
    rng = np.random.default_rng(2)
    grasp = handmodel.landmarks_local(np.tile(handmodel.GRASP_SHAPES["Tripod"].angles(), (60, 1)), "left") * 0.09
    flat = grasp.copy()
    flat[..., 2] = rng.normal(0.0, 1e-4, flat.shape[:2])  # every landmark in the palm's plane
    assert check_side(_track("right", flat), np.ones(60, bool)).side == "right"  # nothing to go by: the label stands
    doubtful = np.concatenate([flat[:40], grasp[:20]])  # a left hand's geometry in a third of the frames
    check = check_side(_track("right", doubtful), np.ones(60, bool))
    assert (check.side, check.showing_other, check.doubtful) == ("right", 20, True)
    features = perceive(replace(_recording(), hands=[_track("right", doubtful + [0.4, 0.0, 0.2])]), {})
    (warning,) = features.warnings
    assert "in 20 of its 60 frames" in warning and warning.endswith("kept as the right hand")
    corrected = check_side(_track("right", np.concatenate([flat[:20], grasp[:40]])), np.ones(60, bool))
    assert corrected.corrected and corrected.side == "left"


def _recording():
    from demo2prog.ir.recording import Recording

    return Recording(source="test", world_frame="world", task="", start_ns=0, end_ns=2_000_000_000)


def test_a_compile_of_swapped_hand_labels_warns_and_gives_the_same_tasks(tmp_path):
    from demo2prog.pipeline import CompileOptions, compile_demo
    from demo2prog.synth import SCENARIOS, generate, write_demonstration

    demo = generate(SCENARIOS["kitchen"](), 1)  # examples/kitchen's recording
    demo.hands = [replace(h, side=OTHER[h.side]) for h in demo.hands]
    path = tmp_path / "demo.mcap"
    write_demonstration(demo, path)
    result = compile_demo(str(path), str(ROOT / "examples" / "kitchen" / "cell.yaml"), CompileOptions(emit_ir=True))
    told = [w for w in result.warnings if w.startswith("/demo/hands: the hand labelled")]
    assert len(told) == 2 and result.warnings == told
    for stage in ("segments", "tasks", "program"):
        assert result.artifacts[f"ir/{stage}.json"] == (ROOT / "golden" / "kitchen" / "ir" / f"{stage}.json").read_text(encoding="utf-8"), stage
