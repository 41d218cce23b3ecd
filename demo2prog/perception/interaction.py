"""Which object a hand interacts with: box distances to the fingertips, per frame."""

from __future__ import annotations

import numpy as np

from demo2prog.ir.features import NO_OBJECT
from demo2prog.ir.geometry import quat_to_matrix
from demo2prog.ir.recording import ObjectTrack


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
