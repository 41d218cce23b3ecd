"""Objects the cell declares, found by the hand (docs/perception.md, "Objects found by the hand").

A part the cell declares by its class (and size) with no pose, that no tracker, /tf
frame or marker locates, gets its track from the hand that moved it. The stage runs
once the grasps are read and before the interacted objects are (perception.perceive):

- the grasp episodes of each hand as segmentation's state machine sees them
  (segmentation.hands.hand_episodes), taken in the order they begin; an episode counts
  if its grasp frame travelled `carry_distance` (the hand carried something) and no
  tracked object moved with it;
- the part it took: one it put down before, if the hand closed on it there (within the
  disc its footprint surely covers, grown by PUT_DOWN_REACH); else one not yet taken and
  in no other hand: the only one; of several, the one the images saw under the hand
  (`ObjectSightings`), then those whose class the ontologies take in the grasp type the
  hand made (kb.expected_grasps); if still several, a located error, or with
  `assume_order` the first the cell declares, with a warning. A carry no declared part
  is left for is a located error;
- its poses: while held it follows the grasp frame rigidly. The grasp frame stands for
  the TCP as lowering has it (z into the part, the fingers closing along x): its origin
  is the held point (the centroid of the grasp shape's contact landmarks), its z the
  palm's normal (out of the palm, into the held part), its x the direction of the
  fingers (the thumb closes on the index and middle fingertips along it, in the hand
  model's precision grasps); the part lies at the grasp frame composed with the inverse
  of its class's grasp offset, as lowering puts the TCP at the part's pose composed with
  the offset. Before its first grasp it rests where that grasp began, after each
  release where it was let go: upright (its yaw kept), dropped onto the table plane, the
  top of the object under it, or, let go inside a box it fits in, that box's floor.
  Where the images saw it lying still then (before the grasp; after the release, until
  the next grasp of either hand), it lies where they saw it (the median of its
  sightings, if within its half footprint and `sighting_reach` of the hand's): a hand
  placed without depth errs along the camera's rays by centimetres, a part on the table
  seen in the images by millimetres.

Every pose found so has the source `inferred-from-hand`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from demo2prog.cell import Cell
from demo2prog.collision.world import WALL
from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.features import Features, HandFeatures
from demo2prog.ir.geometry import Pose, quat_from_axis_angle, quat_from_rpy, quat_multiply, quat_normalize, quat_to_matrix
from demo2prog.ir.recording import ObjectTrack
from demo2prog.perception.appearance import ObjectSightings
from demo2prog.segmentation.fsm import IDLE, RELEASE
from demo2prog.segmentation.hands import hand_episodes
from demo2prog.segmentation.options import ObjectGeometry, SegmentationOptions, TableTop
from demo2prog.segmentation.pick_place import picked_object

INFERRED_FROM_HAND = "inferred-from-hand"  # ObjectTrack.source of the poses found here
FIXTURE_CLASS = "Fixture"  # a fixture stays where it is: no hand moves it, none is found by one
TOP_DOWN = Pose((0.0, 0.0, 0.0), tuple(quat_from_rpy(np.pi, 0.0, 0.0)))  # a part without a grasp: taken from above at its centre
TO_TCP = tuple(quat_from_axis_angle([0.0, 0.0, 1.0], np.pi / 2))  # palm axes -> TCP axes: x along the fingers, y across the palm
PUT_DOWN_REACH = 0.01  # m beyond a put-down part's inscribed disc a grasp may close to take it again
ROTATED = np.radians(5.0)  # a tracked object turned this far moved (a crank turned in place)
SIGHTING_MARGIN = 0.01  # m: two parts seen under the hand this close to equally far are both candidates
MIN_LYING_SIGHTINGS = 2  # sightings of a part lying still that place it where the images saw it


@dataclass(frozen=True)
class DeclaredPart:
    """A part the cell declares without a pose that nothing in the recording locates."""

    id: str
    owl_class: str
    size: tuple[float, float, float] | None
    grasp: Pose  # the TCP in the part's frame when grasped (the cell's grasp offset; TOP_DOWN if none)
    expected_grasps: tuple[str, ...] = ()  # grasp types the ontologies' actions take its class with (none: any)


@dataclass(frozen=True)
class HandInferenceOptions:
    segmentation: SegmentationOptions = field(default_factory=SegmentationOptions)
    assume_order: bool = False  # an ambiguous grasp takes the first part the cell declares (--assume-order)
    carry_distance: float = 0.05  # m the grasp frame travels while the hand carries something
    firm_distance: float = 0.02  # m from its median in the palm frame a held point may lie in a firm grasp
    closed_window: float = 0.2  # s after the hand closed over which its grasp frame is read (it has not lifted the part far)
    opening_window: float = 0.3  # s before it let go over which it is read (the hand holds still at the place)
    sighting_window: float = 1.0  # s before a grasp in which a sighting places a part
    sighting_reach: float = 0.03  # m beyond its half footprint a sighting may lie from the hand's grasp


@dataclass
class FoundObjects:
    """The stage's output: a track per declared part a hand carried, a note for each
    declared part, the warnings of --assume-order."""

    tracks: list[ObjectTrack]
    notes: list[str]
    warnings: list[str] = field(default_factory=list)


@dataclass
class _Grasp:
    """One grasp episode of a hand with its grasp frame per held frame."""

    side: str
    hand: HandFeatures
    first: int
    last: int
    held: np.ndarray  # frame indices the hand holds (the episode without its Release frames)
    grasp_type: str
    position: np.ndarray  # (K, 3) grasp frame per held frame
    orientation: np.ndarray  # (K, 4)
    start: Pose  # the grasp frame when the hand closed
    end: Pose  # and when it let go

    @property
    def start_ns(self) -> int:
        return int(self.hand.t_ns[self.first])

    @property
    def end_ns(self) -> int:
        return int(self.hand.t_ns[self.last])


@dataclass
class _Carry:
    """A part carried by one grasp: its pose when the hand closed, while held, when let go."""

    grasp: _Grasp
    start: Pose
    t_ns: np.ndarray  # (K,) the held frames after the first
    position: np.ndarray  # (K, 3)
    orientation: np.ndarray  # (K, 4)
    end: Pose
    released_ns: int


class _Untied(Exception):
    """A carry no declared part can be tied to, or one several could be."""


def declared_parts(cell: Cell, tracked: set[str], ancestors: Callable[[str], list[str]], grasps: Mapping[str, list[str]]) -> list[DeclaredPart]:
    """The cell's objects without a pose that nothing `tracked` locates, fixtures left out,
    in the order the cell declares them."""
    parts = []
    for declared in cell.objects:
        classes = ancestors(declared.owl_class)
        if declared.pose is not None or declared.id in tracked or FIXTURE_CLASS in classes:
            continue
        spec = cell.spec_for(declared.id, classes)
        grasp = spec.grasp.offset if spec.grasp is not None else TOP_DOWN
        parts.append(DeclaredPart(declared.id, declared.owl_class, spec.size, grasp, tuple(grasps.get(declared.owl_class, ()))))
    return parts


def objects_from_hand(
    demo: str,
    topic: str,
    features: Features,
    parts: list[DeclaredPart],
    geometry: dict[str, ObjectGeometry],
    table: TableTop | None,
    options: HandInferenceOptions | None = None,
    sightings: Mapping[str, ObjectSightings] | None = None,
) -> FoundObjects:
    """The tracks of the declared `parts` the hands of `features` carried (features with
    the grasps read; its objects the tracked ones, `geometry` their sizes). A carry that no
    part or several parts could be is a DemoError at the hand's `topic` and time."""
    options = options or HandInferenceOptions()
    finder = _Finder(features, parts, geometry, table, options, sightings or {})
    grasps = _carries(features, geometry, options)
    finder.grasp_starts = [g.start_ns for g in grasps]
    for grasp in grasps:
        try:
            finder.take(grasp)
        except _Untied as problem:
            where = Location(topic=topic, time_s=(grasp.start_ns - features.start_ns) / 1e9, detail=_span(grasp, features.start_ns))
            raise DemoError(demo, str(problem), where) from None
    return finder.found()


