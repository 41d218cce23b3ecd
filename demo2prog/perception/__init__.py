"""Perception: per-frame hand features in the world frame.

For each hand, frames under the confidence threshold are abandoned; the palm centre is
smoothed (Hampel filter, then a moving average) and differentiated over the real frame
stamps; the grasp type comes from the trained LSTM over landmark windows (frames under
the threshold are shown to it as lost), decoded over time (grasp_decoding.py), for the
side the landmarks show (handedness.py); the interacted object is the one nearest to the
thumb and index tips, with hysteresis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from demo2prog import handmodel
from demo2prog.ir.features import NO_OBJECT, Features, HandFeatures
from demo2prog.ir.recording import HandTrack, ObjectTrack, Recording
from demo2prog.perception.filters import derivative, hampel, moving_average
from demo2prog.perception.grasp import default_classifier
from demo2prog.perception.grasp_decoding import SWITCH_COST
from demo2prog.perception.grasp_model import normalise
from demo2prog.perception.handedness import check_side, side_warning
from demo2prog.perception.interaction import interacted_objects

PALM_POINTS = [0, 5, 9, 13, 17]


GRASP_CLASSIFIERS = ("lstm", "prototype")


@dataclass(frozen=True)
class PerceptionOptions:
    grasp_classifier: str = "lstm"  # the shipped LSTM, or the prototype baseline
    confidence_threshold: float = 0.5
    hampel_window: int = 15
    hampel_sigmas: float = 3.0
    average_window: int = 3
    interaction_distance: float = 0.03  # m from a fingertip to an object's box to start interacting
    release_distance: float = 0.05  # m beyond which the interaction ends
    grasp_switch_cost: float = SWITCH_COST  # nats the frames must favour a new grasp type by to change to it


def grasp_classifier(name: str):
    if name == "prototype":
        return default_classifier()
    from demo2prog.perception.grasp_model import shipped_classifier

    return shipped_classifier()


FoundByHand = Callable[[Features], list[ObjectTrack]]


def perceive(
    recording: Recording,
    object_sizes: dict[str, tuple[float, float, float]],
    options: PerceptionOptions | None = None,
    found_by_hand: FoundByHand | None = None,
    topic: str = "/demo/hands",
) -> Features:
    """The per-frame features of the recording's hands. `found_by_hand` (the objects the
    cell declares, found by the hand: perception/objects_from_hand.py) gets the features
    once the grasps are read, before the interacted objects are, and gives the tracks of
    objects no tracker followed; they join the recording's objects in the features. A hand
    whose landmarks show the other side than its label is warned about (`topic` names
    where the hands came from) and read as the side they show."""
    options = options or PerceptionOptions()
    classifier = grasp_classifier(options.grasp_classifier)
    prehensile = np.array([_prehensile(c) for c in classifier.classes])
    sides, warnings = _hand_sides(recording, options, topic)
    readings = [_hand_readings(h, options, classifier, *side) for h, side in zip(recording.hands, sides)]
    features = Features(
        source=recording.source,
        start_ns=recording.start_ns,
        end_ns=recording.end_ns,
        grasp_classes=list(classifier.classes),
        prehensile=prehensile.tolist(),
        object_ids=[o.id for o in recording.objects],
        hands=[hand for hand, _ in readings],
        objects=recording.objects,
        classifier=classifier.name,
        warnings=warnings,
    )
    if found_by_hand is not None:
        features.objects = [*recording.objects, *found_by_hand(features)]
        features.object_ids = [o.id for o in features.objects]
    for hand, tips in readings:
        hand.nearest_object, hand.object_distance = interacted_objects(
            tips, hand.t_ns, features.objects, object_sizes, prehensile[hand.grasp], options.interaction_distance, options.release_distance
        )
    return features


def _hand_sides(recording: Recording, options: PerceptionOptions, topic: str) -> tuple[list[tuple[str, str]], list[str]]:
    """Per hand track (its name, the side its landmarks show), and the warnings about
    tracks whose landmarks show the other side. A corrected track keeps its label as its
    name if another track has the side it shows."""
    checks = [check_side(h, h.score >= options.confidence_threshold) for h in recording.hands]
    names = [c.side for c in checks]
    warnings = []
    for index, (track, check) in enumerate(zip(recording.hands, checks)):
        taken = check.corrected and any(n == check.side for i, n in enumerate(names) if i != index)
        if taken:
            names[index] = check.label
        span = ((track.t_ns[0] - recording.start_ns) / 1e9, (track.t_ns[-1] - recording.start_ns) / 1e9) if len(track.t_ns) else (0.0, 0.0)
        warning = side_warning(check, topic, span, f"another track is the {check.side} hand" if taken else None)
        if warning is not None:
            warnings.append(warning)
    return [(name, check.side) for name, check in zip(names, checks)], warnings


def _hand_readings(track: HandTrack, options: PerceptionOptions, classifier, name: str, side: str) -> tuple[HandFeatures, np.ndarray]:
    """One hand's features but the interacted objects, and its thumb and index tips (N, 2, 3).
    `name` is the hand's side in the features, `side` the one its landmarks are read as."""
    keep = track.score >= options.confidence_threshold
    t_ns = track.t_ns[keep]
    landmarks = track.landmarks[keep]
    palm = landmarks[:, PALM_POINTS].mean(axis=1)
    smoothed = moving_average(hampel(palm, options.hampel_window, options.hampel_sigmas), options.average_window)
    velocity = derivative(smoothed, t_ns)
    tips = landmarks[:, [handmodel.THUMB_TIP, handmodel.INDEX_TIP]]
    reading = classifier.read_track(track.t_ns, track.landmarks, keep, side, options.grasp_switch_cost)
    grasp = reading.labels[keep]
    hand = HandFeatures(
        side=name,
        t_ns=t_ns,
        position=smoothed,
        orientation=_palm_quaternions(landmarks, side),
        speed=np.linalg.norm(velocity, axis=1),
        grasp_point=tips.mean(axis=1),
        grasp=grasp,
        nearest_object=np.full(len(t_ns), NO_OBJECT),
        frames_total=int(len(track.t_ns)),
        frames_dropped=int((~keep).sum()),
        skeleton=normalise(landmarks, side).astype(np.float32),
        held_point=_held_points(landmarks, grasp, classifier.classes),
        grasp_probabilities=reading.probabilities[keep].astype(np.float32),
    )
    return hand, tips


