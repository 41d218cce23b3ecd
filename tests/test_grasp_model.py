"""The shipped grasp-type LSTM: held-out accuracy, normalisation, lost frames, training."""

from __future__ import annotations

import numpy as np
import pytest

from demo2prog import handmodel
from demo2prog.perception.grasp_model import WINDOW, normalise, shipped_classifier
from demo2prog.sequence_model import frame_slots
from demo2prog.perception.grasp_training import DataSpec, TrainSpec, generate_windows, train


@pytest.fixture(scope="module")
def held_out():
    """Fresh data, a seed the training never used, at least 10 % of frames lost."""
    return generate_windows(DataSpec(1500, seed=1234, drop_rate=(0.10, 0.30)), list(shipped_classifier().classes))


def test_held_out_accuracy_for_both_sides_and_hand_sizes(held_out):
    classifier = shipped_classifier()
    predicted = np.argmax(classifier.window_log_probabilities(held_out.features), axis=-1)
    correct = (predicted == held_out.labels) & held_out.valid
    assert 1 - held_out.valid.mean() >= 0.10

    def accuracy(rows: np.ndarray) -> float:
        mask = np.broadcast_to(rows[:, None], held_out.valid.shape) & held_out.valid
        return correct[mask].sum() / mask.sum()

    everyone = np.ones(len(held_out.left), bool)
    for name, rows in {
        "all": everyone,
        "left": held_out.left,
        "right": ~held_out.left,
        "small": held_out.hand_length < 0.08,
        "large": held_out.hand_length > 0.095,
    }.items():
        assert accuracy(rows) >= 0.97, name


def test_normalisation_removes_pose_size_and_side():
    angles = np.stack([s.angles() for s in handmodel.GRASP_SHAPES.values()])
    right = handmodel.landmarks_local(angles, "right") * 0.09
    left = handmodel.landmarks_local(angles, "left") * 0.07
    turn = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    assert np.allclose(normalise(right, "right"), normalise(left @ turn.T + [1.0, 2.0, 3.0], "left"), atol=1e-9)


def test_lost_frames_become_invalid_slots():
    t = np.array([0, 33, 67, 133, 167, 300], dtype=np.int64) * 1_000_000
    assert frame_slots(t).tolist() == [0, 1, 2, 4, 5, 9]


def test_predict_track_labels_a_grasp_across_lost_frames():
    classifier = shipped_classifier()
    shape = handmodel.GRASP_SHAPES["TipPinch"].angles()
    n = 3 * WINDOW
    landmarks = handmodel.landmarks_local(np.tile(shape, (n, 1)), "left") * 0.085 + [0.4, 0.1, 0.2]
    t_ns = np.arange(n, dtype=np.int64) * 33_333_333
    valid = np.ones(n, bool)
    valid[20:26] = False  # under the confidence threshold
    keep = np.ones(n, bool)
    keep[50:55] = False  # not reported at all
    labels = classifier.predict_track(t_ns[keep], landmarks[keep], valid[keep], "left")
    assert set(labels.tolist()) == {classifier.classes.index("TipPinch")}


def test_training_is_reproducible_and_compile_never_trains(tmp_path, monkeypatch):
    spec = TrainSpec(train_windows=300, validation_windows=60, test_windows=60, epochs=1)
    first, second = tmp_path / "a" / "m.pt", tmp_path / "b" / "m.pt"
    train(spec, first)
    train(spec, second)
    assert first.read_bytes() == second.read_bytes()
    assert first.with_suffix(".card.json").read_text() == second.with_suffix(".card.json").read_text()

    import demo2prog.perception.grasp_training as training
    from demo2prog.frontend import read_recording
    from demo2prog.perception import perceive

    from conftest import DEMO

    monkeypatch.setattr(training, "train", lambda *a, **k: pytest.fail("compile must not train"))
    features = perceive(read_recording(str(DEMO)), {})
    assert features.classifier == "grasp-lstm"
