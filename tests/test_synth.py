"""The demonstration generator: deterministic, on the recording contract, with ground truth."""

from __future__ import annotations

import numpy as np

from demo2prog import handmodel
from demo2prog.frontend import read_recording
from demo2prog.synth import SCENARIOS, generate, write_demonstration

from conftest import DEMO


def test_same_seed_same_bytes_and_bundled_example_is_current(tmp_path):
    first, second = tmp_path / "a.mcap", tmp_path / "b.mcap"
    scenario = SCENARIOS["control-cabinet"]
    write_demonstration(generate(scenario(), 1), first)
    write_demonstration(generate(scenario(), 1), second)
    assert first.read_bytes() == second.read_bytes()
    assert first.read_bytes() == DEMO.read_bytes(), "examples/ is stale: run `make examples`"


def test_different_seed_changes_the_demonstration():
    a = generate(SCENARIOS["control-cabinet"](), 1)
    b = generate(SCENARIOS["control-cabinet"](), 2)
    assert a.hand_length != b.hand_length
    assert not np.allclose(a.hands[0].landmarks[:100], b.hands[0].landmarks[:100])


def test_labels_cover_every_step(recording, scenario):
    actions = [l for l in recording.labels if l.level == "action"]
    assert [l.label for l in actions] == [s.label for s in scenario.steps]
    assert len(actions) == 15
    primitives = {l.label for l in recording.labels if l.level == "primitive"}
    assert primitives == {"Idle", "Grasp", "Move", "Hold", "Release"}
    for label in actions:  # each action spans Grasp .. Release primitives
        inside = [l.label for l in recording.labels if l.level == "primitive" and label.start_ns <= l.start_ns <= label.end_ns]
        assert inside[0] == "Grasp" and inside[-1] == "Release"


def test_tracker_noise_dropped_and_low_confidence_frames(recording):
    right = recording.hand("right")
    frames = int(round((recording.end_ns - recording.start_ns) / 1e9 * 30)) + 1
    assert 0.9 * frames < len(right.t_ns) < frames  # some frames lost the hand
    low = np.mean(right.score < 0.5)
    assert 0.02 < low < 0.15
    assert recording.hand("left") is not None


def test_objects_follow_the_hand_and_end_where_placed(recording, scenario):
    for step in scenario.steps:
        track = recording.object(step.obj)
        assert track is not None and track.owl_class == scenario.object(step.obj).owl_class
    block = recording.object("tb1")
    final = block.pose_at(recording.end_ns)
    step = next(s for s in scenario.steps if s.obj == "tb1")
    assert np.allclose(final.p, step.place.p, atol=1e-5)
    assert len(block.t_ns) > 30  # published while carried


def test_objects_on_tf_instead_of_json(tmp_path, scenario):
    path = tmp_path / "tf.mcap"
    write_demonstration(generate(scenario, 3), path, object_channel="tf")
    classes = {o.id: o.owl_class for o in scenario.objects}
    recording = read_recording(str(path), object_classes=classes)
    assert {o.id for o in recording.objects} == set(classes)
    assert all(o.source == "/tf" for o in recording.objects)
    assert recording.object("tb2").owl_class == "FeedThroughTerminalBlock"


def test_shape_features_are_invariant_to_hand_size_side_and_pose():
    angles = np.stack([s.angles() for s in handmodel.GRASP_SHAPES.values()])
    right = handmodel.landmarks_local(angles, "right") * 0.09
    left = handmodel.landmarks_local(angles, "left") * 0.07
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = left @ rotation.T + np.array([0.3, -0.2, 0.5])
    assert np.allclose(handmodel.shape_features(right), handmodel.shape_features(moved), atol=1e-9)
