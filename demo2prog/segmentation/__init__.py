"""Segmentation: the hand-action finite-state machine of the kb-PbD paper, and PickAndPlace.

Per frame, a hand is in one of the states Idle, Grasp, Move, Hold and Release:

    Idle    --grasp type leaves NoGrasp-->            Grasp
    Grasp   --speed > threshold-->                    Move
    Move    --speed < threshold - band-->             Hold      (and back on speed)
    Grasp/Move/Hold --grasp type returns to NoGrasp--> Release --> Idle

The machine is evaluated with array operations: within a grasp episode the state only
depends on whether the hand has been fast yet and whether it is fast now. Each grasp
episode with its release becomes a PickAndPlace composite action whose parameters
(picked object, place object, grasp type, poses, objects a hand tool worked on) are
read from the features and the object tracks.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from demo2prog.ir.features import NO_OBJECT, Features, HandFeatures
from demo2prog.ir.geometry import Pose, quat_to_matrix
from demo2prog.ir.recording import ObjectTrack
from demo2prog.ir.segments import CompositeAction, Primitive, PrimitiveKind, Segments
from demo2prog.perception.filters import drop_short_runs, schmitt
from demo2prog.perception.interaction import box_distance

STATES = [PrimitiveKind.IDLE, PrimitiveKind.GRASP, PrimitiveKind.MOVE, PrimitiveKind.HOLD, PrimitiveKind.RELEASE]
IDLE, GRASP, MOVE, HOLD, RELEASE = range(5)


@dataclass(frozen=True)
class ObjectGeometry:
    size: tuple[float, float, float] | None
    tip: tuple[float, float, float] | None  # working point of a hand tool, object frame


@dataclass(frozen=True)
class TableTop:
    """The cell's work surface: what an object rests on when no tracked object is under it."""

    id: str
    height: float  # m, world-frame z of the top


@dataclass(frozen=True)
class SegmentationOptions:
    velocity_threshold: float = 0.3  # m/s (the paper's epsilon): faster is Move
    velocity_band: float = 0.05  # m/s below the threshold before a Move ends (hysteresis)
    shortest_move: float = 0.1  # s; shorter bursts of speed are tracker noise
    min_episode: float = 0.3  # s; shorter grasp episodes are tracker noise
    release_time: float = 0.2  # s the Release state lasts at most after the hand reads as open
    settle_time: float = 0.3  # s after the release at which the placed object's pose is read
    support_gap: float = 0.02  # m between a placed object's bottom and its support's top
    tool_contact: float = 0.01  # m from a tool's working point to the object it works on
    grasp_distance: float = 0.03  # m from the grasp point to a picked object's box
    moved_distance: float = 0.005  # m an object must move to count as carried
    rest_window: float = 0.5  # s of tracked poses averaged for the pose a part was picked at
    bimanual_overlap: float = 0.5  # share of the shorter grasp two hands hold one object together to carry it together


def segment(
    features: Features,
    geometry: dict[str, ObjectGeometry],
    options: SegmentationOptions | None = None,
    segmenter=None,
    object_kinds: dict[str, str] | None = None,
    table: TableTop | None = None,
) -> Segments:
    """FSM grasp episodes and, with a learned `segmenter`, the motions it finds (merged).
    Objects picked from or put down on no tracked object rest on the `table` if it is
    just under them."""
    options = options or SegmentationOptions()
    result = Segments(source=features.source, start_ns=features.start_ns, velocity_threshold=options.velocity_threshold)
    for hand in sorted(features.hands, key=lambda h: h.side):
        states = hand_states(hand, options, features.holding(hand))
        primitives = _primitives(hand, states, features)
        episodes = _episodes(states)
        hand_actions: list[CompositeAction] = []
        for first, last in episodes:
            duration = (hand.t_ns[last] - hand.t_ns[first]) / 1e9
            if duration < options.min_episode:
                result.warnings.append(
                    f"{hand.side} hand: ignored a {duration:.2f}s grasp at t={(hand.t_ns[first] - features.start_ns) / 1e9:.2f}s (too short)"
                )
                continue
            action = _composite(hand, states, first, last, features, geometry, options, primitives)
            if action is None:
                result.warnings.append(
                    f"{hand.side} hand: grasp at t={(hand.t_ns[first] - features.start_ns) / 1e9:.2f}s with no object near the fingers"
                )
                continue
            hand_actions.append(action)
        if segmenter is not None:
            intervals = segmenter.intervals(hand, features, object_kinds or {})
            hand_actions = merge_motions(hand_actions, intervals, hand, features, options)
        result.actions += hand_actions
        result.primitives += primitives
    result.actions = join_bimanual(result.actions, options)
    rest_on_table(result.actions, geometry, table, options)
    _number(result)
    return result


