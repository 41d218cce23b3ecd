"""Perception: per-frame hand features in the world frame.

For each hand, frames under the confidence threshold are abandoned; the palm centre is
smoothed (Hampel filter, then a moving average) and differentiated over the real frame
stamps; the grasp type comes from the trained LSTM over landmark windows (frames under
the threshold are shown to it as lost); the interacted object is the one nearest to the
thumb and index tips, with hysteresis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2prog import handmodel
from demo2prog.ir.features import Features, HandFeatures
from demo2prog.ir.recording import HandTrack, ObjectTrack, Recording
from demo2prog.perception.filters import derivative, hampel, moving_average
from demo2prog.perception.grasp import default_classifier
from demo2prog.perception.grasp_model import normalise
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


def grasp_classifier(name: str):
    if name == "prototype":
        return default_classifier()
    from demo2prog.perception.grasp_model import shipped_classifier

    return shipped_classifier()


def perceive(recording: Recording, object_sizes: dict[str, tuple[float, float, float]], options: PerceptionOptions | None = None) -> Features:
    options = options or PerceptionOptions()
    classifier = grasp_classifier(options.grasp_classifier)
    objects = recording.objects
    prehensile = np.array([_prehensile(c) for c in classifier.classes])
    hands = [_hand_features(h, objects, object_sizes, options, classifier, prehensile) for h in recording.hands]
    return Features(
        source=recording.source,
        start_ns=recording.start_ns,
        end_ns=recording.end_ns,
        grasp_classes=list(classifier.classes),
        prehensile=prehensile.tolist(),
        object_ids=[o.id for o in objects],
        hands=hands,
        objects=objects,
        classifier=classifier.name,
    )


def _hand_features(
    track: HandTrack,
    objects: list[ObjectTrack],
    sizes: dict[str, tuple[float, float, float]],
    options: PerceptionOptions,
    classifier,
    prehensile: np.ndarray,
) -> HandFeatures:
    keep = track.score >= options.confidence_threshold
    t_ns = track.t_ns[keep]
    landmarks = track.landmarks[keep]
    palm = landmarks[:, PALM_POINTS].mean(axis=1)
    smoothed = moving_average(hampel(palm, options.hampel_window, options.hampel_sigmas), options.average_window)
    velocity = derivative(smoothed, t_ns)
    tips = landmarks[:, [handmodel.THUMB_TIP, handmodel.INDEX_TIP]]
    grasp = classifier.predict_track(track.t_ns, track.landmarks, keep, track.side)[keep]
    interacted, distance = interacted_objects(
        tips, t_ns, objects, sizes, prehensile[grasp], options.interaction_distance, options.release_distance
    )
    return HandFeatures(
        side=track.side,
        t_ns=t_ns,
        position=smoothed,
        orientation=_palm_quaternions(landmarks, track.side),
        speed=np.linalg.norm(velocity, axis=1),
        grasp_point=tips.mean(axis=1),
        grasp=grasp,
        nearest_object=interacted,
        object_distance=distance,
        frames_total=int(len(track.t_ns)),
        frames_dropped=int((~keep).sum()),
        skeleton=normalise(landmarks, track.side).astype(np.float32),
    )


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


