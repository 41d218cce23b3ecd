"""Which object a hand interacts with: box distances to the fingertips, per frame."""

from __future__ import annotations

import numpy as np

from demo2prog.ir.features import NO_OBJECT
from demo2prog.ir.geometry import quat_to_matrix
from demo2prog.ir.recording import ObjectTrack
from demo2prog.perception.filters import schmitt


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
    surface, score = _distances(points, t_ns, objects, sizes)
    if surface.shape[1] == 0:
        return np.full(len(t_ns), NO_OBJECT, dtype=np.int64)
    best = np.argmin(score, axis=1)
    within = surface[np.arange(len(best)), best] <= threshold
    return np.where(within, best, NO_OBJECT).astype(np.int64)


def interacted_objects(
    points: np.ndarray,
    t_ns: np.ndarray,
    objects: list[ObjectTrack],
    sizes: dict[str, tuple[float, float, float]],
    holding: np.ndarray,
    enter: float,
    leave: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The object each frame's hand interacts with, with hysteresis.

    An object becomes interacted when a fingertip comes within `enter` of its box and
    stays so until the fingertips are further than `leave`; of several, the nearest wins.
    While the hand holds a grasp, the object it closed on stays its object, however near
    other objects come (a held part passing over a tray is still the held part).
    Returns the object index per frame and the fingertips' distance to its box.
    """
    surface, score = _distances(points, t_ns, objects, sizes)
    n = len(t_ns)
    if surface.shape[1] == 0 or n == 0:
        return np.full(n, NO_OBJECT, dtype=np.int64), np.full(n, np.inf)
    engaged = _hysteresis(surface, enter, leave)  # (N, M)
    best = np.argmin(np.where(engaged, score, np.inf), axis=1)
    current = _lock_while_holding(np.where(engaged.any(axis=1), best, NO_OBJECT).astype(np.int64), holding)
    distance = np.where(current >= 0, surface[np.arange(n), np.maximum(current, 0)], np.inf)
    return current, distance


def _distances(points, t_ns, objects, sizes) -> tuple[np.ndarray, np.ndarray]:
    """Surface distances (N, M) and a tie-breaking score (N, M)."""
    if not objects or len(t_ns) == 0:
        empty = np.zeros((len(t_ns), 0))
        return empty, empty
    surface = np.stack([box_distance(points, o, sizes.get(o.id), t_ns).min(axis=1) for o in objects], axis=1)
    centre = np.stack([np.linalg.norm(points.mean(axis=1) - o.positions_at(t_ns), axis=1) for o in objects], axis=1)
    return surface, surface + 1e-3 * centre  # centre distance only breaks ties between touching boxes


def _hysteresis(distance: np.ndarray, enter: float, leave: float) -> np.ndarray:
    """Per column: on below `enter`, off above `leave`, in between as the last decision."""
    return schmitt(distance <= enter, distance > leave)


def _lock_while_holding(current: np.ndarray, holding: np.ndarray) -> np.ndarray:
    """Within each run of holding frames, every frame takes the run's first object."""
    out = current.copy()
    starts = np.flatnonzero(holding & ~np.concatenate([[False], holding[:-1]]))
    ends = np.flatnonzero(holding & ~np.concatenate([holding[1:], [False]]))
    for start, end in zip(starts, ends):  # one iteration per grasp, not per frame
        seen = current[start : end + 1]
        found = seen[seen != NO_OBJECT]
        if len(found):
            out[start : end + 1] = found[0]
    return out
