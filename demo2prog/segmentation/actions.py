"""The actions of a demonstration from each hand's grasp episodes: two hands carrying one
object together, the learned segmenter's motions folded in, ids in time order."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from demo2prog.ir.features import NO_OBJECT, Features, HandFeatures
from demo2prog.ir.geometry import Pose, quat_to_matrix
from demo2prog.ir.recording import ObjectTrack
from demo2prog.ir.segments import CompositeAction, Segments
from demo2prog.segmentation.options import SegmentationOptions


def join_bimanual(actions: list[CompositeAction], options: SegmentationOptions) -> list[CompositeAction]:
    """One action of both hands where the left and the right hand held the same object at
    the same time (carried it together): the pair becomes an action with hand "both", from
    the first grasp to the last release."""
    left = [a for a in actions if a.hand == "left" and a.pick_object is not None]
    right = [a for a in actions if a.hand == "right" and a.pick_object is not None]
    joined: list[CompositeAction] = []
    used: set[int] = set()
    for a in left:
        partner = next(
            (
                b
                for b in right
                if id(b) not in used
                and b.pick_object == a.pick_object
                and overlap_share(a.start_ns, a.end_ns, b.start_ns, b.end_ns) >= options.bimanual_overlap
            ),
            None,
        )
        if partner is None:
            continue
        used |= {id(a), id(partner)}
        joined.append(_both_hands(a, partner))
    return sorted([a for a in actions if id(a) not in used] + joined, key=lambda a: (a.start_ns, a.hand))


def _both_hands(left: CompositeAction, right: CompositeAction) -> CompositeAction:
    """The object's poses come from its own track, so either hand's reading is the same;
    the place object is the one both hands agree on, else the left hand's."""
    last = left if left.end_ns >= right.end_ns else right
    return replace(
        left,
        hand="both",
        start_ns=min(left.start_ns, right.start_ns),
        end_ns=max(left.end_ns, right.end_ns),
        place_object=left.place_object if left.place_object is not None else right.place_object,
        acts_on=sorted(set(left.acts_on) | set(right.acts_on)),
        place_pose=last.place_pose,
        motion=left.motion or right.motion,
    )


def merge_motions(actions: list[CompositeAction], intervals, hand: HandFeatures, features: Features, options: SegmentationOptions) -> list[CompositeAction]:
    """Fold the learned segmenter's motion intervals into the grasp episodes.

    A MoveGrasped interval gives its motion to the grasp episode it overlaps (the stage
    slid along its rail was grasped and put down), unless the episode tilted its object
    (the track's Tilt stays); one that overlaps none is dropped (a hand resting by a part
    the other hand carries grasps nothing). A Flip, Push or Turn interval becomes
    an action of its own, acting on the object near the fingers, and replaces grasp
    episodes it overlaps (grasping a crank knob is not picking the crank up), unless one of
    them carried its object (put it down elsewhere, or tilted it): then the hand moved the
    object, and the interval is dropped (a mug tilted to pour is not a turned handle).
    """
    out = list(actions)
    for interval in intervals:
        start, end = int(hand.t_ns[interval.first]), int(hand.t_ns[interval.last])
        overlapping = [a for a in out if overlap_share(a.start_ns, a.end_ns, start, end) >= 0.5]
        if interval.motion == "MoveGrasped":
            for action in overlapping:
                action.motion = action.motion if action.tilt is not None else interval.motion
            continue  # without a grasp episode of this hand there is nothing it moved grasped
        if any(_carried(a, options) for a in overlapping):
            continue  # the object went with the hand: a carry (a pour), not a turn of something that stays
        manipulation = _manipulation(interval, hand, features, options)
        if manipulation is None:
            continue
        out = [a for a in out if a not in overlapping] + [manipulation]
    return sorted(out, key=lambda a: a.start_ns)


def _carried(action: CompositeAction, options: SegmentationOptions) -> bool:
    """Whether a grasp episode carried its object: tilted it, or put it down elsewhere."""
    if action.pick_object is None:
        return False
    moved = float(np.linalg.norm(action.place_pose.p - action.pick_pose.p)) > options.moved_distance
    return moved or action.tilt is not None


def overlap_share(a0: int, a1: int, b0: int, b1: int) -> float:
    """Intersection over the shorter of the two spans."""
    shorter = max(min(a1 - a0, b1 - b0), 1)
    return max(0, min(a1, b1) - max(a0, b0)) / shorter


def _manipulation(interval, hand: HandFeatures, features: Features, options: SegmentationOptions) -> CompositeAction | None:
    first, last = interval.first, interval.last
    near = hand.nearest_object[first : last + 1]
    near = near[near != NO_OBJECT]
    if len(near) == 0:
        return None
    target = features.object_ids[int(np.bincount(near).argmax())]
    track = features.object(target)
    start, end = int(hand.t_ns[first]), int(hand.t_ns[last])
    grasp = features.grasp_classes[int(np.bincount(hand.grasp[first : last + 1]).argmax())]
    after = track.pose_at(end + int(options.settle_time * 1e9))
    return CompositeAction(
        id="",
        hand=hand.side,
        start_ns=start,
        end_ns=end,
        primitives=[],
        grasp_type=grasp,
        pick_object=None,
        pick_support=None,
        place_object=None,
        acts_on=[target],
        pick_pose=track.pose_at(start).rounded(),
        place_pose=after.rounded(),
        release_hand_pose=Pose.from_arrays(hand.position[last], hand.orientation[last]).rounded(),
        motion=interval.motion,
        rotation=_turned(track, start, end) if interval.motion == "Turn" else None,
    )


def _turned(track: ObjectTrack, start: int, end: int) -> float:
    """Signed angle (rad) the object turned about its own z axis, unwrapped over the samples."""
    rows = (track.t_ns >= start) & (track.t_ns <= end)
    if rows.sum() < 2:
        return 0.0
    first = quat_to_matrix(track.orientation[rows][0])
    axes = quat_to_matrix(track.orientation[rows])[:, :, 0]  # x axes over time
    local = axes @ first  # x axis in the first frame: rows are (x, y, z) components
    yaw = np.unwrap(np.arctan2(local[:, 1], local[:, 0]))
    return round(float(yaw[-1] - yaw[0]), 4)


def number_segments(segments: Segments) -> None:
    """Stable ids in time order, and each action's list of primitives."""
    segments.primitives.sort(key=lambda p: (p.start_ns, p.hand))
    segments.actions.sort(key=lambda a: (a.start_ns, a.hand))
    for i, primitive in enumerate(segments.primitives, 1):
        primitive.id = f"p{i:03d}"
    for i, action in enumerate(segments.actions, 1):
        action.id = f"a{i:02d}"
        action.primitives = [
            p.id
            for p in segments.primitives
            if action.hand in (p.hand, "both") and action.start_ns <= p.start_ns and p.end_ns <= action.end_ns
        ]