def _held_points(landmarks: np.ndarray, grasp: np.ndarray, classes) -> np.ndarray:
    """Per frame, the centroid of the contact landmarks of the frame's grasp shape (the
    thumb and index tips for a class the hand model does not know)."""
    held = landmarks[:, [handmodel.THUMB_TIP, handmodel.INDEX_TIP]].mean(axis=1)
    for index in np.unique(grasp):
        shape = handmodel.GRASP_SHAPES.get(classes[int(index)])
        if shape is not None:
            rows = grasp == index
            held[rows] = landmarks[rows][:, list(shape.contacts)].mean(axis=1)
    return held


def _prehensile(grasp_class: str) -> bool:
    shape = handmodel.GRASP_SHAPES.get(grasp_class)
    return True if shape is None else shape.prehensile


def _palm_quaternions(landmarks: np.ndarray, side: str) -> np.ndarray:
    if len(landmarks) == 0:
        return np.zeros((0, 4))
    return quats_from_matrices(handmodel.palm_frames(landmarks, side))


def quats_from_matrices(m: np.ndarray) -> np.ndarray:
    """Vectorised rotation matrix -> quaternion [x, y, z, w] with w >= 0."""
    w = np.sqrt(np.maximum(0.0, 1.0 + m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2])) / 2
    x = np.sqrt(np.maximum(0.0, 1.0 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1.0 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1.0 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2])) / 2
    x = np.copysign(x, m[:, 2, 1] - m[:, 1, 2])
    y = np.copysign(y, m[:, 0, 2] - m[:, 2, 0])
    z = np.copysign(z, m[:, 1, 0] - m[:, 0, 1])
    q = np.stack([x, y, z, w], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