def rest_on_table(actions: list[CompositeAction], geometry: dict[str, ObjectGeometry], table: TableTop | None, options: SegmentationOptions) -> None:
    """Where `_support` found nothing under a picked or placed object, the table is its
    support if its top lies between the object's bottom (less the support gap) and its
    centre: the table top reaches under the whole cell, so any object lying at its height
    lies on it. An object resting higher up on nothing tracked keeps no support."""
    if table is None:
        return
    for action in actions:
        if action.pick_object is None:
            continue
        size = _geometry(geometry, action.pick_object).size
        if action.pick_support is None and _on_table(action.pick_pose, size, table, options):
            action.pick_support = table.id
        if action.place_object is None and _on_table(action.place_pose, size, table, options):
            action.place_object = table.id


def _on_table(pose: Pose, size: tuple[float, float, float] | None, table: TableTop, options: SegmentationOptions) -> bool:
    bottom = pose.p[2] - (size[2] / 2 if size else 0.0)
    return bool(bottom - options.support_gap <= table.height <= pose.p[2])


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
                and _overlap(a.start_ns, a.end_ns, b.start_ns, b.end_ns) >= options.bimanual_overlap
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
    slid along its rail was grasped and put down). A Flip, Push or Turn interval becomes
    an action of its own, acting on the object near the fingers, and replaces grasp
    episodes it overlaps (grasping a crank knob is not picking the crank up).
    """
    out = list(actions)
    for interval in intervals:
        start, end = int(hand.t_ns[interval.first]), int(hand.t_ns[interval.last])
        overlapping = [a for a in out if _overlap(a.start_ns, a.end_ns, start, end) >= 0.5]
        if interval.motion == "MoveGrasped" and overlapping:
            for action in overlapping:
                action.motion = interval.motion
            continue
        manipulation = _manipulation(interval, hand, features, options)
        if manipulation is None:
            continue
        out = [a for a in out if a not in overlapping] + [manipulation]
    return sorted(out, key=lambda a: a.start_ns)


def _overlap(a0: int, a1: int, b0: int, b1: int) -> float:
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


def _episodes(states: np.ndarray) -> list[tuple[int, int]]:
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


def _primitives(hand: HandFeatures, states: np.ndarray, features: Features) -> list[Primitive]:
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


def _composite(
    hand: HandFeatures,
    states: np.ndarray,
    first: int,
    last: int,
    features: Features,
    geometry: dict[str, ObjectGeometry],
    options: SegmentationOptions,
    primitives: list[Primitive],
) -> CompositeAction | None:
    pick_object = _picked_object(hand, first, last, features, geometry, options)
    if pick_object is None:
        return None
    track = features.object(pick_object)
    start_ns, end_ns = int(hand.t_ns[first]), int(hand.t_ns[last])
    holding = states[first : last + 1] != RELEASE
    grasps = hand.grasp[first : last + 1][holding]
    grasp = features.grasp_classes[int(np.bincount(grasps, minlength=len(features.grasp_classes)).argmax())]
    pick_pose = _resting_pose(track, start_ns, options.rest_window)
    place_pose = _place_pose(hand, first, last, track, options)
    settle_ns = end_ns + int(options.settle_time * 1e9)
    place_object = _support(pick_object, place_pose, settle_ns, features.objects, geometry, options)
    pick_support = _support(pick_object, pick_pose, start_ns, features.objects, geometry, options)
    acts_on = _tool_targets(hand, states, first, last, track, features, geometry, options)
    for primitive in primitives:
        if start_ns <= primitive.start_ns and primitive.end_ns <= end_ns and primitive.kind != PrimitiveKind.IDLE:
            primitive.performs_on = pick_object
    return CompositeAction(
        id="",
        hand=hand.side,
        start_ns=start_ns,
        end_ns=end_ns,
        primitives=[],
        grasp_type=grasp,
        pick_object=pick_object,
        pick_support=pick_support,
        place_object=place_object,
        acts_on=[o for o in acts_on if o != place_object],
        pick_pose=pick_pose.rounded(),
        place_pose=place_pose.rounded(),
        release_hand_pose=Pose.from_arrays(hand.position[last], hand.orientation[last]).rounded(),
    )


def _picked_object(
    hand: HandFeatures, first: int, last: int, features: Features, geometry: dict[str, ObjectGeometry], options: SegmentationOptions
) -> str | None:
    """The object in the closing hand: of the objects at the grasp point when the hand
    closed, the one that then moved with the hand (else simply the nearest one)."""
    frames = np.arange(max(first - 3, 0), min(first + 6, last + 1))
    t_ns = hand.t_ns[frames]
    points = hand.grasp_point[frames][:, None]
    candidates = []
    for track in features.objects:
        distance = float(box_distance(points, track, _geometry(geometry, track.id).size, t_ns).min())
        if distance <= options.grasp_distance:
            start, end = track.pose_at(int(hand.t_ns[first])), track.pose_at(int(hand.t_ns[last]))
            moved = float(np.linalg.norm(end.p - start.p)) > options.moved_distance
            candidates.append((not moved, distance, track.id))
    return min(candidates)[2] if candidates else None


def _resting_pose(track: ObjectTrack, t_ns: int, window: float) -> Pose:
    """The object's pose at t_ns, averaged over the samples of the `window` seconds before
    it (tracker noise on an object at rest averages out)."""
    rows = (track.t_ns >= t_ns - int(window * 1e9)) & (track.t_ns <= t_ns)
    if rows.sum() < 2:
        return track.pose_at(t_ns)
    quaternions = track.orientation[rows]
    quaternions = quaternions * np.sign(quaternions @ quaternions[-1])[:, None]  # one hemisphere
    return Pose.from_arrays(track.position[rows].mean(axis=0), quaternions.mean(axis=0))


def _place_pose(hand: HandFeatures, first: int, last: int, track: ObjectTrack, options: SegmentationOptions) -> Pose:
    """Where the object came to rest: its tracked pose just after the release, or, if the
    tracker did not follow it, its pick pose carried along by the hand."""
    start_ns, end_ns = hand.t_ns[first], hand.t_ns[last]
    settle_ns = int(end_ns + options.settle_time * 1e9)
    followed = np.any((track.t_ns > start_ns) & (track.t_ns <= settle_ns))
    if followed:
        return track.pose_at(settle_ns)
    hand_at_grasp = Pose.from_arrays(hand.position[first], hand.orientation[first])
    hand_at_release = Pose.from_arrays(hand.position[last], hand.orientation[last])
    return hand_at_release.compose(track.pose_at(int(start_ns)).relative_to(hand_at_grasp))


def _support(
    object_id: str,
    pose: Pose,
    t_ns: int,
    objects: list[ObjectTrack],
    geometry: dict[str, ObjectGeometry],
    options: SegmentationOptions,
) -> str | None:
    """Where the object was put: the smallest object whose box holds its centre (a mug,
    a basin), else the highest object whose top is just below its bottom and whose
    footprint it overlaps (a brick overhanging the one under it still stands on it)."""
    own = _geometry(geometry, object_id).size
    bottom = pose.p[2] - (own[2] / 2 if own else 0.0)
    containers: list[tuple[float, str]] = []
    best, best_key = None, (-np.inf, 0.0)
    for track in objects:
        size = _geometry(geometry, track.id).size
        if track.id == object_id or size is None:
            continue
        other = track.pose_at(t_ns)
        local = quat_to_matrix(other.q).T @ (pose.p - other.p)
        half = np.asarray(size) / 2
        if np.all(np.abs(local) <= half):
            containers.append((float(np.prod(size)), track.id))
            continue
        top = other.p[2] + half[2]
        if not bottom - options.support_gap <= top <= pose.p[2]:
            continue
        overlap = _footprint_overlap(pose, own, other, size)
        key = (round(top, 4), overlap)  # the highest support first, then the largest overlap
        if overlap > 0 and key > best_key:
            best, best_key = track.id, key
    return min(containers)[1] if containers else best


def _footprint_overlap(pose: Pose, size: tuple[float, float, float] | None, support: Pose, support_size: tuple[float, float, float]) -> float:
    """Area (m^2) the object's footprint shares with the support's, in the support's frame
    (the object's footprint as the bounding rectangle of its turned corners)."""
    half = np.asarray(size[:2]) / 2 if size else np.zeros(2)
    corners = np.array([[sx * half[0], sy * half[1], 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    world = pose.p + corners @ quat_to_matrix(pose.q).T
    local = (world - support.p) @ quat_to_matrix(support.q)
    low, high = local[:, :2].min(axis=0), local[:, :2].max(axis=0)
    limit = np.asarray(support_size[:2]) / 2
    sides = np.minimum(high, limit) - np.maximum(low, -limit)
    return float(np.prod(np.maximum(sides, 0.0))) if np.all(sides > 0) else 0.0


def _tool_targets(
    hand: HandFeatures,
    states: np.ndarray,
    first: int,
    last: int,
    tool: ObjectTrack,
    features: Features,
    geometry: dict[str, ObjectGeometry],
    options: SegmentationOptions,
) -> list[str]:
    """Objects a hand tool's working point touched while the hand held still."""
    tip = _geometry(geometry, tool.id).tip
    if tip is None:
        return []
    hold = np.flatnonzero(states[first : last + 1] == HOLD) + first
    if len(hold) == 0:
        return []
    t_ns = hand.t_ns[hold]
    index = np.clip(np.searchsorted(tool.t_ns, t_ns, side="right") - 1, 0, len(tool.t_ns) - 1)
    tip_world = tool.position[index] + np.einsum("nij,j->ni", quat_to_matrix(tool.orientation[index]), np.asarray(tip))
    touched: list[str] = []
    others = [o for o in features.objects if o.id != tool.id]
    if not others:
        return []
    surface = np.stack([box_distance(tip_world[:, None], o, _geometry(geometry, o.id).size, t_ns)[:, 0] for o in others], axis=1)
    centre = np.stack([np.linalg.norm(tip_world - o.positions_at(t_ns), axis=1) for o in others], axis=1)
    best = np.argmin(surface + 1e-3 * centre, axis=1)
    contact = surface[np.arange(len(best)), best] <= options.tool_contact
    for k in np.unique(best[contact]):
        frames = int(np.count_nonzero(best[contact] == k))
        if frames >= 3:  # a touch that lasts, not a brush past
            touched.append(others[int(k)].id)
    return sorted(touched)


def _geometry(geometry: dict[str, ObjectGeometry], object_id: str) -> ObjectGeometry:
    return geometry.get(object_id, ObjectGeometry(None, None))


def _number(segments: Segments) -> None:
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
