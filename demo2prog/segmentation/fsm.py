"""The hand-action finite-state machine of the kb-PbD paper.

Per frame, a hand is in one of the states Idle, Grasp, Move, Hold and Release:

    Idle    --grasp type leaves NoGrasp-->            Grasp
    Grasp   --speed > threshold-->                    Move
    Move    --speed < threshold - band-->             Hold      (and back on speed)
    Grasp/Move/Hold --grasp type returns to NoGrasp--> Release --> Idle

The machine is evaluated with array operations: within a grasp episode the state only
depends on whether the hand has been fast yet and whether it is fast now.
"""

from __future__ import annotations

import numpy as np

from demo2prog.ir.features import NO_OBJECT, Features, HandFeatures
from demo2prog.ir.geometry import Pose
from demo2prog.ir.segments import Primitive, PrimitiveKind
from demo2prog.perception.filters import drop_short_runs, schmitt
from demo2prog.segmentation.options import SegmentationOptions


STATES = [PrimitiveKind.IDLE, PrimitiveKind.GRASP, PrimitiveKind.MOVE, PrimitiveKind.HOLD, PrimitiveKind.RELEASE]
IDLE, GRASP, MOVE, HOLD, RELEASE = range(5)


def hand_states(hand: HandFeatures, options: SegmentationOptions, holding: np.ndarray | None = None) -> np.ndarray:
    """(N,) state index per frame; `holding` marks frames whose hand shape is a grasp
    (default: any grasp class but 0, NoGrasp)."""
    holding = hand.grasp != 0 if holding is None else holding
    t = (hand.t_ns - (hand.t_ns[0] if len(hand.t_ns) else 0)) / 1e9
    threshold = options.velocity_threshold
    fast = schmitt(hand.speed > threshold, hand.speed < threshold - options.velocity_band)
    fast = drop_short_runs(fast, t, options.shortest_move)
    run_id = np.cumsum(np.concatenate([[True], holding[1:] != holding[:-1]]))
    fast_count = np.cumsum(fast & holding)
    run_start = np.concatenate([[0], np.flatnonzero(run_id[1:] != run_id[:-1]) + 1])
    count_before_run = np.where(run_start > 0, fast_count[np.maximum(run_start - 1, 0)], 0)
    seen_fast = fast_count - np.repeat(count_before_run, np.diff(np.concatenate([run_start, [len(holding)]]))) > 0
    states = np.where(~holding, IDLE, np.where(~seen_fast, GRASP, np.where(fast, MOVE, HOLD)))
    # Release: the first frames after a grasp episode ends, while the hand is still slow.
    for end in np.flatnonzero(holding[:-1] & ~holding[1:]) + 1:
        k = end
        while k < len(states) and states[k] == IDLE and t[k] - t[end] <= options.release_time and not fast[k]:
            states[k] = RELEASE
            k += 1
        if k == end:  # the hand opened while moving: one Release frame marks it
            states[end] = RELEASE
    return states


def grasp_episodes(states: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) frame of each grasp episode including its Release frames."""
    active = states != IDLE
    edges = np.diff(np.concatenate([[0], active.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    episodes = []
    for start, end in zip(starts, ends):
        # A Release directly followed by a new Grasp splits into two episodes.
        cut = np.flatnonzero((states[start:end] == RELEASE) & (states[start + 1 : end + 1] == GRASP)) + start
        bounds = [start, *(cut + 1).tolist(), end + 1]
        episodes += [(a, b - 1) for a, b in zip(bounds[:-1], bounds[1:])]
    return episodes


def primitives_of(hand: HandFeatures, states: np.ndarray, features: Features) -> list[Primitive]:
    if len(states) == 0:
        return []
    change = np.flatnonzero(states[1:] != states[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change - 1, [len(states) - 1]])
    out = []
    for first, last in zip(starts, ends):
        state = int(states[first])
        grasp = np.bincount(hand.grasp[first : last + 1], minlength=len(features.grasp_classes)).argmax()
        near = hand.nearest_object[first : last + 1]
        near = near[near != NO_OBJECT]
        performs_on = features.object_ids[int(np.bincount(near).argmax())] if len(near) else None
        out.append(
            Primitive(
                id="",
                kind=STATES[state],
                hand=hand.side,
                start_ns=int(hand.t_ns[first]),
                end_ns=int(hand.t_ns[last]),
                grasp_type=features.grasp_classes[grasp],
                performs_on=performs_on,
                hand_pose=Pose.from_arrays(hand.position[last], hand.orientation[last]).rounded(),
            )
        )
    return out