# ------------------------------------------------------------------------ grasps


def _carries(features: Features, geometry: dict[str, ObjectGeometry], options: HandInferenceOptions) -> list[_Grasp]:
    """The grasp episodes of both hands in which the hand carried something no tracker
    followed, in the order they began."""
    tracked = replace(features, objects=[o for o in features.objects if o.source != "cell"])  # the cell's fixtures stay put
    grasps = []
    for hand in sorted(features.hands, key=lambda h: h.side):
        if len(hand.t_ns) == 0:
            continue
        found = hand_episodes(hand, features, geometry, options.segmentation)
        for first, last in found.episodes:
            grasp = _grasp(found.hand, found.states, first, last, features, options)
            if grasp is not None and not _followed(grasp, tracked, geometry, options.segmentation):
                grasps.append(grasp)
    return sorted(grasps, key=lambda g: (g.start_ns, g.side))


def _grasp(hand: HandFeatures, states: np.ndarray, first: int, last: int, features: Features, options: HandInferenceOptions) -> _Grasp | None:
    """The episode with its grasp frames; None if the grasp frame stayed within
    `carry_distance` of where the hand closed (nothing was carried)."""
    held = np.flatnonzero((states[first : last + 1] != RELEASE) & (states[first : last + 1] != IDLE)) + first
    if len(held) == 0:
        return None
    position, orientation, firm = _grasp_frames(hand, held, options.firm_distance)
    seconds = (hand.t_ns[held] - hand.t_ns[held[0]]) / 1e9
    closed, opening = seconds <= options.closed_window, seconds >= seconds[-1] - options.opening_window
    start, end = _window_pose(position, orientation, closed, firm), _window_pose(position, orientation, opening, firm)
    if np.max(np.linalg.norm(position - start.p, axis=1)) < options.carry_distance:
        return None
    counts = np.bincount(hand.grasp[held], minlength=len(features.grasp_classes))
    return _Grasp(hand.side, hand, first, last, held, features.grasp_classes[int(counts.argmax())], position, orientation, start, end)


