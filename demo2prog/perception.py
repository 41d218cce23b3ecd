"""Perception: per-frame hand features in the world frame.

For each hand, frames under the confidence threshold are abandoned; the palm centre is
smoothed (Hampel filter, then a moving average) and differentiated over the real frame
stamps; the grasp type comes from a classifier over the landmarks; the interacted
object is the one nearest to the thumb and index tips.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from demo2prog import handmodel
from demo2prog.grasp import PrototypeGraspClassifier, default_classifier
from demo2prog.ir.features import NO_OBJECT, Features, HandFeatures
from demo2prog.ir.geometry import quat_to_matrix
from demo2prog.ir.recording import HandTrack, ObjectTrack, Recording

PALM_POINTS = [0, 5, 9, 13, 17]


@dataclass(frozen=True)
class PerceptionOptions:
    confidence_threshold: float = 0.5
    hampel_window: int = 15
    hampel_sigmas: float = 3.0
    average_window: int = 3
    interaction_distance: float = 0.03  # m from a fingertip to an object's box


def perceive(
    recording: Recording,
    object_sizes: dict[str, tuple[float, float, float]],
    options: PerceptionOptions | None = None,
    classifier: PrototypeGraspClassifier | None = None,
) -> Features:
    options = options or PerceptionOptions()
    classifier = classifier or default_classifier()
    objects = recording.objects
    hands = [_hand_features(h, objects, object_sizes, options, classifier) for h in recording.hands]
    return Features(
        source=recording.source,
        start_ns=recording.start_ns,
        end_ns=recording.end_ns,
        grasp_classes=list(classifier.classes),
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
    classifier: PrototypeGraspClassifier,
) -> HandFeatures:
    keep = track.score >= options.confidence_threshold
    t_ns = track.t_ns[keep]
    landmarks = track.landmarks[keep]
    palm = landmarks[:, PALM_POINTS].mean(axis=1)
    smoothed = moving_average(hampel(palm, options.hampel_window, options.hampel_sigmas), options.average_window)
    velocity = _derivative(smoothed, t_ns)
    tips = landmarks[:, [handmodel.THUMB_TIP, handmodel.INDEX_TIP]]
    return HandFeatures(
        side=track.side,
        t_ns=t_ns,
        position=smoothed,
        orientation=_palm_quaternions(landmarks, track.side),
        speed=np.linalg.norm(velocity, axis=1),
        grasp_point=tips.mean(axis=1),
        grasp=classifier.predict(landmarks),
        nearest_object=nearest_objects(tips, t_ns, objects, sizes, options.interaction_distance),
        frames_total=int(len(track.t_ns)),
        frames_dropped=int((~keep).sum()),
    )


def hampel(signal: np.ndarray, window: int, sigmas: float) -> np.ndarray:
    """Replace samples further than `sigmas` scaled MADs from the window median by the median."""
    if len(signal) < window or window < 3:
        return signal.copy()
    half = window // 2
    padded = np.pad(signal, ((half, half), (0, 0)), mode="edge")
    windows = sliding_window_view(padded, window, axis=0)  # (N, D, window)
    median = np.median(windows, axis=-1)
    mad = 1.4826 * np.median(np.abs(windows - median[..., None]), axis=-1)
    outlier = np.abs(signal - median) > sigmas * np.maximum(mad, 1e-9)
    return np.where(outlier, median, signal)


def moving_average(signal: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or len(signal) < window:
        return signal.copy()
    half = window // 2
    padded = np.pad(signal, ((half, window - 1 - half), (0, 0)), mode="edge")
    return sliding_window_view(padded, window, axis=0).mean(axis=-1)


def _derivative(position: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
    if len(position) < 2:
        return np.zeros_like(position)
    t = (t_ns - t_ns[0]) / 1e9
    return np.gradient(position, t, axis=0)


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


def box_distance(points: np.ndarray, track: ObjectTrack, size: tuple[float, float, float] | None, t_ns: np.ndarray) -> np.ndarray:
    """Distance (N, K) from points (N, K, 3) to the object's box at each frame's time."""
    index = np.clip(np.searchsorted(track.t_ns, t_ns, side="right") - 1, 0, len(track.t_ns) - 1)
    centre = track.position[index]  # (N, 3)
    rotation = quat_to_matrix(track.orientation[index])  # (N, 3, 3)
    local = np.einsum("nji,nkj->nki", rotation, points - centre[:, None, :])
    half = np.zeros(3) if size is None else np.asarray(size) / 2
    outside = np.maximum(np.abs(local) - half, 0.0)
    return np.linalg.norm(outside, axis=-1)


def nearest_objects(
    points: np.ndarray,
    t_ns: np.ndarray,
    objects: list[ObjectTrack],
    sizes: dict[str, tuple[float, float, float]],
    threshold: float,
) -> np.ndarray:
    """Per frame, the index of the object nearest to any of `points` (N, K, 3) within threshold.

    Touching boxes tie at distance 0; the tie goes to the object whose centre is nearest.
    """
    if not objects or len(t_ns) == 0:
        return np.full(len(t_ns), NO_OBJECT, dtype=np.int64)
    surface = np.stack([box_distance(points, o, sizes.get(o.id), t_ns).min(axis=1) for o in objects], axis=1)
    centre = np.stack(
        [np.linalg.norm(points.mean(axis=1) - o.positions_at(t_ns), axis=1) for o in objects], axis=1
    )
    score = surface + 1e-3 * centre  # centre distance only breaks ties between touching boxes
    best = np.argmin(score, axis=1)
    within = surface[np.arange(len(best)), best] <= threshold
    return np.where(within, best, NO_OBJECT).astype(np.int64)
