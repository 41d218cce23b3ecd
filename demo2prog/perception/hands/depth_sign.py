"""The sign of a hand's depth, frame by frame (docs/perception.md, "Into the world frame").

From one camera, a hand and its mirror image in depth (each landmark's depth about the
hand's centre reversed) look almost alike: the estimator's world landmarks take one or
the other, and on real footage they change between the two in runs of frames (the
right hand of the real clip PrimitiveActions.mp4 turns its palm from the table to the
camera and back for 0.2-0.6 s at a time while it holds the mug still). A mirrored shape
is a hand of the other side: its palm faces the other way, and a held part's tilt,
taken from the palm, jumps by up to 180 degrees.

Per frame lifted without depth, both shapes are placed (PnP); of the two sequences of
choices, the one whose palm turns least from frame to frame is kept (Viterbi over the
frames of one side, the turn between consecutive frames in degrees, no cost across a gap
longer than `max_gap_s`), each frame paying PIXEL_COST degrees per pixel its choice
reprojects worse than the other, and MIRROR_COST degrees for a mirror: where continuity
does not decide (a hand that never changes), the estimator's reading stays.
"""

from __future__ import annotations

import numpy as np

from demo2prog import handmodel

MIRROR_COST = 1.0  # degrees a frame pays for taking its shape mirrored in depth
PIXEL_COST = 2.0  # degrees a frame pays per pixel its choice reprojects worse than the other


def mirrored_in_depth(shape: np.ndarray) -> np.ndarray:
    """The shape (21, 3, camera-aligned axes: z along the view) with its depth reversed about its centre."""
    out = shape.copy()
    out[:, 2] = 2.0 * shape[:, 2].mean() - shape[:, 2]
    return out


def smoothest(side: str, t_ns: np.ndarray, candidates: list[list[np.ndarray]], errors: list[np.ndarray], max_gap_s: float) -> np.ndarray:
    """Per frame (in time order) the index of the candidate landmarks (21, 3, world) to keep:
    0 the estimator's shape, 1 its mirror in depth (when the frame has one); `errors` their
    reprojection errors (px)."""
    count = len(candidates)
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    palms = np.full((count, 2, 3, 3), np.nan)
    for i, options in enumerate(candidates):
        palms[i, : len(options)] = handmodel.palm_frames(np.stack(options), side)
    reprojection = np.full((count, 2), np.inf)
    for i, error in enumerate(errors):
        reprojection[i, : len(error)] = error
    cost = PIXEL_COST * (reprojection - reprojection.min(axis=1, keepdims=True)) + np.array([0.0, MIRROR_COST])  # (N, 2) per frame
    turns = _turns(palms[:-1], palms[1:])  # (N - 1, 2, 2): from choice a at i to choice b at i + 1
    turns[np.diff(np.asarray(t_ns)) > max_gap_s * 1e9] = 0.0
    return _viterbi(cost, np.nan_to_num(turns, nan=np.inf))


def _turns(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(K, 2, 2) degrees between each choice's palm frame (K, 2, 3, 3) and each next one's."""
    relative = np.einsum("kaji,kbjl->kabil", before, after)  # before^T @ after
    cosine = (np.trace(relative, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def _viterbi(cost: np.ndarray, turns: np.ndarray) -> np.ndarray:
    """The choices (N,) minimising the frames' costs (N, 2) plus the turns (N - 1, 2, 2) between them."""
    total = cost[0].copy()
    back = np.zeros((len(cost), 2), dtype=np.int64)
    for i in range(1, len(cost)):
        through = total[:, None] + turns[i - 1]  # (from, to)
        back[i] = np.argmin(through, axis=0)
        total = through[back[i], [0, 1]] + cost[i]
    choice = np.zeros(len(cost), dtype=np.int64)
    choice[-1] = int(np.argmin(total))
    for i in range(len(cost) - 1, 0, -1):
        choice[i - 1] = back[i, choice[i]]
    return choice