def _grasp_frames(hand: HandFeatures, frames: np.ndarray, firm_distance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grasp frame at each of `frames` (positions, orientations), and which frames
    hold the part firmly.

    The palm frame carries the held point's median in the palm frame (where the closed
    fingers hold the part) to the held point: a point the fingers' motion does not move
    as they close and open, but the palm's rotation, read from the landmarks frame by
    frame, turns that lever with a few degrees of noise. Where the fingers hold the part
    firmly (the held point within `firm_distance` of that median) the measured held
    point is the closer one and stands for the position."""
    rotation = quat_to_matrix(hand.orientation[frames])  # (K, 3, 3)
    in_palm = np.einsum("kji,kj->ki", rotation, hand.held_point[frames] - hand.position[frames])
    offset = np.median(in_palm, axis=0)
    firm = np.linalg.norm(in_palm - offset, axis=1) <= firm_distance
    carried = hand.position[frames] + rotation @ offset
    return np.where(firm[:, None], hand.held_point[frames], carried), quat_multiply(hand.orientation[frames], np.asarray(TO_TCP)), firm


def _window_pose(position: np.ndarray, orientation: np.ndarray, window: np.ndarray, firm: np.ndarray) -> Pose:
    """The grasp frame over a window of frames: over its firm frames if it has any."""
    rows = window & firm if np.any(window & firm) else window
    return _mean_pose(position[rows], orientation[rows])


def _mean_pose(position: np.ndarray, orientation: np.ndarray) -> Pose:
    """The median position and the mean rotation of a few frames (tracker noise averaged out)."""
    aligned = orientation * np.sign(orientation @ orientation[len(orientation) // 2])[:, None]
    return Pose.from_arrays(np.median(position, axis=0), quat_normalize(aligned.mean(axis=0)))


def _followed(grasp: _Grasp, tracked: Features, geometry: dict[str, ObjectGeometry], options: SegmentationOptions) -> bool:
    """Did a tracked object move with the hand at some time during the grasp (it is
    segmentation's to pick, not ours)? A tool put back where it was moved meanwhile."""
    object_id = picked_object(grasp.hand, grasp.first, grasp.last, tracked, geometry, options)
    if object_id is None:
        return False
    track = tracked.object(object_id)
    before = track.pose_at(grasp.start_ns)
    during = (track.t_ns > grasp.start_ns) & (track.t_ns <= grasp.end_ns)
    moved = np.linalg.norm(track.position[during] - before.p, axis=1)
    turned = 2 * np.arccos(np.minimum(1.0, np.abs(track.orientation[during] @ before.q)))
    return bool(np.any(moved > options.moved_distance) or np.any(turned > ROTATED))


def _span(grasp: _Grasp, start_ns: int) -> str:
    """Where a diagnostic points: "right hand grasp 1.00-11.57s"."""
    return f"{grasp.side} hand grasp {(grasp.start_ns - start_ns) / 1e9:.2f}-{(grasp.end_ns - start_ns) / 1e9:.2f}s"


def _told(grasp: _Grasp, start_ns: int) -> str:
    """How a note names a grasp: "the right hand's grasp at 1.00-11.57 s"."""
    return f"the {grasp.side} hand's grasp at {(grasp.start_ns - start_ns) / 1e9:.2f}-{(grasp.end_ns - start_ns) / 1e9:.2f} s"


# ------------------------------------------------------------------------ parts


class _Finder:
    """Ties the carries to the declared parts, one after the other, and keeps where each
    part rests."""

    def __init__(self, features: Features, parts: list[DeclaredPart], geometry: dict[str, ObjectGeometry], table: TableTop | None,
                 options: HandInferenceOptions, sightings: Mapping[str, ObjectSightings]):  # fmt: skip
        self.features = features
        self.parts = parts
        self.sizes = {k: g.size for k, g in geometry.items()} | {p.id: p.size for p in parts}
        self.table = table
        self.options = options
        self.sightings = sightings
        self.resting: dict[str, Pose] = {}  # part -> where it lies now (once a hand has taken it)
        self.left_at: dict[str, np.ndarray] = {}  # part -> where the hand's grasp frame left it (its sightings aside)
        self.grasp_starts: list[int] = []  # when each carry of either hand begins
        self.held_until: dict[str, int] = {}  # part -> when the hand holding it lets go
        self.carries: dict[str, list[_Carry]] = {}
        self.warnings: list[str] = []

    def take(self, grasp: _Grasp) -> None:
        part = self._put_down_here(grasp) or self._free_part(grasp)
        if part.id in self.resting:
            start = self.resting[part.id]
        else:
            start = self._at_rest(part, self._as_seen(part, grasp.start.compose(part.grasp.inverse()), self.features.start_ns, grasp.start_ns), grasp.start_ns)
        in_hand = grasp.start.inverse().compose(start)  # the part in the grasp frame, while held
        turned = quat_to_matrix(grasp.orientation)
        position = grasp.position + turned @ np.asarray(in_hand.position)
        orientation = quat_multiply(grasp.orientation, in_hand.q)
        released_ns = int(grasp.hand.t_ns[grasp.held[-1]]) + 1
        let_go = grasp.end.compose(in_hand)
        end = self._at_rest(part, self._as_seen(part, let_go, released_ns, self._next_grasp_after(released_ns)), released_ns)
        t_ns = grasp.hand.t_ns[grasp.held[1:]]
        self.carries.setdefault(part.id, []).append(_Carry(grasp, start, t_ns, position[1:], orientation[1:], end, released_ns))
        self.resting[part.id] = end
        self.left_at[part.id] = self._at_rest(part, let_go, released_ns).compose(Pose(part.grasp.position)).p
        self.held_until[part.id] = released_ns

    def _as_seen(self, part: DeclaredPart, pose: Pose, from_ns: int, to_ns: int) -> Pose:
        """`pose` (where the hand puts a part lying still from `from_ns` to `to_ns`) moved
        horizontally to where the images saw it then: the median of its sightings, when
        there are MIN_LYING_SIGHTINGS and they lie within the part's half footprint and
        `sighting_reach` of the hand's. Unchanged where the images did not see it so."""
        sightings = self.sightings.get(part.id)
        if sightings is None:
            return pose
        rows = (sightings.t_ns >= from_ns) & (sightings.t_ns <= to_ns) & (sightings.score > 0)
        if rows.sum() < MIN_LYING_SIGHTINGS:
            return pose
        seen = np.median(sightings.position[rows], axis=0)
        if not self._under_hand(part, float(np.linalg.norm((seen - pose.p)[:2]))):
            return pose
        return Pose((float(seen[0]), float(seen[1]), pose.position[2]), pose.orientation)

    def _next_grasp_after(self, t_ns: int) -> int:
        """When the first grasp of either hand after `t_ns` begins (the recording's end if none)."""
        return min((start for start in self.grasp_starts if start > t_ns), default=self.features.end_ns)

    def _free(self, part: DeclaredPart, t_ns: int) -> bool:
        return self.held_until.get(part.id, -1) < t_ns

    def _put_down_here(self, grasp: _Grasp) -> DeclaredPart | None:
        """A part a hand put down before, if this one closed on it where it lies: within
        the disc its footprint is sure to cover (its yaw, from the hand, is the least
        certain of its pose), grown by PUT_DOWN_REACH; the nearest of several."""
        near = []
        for part in self.parts:
            if part.id in self.resting and self._free(part, grasp.start_ns):
                distance = float(np.linalg.norm((grasp.start.p - self.left_at[part.id])[:2]))
                if distance <= _inscribed(part.size) + PUT_DOWN_REACH:
                    near.append((distance, part.id))
        return next(p for p in self.parts if p.id == min(near)[1]) if near else None

    def _free_part(self, grasp: _Grasp) -> DeclaredPart:
        """The part not yet taken that this grasp took (see the module's docstring)."""
        free = [p for p in self.parts if p.id not in self.resting and self._free(p, grasp.start_ns)]
        if not free:
            taken = ", ".join(p.id for p in self.parts) or "none"
            raise _Untied(f"the {grasp.side} hand carried something no declared part is left for (declared without a pose: {taken}; "
                          "each already taken, or in the other hand): declare the part it carried, or track it")  # fmt: skip
        candidates = self._seen_there(grasp, free)
        if not candidates:
            if self.options.assume_order:
                return self._assumed(grasp, free[0], free, "none is seen where it began")
            seen = ", ".join(f"{p.id} {self._seen_from(p, grasp) * 1000:.0f} mm away" for p in free)
            raise _Untied(f"the {grasp.side} hand carried something the images see none of the declared parts under (they saw {seen}, "
                          f"farther than each one's half footprint and {self.options.sighting_reach * 1000:.0f} mm)")  # fmt: skip
        candidates = _by_grasp_type(candidates, grasp.grasp_type)
        if len(candidates) == 1:
            return candidates[0]
        if self.options.assume_order:
            return self._assumed(grasp, candidates[0], candidates, "nothing tells them apart")
        raise _Untied(
            f"the {grasp.side} hand's grasp could have taken {_listed(candidates, 'or')} (declared without a pose; nothing tells them apart): "
            "track them, give them appearances, or compile with --assume-order to take them in the order the cell declares them"
        )

    def _seen_there(self, grasp: _Grasp, free: list[DeclaredPart]) -> list[DeclaredPart]:
        """The free parts the images saw where the grasp began, nearest first; if none was,
        those the images did not see elsewhere then."""
        near, unseen = [], []
        for part in free:
            distance = self._seen_from(part, grasp)
            if distance is None:
                unseen.append(part)
            elif self._under_hand(part, distance):
                near.append((distance, part))
        if not near:
            return unseen
        near.sort(key=lambda pair: pair[0])
        return [part for distance, part in near if distance - near[0][0] < SIGHTING_MARGIN]

    def _seen_from(self, part: DeclaredPart, grasp: _Grasp) -> float | None:
        """How far (m, horizontally) from where the grasp began the images saw the part in
        the `sighting_window` before; None: they did not see it then."""
        sightings = self.sightings.get(part.id)
        seen = sightings.seen_at(grasp.start_ns, int(self.options.sighting_window * 1e9)) if sightings is not None else None
        return None if seen is None else float(np.linalg.norm((seen - grasp.start.p)[:2]))

    def _under_hand(self, part: DeclaredPart, distance: float) -> bool:
        return distance <= _half_footprint(part.size) + self.options.sighting_reach

    def _assumed(self, grasp: _Grasp, part: DeclaredPart, candidates: list[DeclaredPart], why: str) -> DeclaredPart:
        self.warnings.append(f"{_told(grasp, self.features.start_ns)} could have taken {_listed(candidates, 'or')} ({why}): took {part.id}, the first the cell declares (--assume-order)")
        return part

    def _at_rest(self, part: DeclaredPart, pose: Pose, t_ns: int) -> Pose:
        """`pose` upright (its yaw kept) and dropped onto what is under it at t_ns."""
        half = part.size[2] / 2 if part.size else 0.0
        upright = Pose(pose.position, tuple(quat_from_axis_angle([0.0, 0.0, 1.0], _yaw(pose.q))))
        height = self.table.height if self.table is not None else pose.p[2] - half
        for other_pose, size in self._surfaces(part.id, t_ns):
            height = max(height, _surface_under(upright, part.size, other_pose, size, self.options.segmentation.support_gap))
        return Pose((pose.position[0], pose.position[1], height + half), upright.orientation)

    def _surfaces(self, part_id: str, t_ns: int) -> list[tuple[Pose, tuple[float, float, float]]]:
        """The boxes a part let go at t_ns may come to rest on: the tracked objects', and
        those of the parts found so far that lie somewhere then."""
        boxes = [(o.pose_at(t_ns), self.sizes.get(o.id)) for o in self.features.objects]
        boxes += [(pose, self.sizes.get(other)) for other, pose in self.resting.items() if other != part_id and self.held_until[other] < t_ns]
        return [(pose, size) for pose, size in boxes if size is not None]

    def _where_seen(self, part: DeclaredPart, grasp: _Grasp) -> str:
        """For a note: how far from the hand the images saw the part when the grasp began."""
        distance = self._seen_from(part, grasp)
        if distance is None or not self._under_hand(part, distance):
            return ""
        return f" (the images saw it {distance * 1000:.0f} mm from the hand's grasp then)"

    def found(self) -> FoundObjects:
        tracks, notes = [], []
        for part in self.parts:
            carries = self.carries.get(part.id)
            if not carries:
                notes.append(f"{part.id}: declared without a pose, and no hand carried it: left out")
                continue
            tracks.append(_track(part, carries, self.features.start_ns))
            grasps = " and ".join(_told(c.grasp, self.features.start_ns) + self._where_seen(part, c.grasp) for c in carries)
            notes.append(f"{part.id}: inferred from {grasps}: start {_point(carries[0].start)}, end {_point(carries[-1].end)}")
        return FoundObjects(tracks, notes, self.warnings)


def _by_grasp_type(parts: list[DeclaredPart], grasp_type: str) -> list[DeclaredPart]:
    """The parts whose class is taken in this grasp type; else those whose class is taken
    in any; else all of them."""
    expecting = [p for p in parts if grasp_type in p.expected_grasps]
    return expecting or [p for p in parts if not p.expected_grasps] or parts


def _surface_under(part: Pose, part_size: tuple[float, float, float] | None, pose: Pose, size: tuple[float, float, float], gap: float) -> float:
    """The height an upright part (`part`, `part_size`) let go there comes to rest at on
    the box (`pose`, `size`): its top, if the part's footprint overlaps the box's and the
    part's bottom is at most `gap` below that top (a strip across a row of blocks rests on
    them); else, let go inside it with its centre over it, its floor (WALL thick, as the
    collision model has a container) if the part's footprint fits within its walls;
    -inf if the box holds it neither way (a neighbour on a rail it lies beside)."""
    half = np.asarray(size) / 2
    own = np.asarray(part_size) / 2 if part_size else np.zeros(3)
    bottom = part.p[2] - own[2]
    top, floor = pose.p[2] + half[2], pose.p[2] - half[2]
    to_box = quat_to_matrix(pose.q).T
    if bottom >= top - gap:
        corners = np.array([[sx * own[0], sy * own[1], 0.0] for sx in (-1, 0, 1) for sy in (-1, 0, 1)])  # and edge midpoints, centre
        local = (part.p + corners @ quat_to_matrix(part.q).T - pose.p) @ to_box.T
        return float(top) if np.any(np.all(np.abs(local[:, :2]) <= half[:2], axis=1)) else -np.inf
    centre = to_box @ (part.p - pose.p)
    wall = min(WALL, *(half / 2))
    fits = bool(np.all(np.sort(2 * own[:2]) <= np.sort(2 * half[:2] - 2 * wall)))
    if np.all(np.abs(centre[:2]) <= half[:2]) and bottom >= floor - gap and fits:
        return float(floor + wall)
    return -np.inf


def _yaw(q: np.ndarray) -> float:
    """The turn about the world's z axis of a rotation (its twist about z)."""
    if abs(q[2]) < 1e-9 and abs(q[3]) < 1e-9:  # half a turn about a horizontal axis: read the x axis
        x_axis = quat_to_matrix(q)[:, 0]
        return float(np.arctan2(x_axis[1], x_axis[0]))
    return float(2 * np.arctan2(q[2], q[3]))


def _inscribed(size: tuple[float, float, float] | None) -> float:
    """The radius of the disc about its centre that a box's footprint covers, turned any way."""
    return float(min(size[:2]) / 2) if size else 0.0


def _half_footprint(size: tuple[float, float, float] | None) -> float:
    return float(np.hypot(size[0], size[1]) / 2) if size else 0.0


def _track(part: DeclaredPart, carries: list[_Carry], start_ns: int) -> ObjectTrack:
    """At rest from the recording's start where the first grasp began; carried; at rest
    where each release left it."""
    t_ns, poses = [start_ns], [carries[0].start]
    for carry in carries:
        t_ns.append(carry.grasp.start_ns)
        poses.append(carry.start)
        t_ns += carry.t_ns.tolist()
        poses += [Pose.from_arrays(p, q) for p, q in zip(carry.position, carry.orientation)]
        t_ns.append(carry.released_ns)
        poses.append(carry.end)
    keep = np.concatenate([[True], np.diff(t_ns) > 0])  # a grasp at the very first frame rests there only once
    stamps = np.asarray(t_ns)[keep]
    kept = [pose for pose, k in zip(poses, keep) if k]
    return ObjectTrack(
        part.id, part.owl_class, stamps, np.array([p.position for p in kept]), np.array([p.orientation for p in kept]), source=INFERRED_FROM_HAND
    )


def _listed(parts: list[DeclaredPart], last: str = "and") -> str:
    names = [p.id for p in parts]
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} {last} {names[-1]}"


def _point(pose: Pose) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in pose.position) + ")"
