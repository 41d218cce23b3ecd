"""The grasp signal the state machine reads: perception's flicker taken out of it.

The grasp type is read per frame, so one or two frames read as NoGrasp inside a carry
(the hand turning, fingers hidden, a slow insertion, a fast transport) or a short
dropout of the hand would end a grasp episode and start another on the same object.
Two rules keep such an episode whole (docs/segmentation.md, "Robust episodes"):

1. Hysteresis: an opening (the time from the last frame read as holding to the next)
   shorter than `shortest_opening` is bridged. A hand cannot let go of an object and
   close on it again that quickly.
2. Merging: two grasp episodes on the same object whose opening lasts at most
   `merge_gap` are one, unless the hand let go: the object rested through the opening
   while the palm moved more than `left_distance` away from it, in the object's own
   frame. A carried object moves with the hand (and the hand stays where it is in the
   object's frame); an object that was put down stays, and the hand leaves it. Where
   the tracker did not follow the held object, the hand alone tells: it was carrying
   the object if it opened while moving faster than the velocity threshold, else it
   let go if its palm moved more than `left_distance`.

Bridged frames take the grasp type held before the opening, so the state machine, the
primitives and the learned segmenter all see one grasp.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np

from demo2prog.ir.features import Features, HandFeatures
from demo2prog.ir.geometry import quat_to_matrix
from demo2prog.ir.recording import ObjectTrack
from demo2prog.segmentation.options import ObjectGeometry, SegmentationOptions
from demo2prog.segmentation.pick_place import picked_object


def steady_grasp(hand: HandFeatures, features: Features, geometry: dict[str, ObjectGeometry], options: SegmentationOptions) -> HandFeatures:
    """The hand with the openings of its grasp signal that both rules bridge filled in."""
    holding = features.holding(hand)
    seconds = (hand.t_ns - hand.t_ns[0]) / 1e9 if len(hand.t_ns) else np.zeros(0)
    bridged = bridge_short_openings(holding, seconds, options.shortest_opening)
    bridged = merge_episodes(hand, bridged, features, geometry, options)
    if np.array_equal(bridged, holding):
        return hand
    return replace(hand, grasp=_held_before(hand.grasp, bridged & ~holding))


def openings(holding: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(before, after): for each run of not-holding frames between two holding frames,
    the last holding frame before it and the first one after it."""
    held = np.flatnonzero(holding)
    gap = np.flatnonzero(np.diff(held) > 1)
    return held[gap], held[gap + 1]


def bridge_short_openings(holding: np.ndarray, seconds: np.ndarray, shortest: float) -> np.ndarray:
    """Rule 1: openings that last less than `shortest` seconds count as holding."""
    before, after = openings(holding)
    short = seconds[after] - seconds[before] < shortest
    return holding | _spans(len(holding), before[short] + 1, after[short])


def merge_episodes(
    hand: HandFeatures, holding: np.ndarray, features: Features, geometry: dict[str, ObjectGeometry], options: SegmentationOptions
) -> np.ndarray:
    """Rule 2: bridge an opening of at most `merge_gap` seconds between two grasp episodes
    on the same object if the hand did not let go of it."""
    before, after = openings(holding)
    gaps = (hand.t_ns[after] - hand.t_ns[before]) / 1e9
    if not np.any(gaps <= options.merge_gap):
        return holding
    firsts = np.concatenate([[np.flatnonzero(holding)[0]], after])  # episode k spans firsts[k]..lasts[k]
    lasts = np.concatenate([before, [np.flatnonzero(holding)[-1]]])

    @cache
    def episode_object(k: int) -> str | None:
        return picked_object(hand, int(firsts[k]), int(lasts[k]), features, geometry, options)

    keep = np.zeros(len(before), dtype=bool)
    for k in np.flatnonzero(gaps <= options.merge_gap):
        held = episode_object(k)
        if held is None:
            continue
        track = features.object(held)
        followed = bool(np.any((track.t_ns > hand.t_ns[firsts[k]]) & (track.t_ns <= hand.t_ns[before[k]])))
        # An object the tracker did not follow is not where its track says: the hand alone tells.
        same = held == episode_object(k + 1) if followed else True
        keep[k] = same and not let_go(hand, int(before[k]), int(after[k]), track, followed, options)
    return holding | _spans(len(holding), before[keep] + 1, after[keep])


def let_go(hand: HandFeatures, before: int, after: int, track: ObjectTrack, followed: bool, options: SegmentationOptions) -> bool:
    """Did the hand that held `track`'s object until frame `before` put it down and leave
    it before it closed again at `after`? It did if the object rested (moved at most
    `moved_distance`) while the palm moved more than `left_distance` in the object's
    frame. If the tracker did not `follow` the object while it was held, a hand that
    opened while moving was carrying it, and else the palm's way in the world counts."""
    frames = np.arange(before, after + 1)
    if followed:
        index = np.clip(np.searchsorted(track.t_ns, hand.t_ns[frames], side="right") - 1, 0, len(track.t_ns) - 1)
        centre = track.position[index]
        rested = np.max(np.linalg.norm(centre - centre[0], axis=1)) <= options.moved_distance
        palm = np.einsum("nji,nj->ni", quat_to_matrix(track.orientation[index]), hand.position[frames] - centre)
    else:
        rested = hand.speed[before] <= options.velocity_threshold
        palm = hand.position[frames]
    return bool(rested and np.max(np.linalg.norm(palm - palm[0], axis=1)) > options.left_distance)


def _spans(length: int, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """(length,) bool: true on [start, stop) of each span."""
    steps = np.zeros(length + 1, dtype=np.int64)
    np.add.at(steps, starts, 1)
    np.add.at(steps, stops, -1)
    return np.cumsum(steps[:-1]) > 0


def _held_before(grasp: np.ndarray, bridged: np.ndarray) -> np.ndarray:
    """The grasp types with each bridged frame taking the type of the frame before its opening."""
    source = np.maximum.accumulate(np.where(bridged, -1, np.arange(len(grasp))))
    return grasp[np.maximum(source, 0)]
