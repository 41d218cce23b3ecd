"""Estimated hands into the world frame, in metres (docs/perception.md, "Into the world frame").

Input: the estimator's `HandFrame`s, each with the depth image registered to its colour
image when there is one, the camera model (intrinsics, distortion) and the camera's pose
at each frame (`perception.camera_poses`). Output: one `HandTrack` per side, world
frame, as /demo/hands gives it, so the rest of the pipeline is unchanged.

1. Per hand and frame: the viewing rays of its image landmarks (undistorted), and with
   depth each landmark's depth (hands/depth.py); a depth image is read once, not held.
2. The hand's size, one for the recording (one operator, one hand length): `hand_length`
   when given; else measured in depth (per frame, the median ratio of the distances
   between palm landmarks in depth to the same distances in the world landmarks; the
   median over the frames); else DEFAULT_HAND_LENGTH. Each frame's world landmarks are
   scaled to it: by the sum of their 20 bones (a hand's size in any pose, whatever the
   model's scale in that frame), times the recording's median proportion of the length
   from the wrist along the middle finger to its tip to that sum.
   Without depth this scale sets every distance from the camera: a hand 5 % longer than
   assumed is placed 5 % further away.
3. Per hand and frame: the scaled shape's pose in the camera (PnP, hands/pnp.py); each
   landmark on its viewing ray at the placed shape's depth (so across the image it stays
   where the image shows it); with depth, fused with the measured depths (hands/depth.py).
   Without depth, the shape mirrored in depth is placed too, and per side the choices
   that keep the palm turning least from frame to frame are kept (hands/depth_sign.py).
4. Into the world frame with the camera's pose at that frame. A hand placed without depth
   whose lowest landmark lies under the table's top (within its footprint) is moved along
   the viewing rays towards the camera until it rests on the top: a hand does not go
   through the table, and the size-from-shape depth errs by 10-30 % when the pose
   foreshortens the hand (a curled grasp, a hand seen edge on).
5. Per side, over each run of frames without a gap longer than `max_gap_s`: the
   perception filters (a Hampel filter for outliers, then a moving average) on the 63
   coordinates.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from demo2prog.ir.recording import HandTrack
from demo2prog.perception.camera_poses import CameraPoses
from demo2prog.perception.filters import hampel, moving_average
from demo2prog.perception.hands import depth as depth_lifting
from demo2prog.perception.hands.bounds import HAND_LENGTH_RANGE
from demo2prog.perception.hands.depth import BONES, NOMINAL_HAND_LENGTH, DepthOptions
from demo2prog.perception.hands.depth_sign import mirrored_in_depth, smoothest
from demo2prog.perception.hands.estimator import HandFrame
from demo2prog.perception.hands.pnp import PnpOptions, hand_pose
from demo2prog.perception.markers import CameraModel

# Average adult hand length (wrist crease to the tip of the middle finger): about 0.19 m for
# men and 0.17 m for women in anthropometric surveys; an operator's may be 10 % off it.
DEFAULT_HAND_LENGTH = 0.18
MIDDLE_CHAIN = [0, 9, 10, 11, 12]  # wrist, middle finger MCP, PIP, DIP, tip
PALM = [0, 1, 5, 9, 13, 17]  # wrist, thumb CMC, finger MCPs: the hand's stiff part
PALM_PAIRS = [(a, b) for i, a in enumerate(PALM) for b in PALM[i + 1 :]]
MIN_PALM_DEPTHS = 3  # palm landmarks with depth a frame needs to measure the hand's size


@dataclass(frozen=True)
class LiftingOptions:
    hand_length: float | None = None  # m, wrist crease to middle fingertip; None: from depth, else the default
    min_depth_frames: int = 10  # frames measuring the hand in depth before that measure is used
    hampel_window: int = 9
    hampel_sigmas: float = 3.0
    average_window: int = 3
    max_gap_s: float = 0.25  # frames further apart are filtered as separate runs
    pnp: PnpOptions = field(default_factory=PnpOptions)
    depth: DepthOptions = field(default_factory=DepthOptions)

    def __post_init__(self) -> None:
        low, high = HAND_LENGTH_RANGE
        if self.hand_length is not None and not low <= self.hand_length <= high:
            raise ValueError(f"hand_length is {low:g}..{high:g} m (wrist crease to middle fingertip), not {self.hand_length:g}")
        if self.min_depth_frames < 1 or self.hampel_window < 1 or self.average_window < 1 or self.max_gap_s < 0:
            raise ValueError("LiftingOptions: min_depth_frames, hampel_window, average_window >= 1, max_gap_s >= 0")


@dataclass(frozen=True)
class TableSurface:
    """The table's top face, which no hand goes through: a plane at `height` (world z), bounded
    by the table's footprint when its pose and size are known."""

    height: float  # m, world-frame z of the top
    world_table: np.ndarray | None = None  # (4, 4) the table's frame (centred on its footprint); None: no edges
    half_extent: tuple[float, float] = (np.inf, np.inf)  # m, half the footprint along the table's x and y

    def covers(self, points: np.ndarray) -> np.ndarray:
        """(N,) which world points (N, 3) lie over the footprint."""
        if self.world_table is None:
            return np.ones(len(points), dtype=bool)
        local = (points - self.world_table[:3, 3]) @ self.world_table[:3, :3]
        return (np.abs(local[:, 0]) <= self.half_extent[0]) & (np.abs(local[:, 1]) <= self.half_extent[1])


@dataclass
class SideCounts:
    seen: int = 0  # frames the estimator found the hand in
    lifted: int = 0
    with_depth: int = 0  # of them, frames with at least half the landmarks from depth
    on_table: int = 0  # of them, frames placed under the table without depth, moved onto it
    mirrored: int = 0  # of them, frames whose shape was taken mirrored in depth (hands/depth_sign.py)
    no_camera_pose: int = 0  # dropped: the camera's pose unknown at that frame
    no_solution: int = 0  # dropped: PnP found the hand in front of the camera nowhere


@dataclass
class LiftedHands:
    tracks: list[HandTrack]  # one per side seen, left first
    hand_length: float  # m, the one every hand was scaled to
    hand_length_source: str  # "given", "measured in depth in 212 frames", "assumed"
    counts: dict[str, SideCounts]
    warnings: list[str] = field(default_factory=list)

    def note(self, camera: str) -> str:
        sides = ", ".join(
            f"{side} {c.lifted} of {c.seen} frames ({c.with_depth} with depth)" for side, c in sorted(self.counts.items())
        )
        rested = [f"{side} {c.on_table}" for side, c in sorted(self.counts.items()) if c.on_table]
        table = f"; frames under the table moved onto it: {', '.join(rested)}" if rested else ""
        turned = [f"{side} {c.mirrored}" for side, c in sorted(self.counts.items()) if c.mirrored]
        mirrored = f"; shapes taken mirrored in depth: {', '.join(turned)}" if turned else ""
        return f"hands lifted into the world frame ({camera}; hand length {self.hand_length:.3f} m, {self.hand_length_source}): {sides or 'none seen'}{table}{mirrored}"


@dataclass
class _Placed:
    """One hand in one frame placed in the world: the readings to choose from (hands/depth_sign.py)."""

    t_ns: int
    score: float
    candidates: list[np.ndarray]  # (21, 3) world: the estimator's shape, and without depth its mirror in depth
    errors: np.ndarray  # (len(candidates),) px, each one's reprojection error
    depth_placed: bool  # at least half the landmarks from depth
    camera_position: np.ndarray  # (3,) world


@dataclass
class _Sighting:
    """One hand in one frame, as lifting needs it."""

    t_ns: int
    side: str
    score: float
    pixels: np.ndarray  # (21, 2) distorted image
    world: np.ndarray  # (21, 3) m about the hand's centre
    skin: np.ndarray | None  # (21,) m, depth of the skin at each landmark; None without a depth image


def lift_hands(
    frames: Iterable[tuple[HandFrame, np.ndarray | None]],
    camera: CameraModel,
    poses: CameraPoses,
    options: LiftingOptions | None = None,
    table: TableSurface | None = None,
) -> LiftedHands:
    """World-frame hand tracks from the estimator's frames, each with its registered depth
    image or None; `table`, when known, is a floor for hands placed without depth."""
    options = options or LiftingOptions()
    sightings = _sightings(frames, options.depth)
    rays = _rays(sightings, camera)
    size, warnings = hand_size(sightings, rays, options)
    counts: dict[str, SideCounts] = {}
    placed: dict[str, list[_Placed]] = {}
    for sighting, ray in zip(sightings, rays):
        count = counts.setdefault(sighting.side, SideCounts())
        count.seen += 1
        world_camera = poses.at(sighting.t_ns)
        if world_camera is None:
            count.no_camera_pose += 1
            continue
        readings = _in_camera(sighting, ray, size, camera, options)
        if not readings:
            count.no_solution += 1
            continue
        in_world = [points @ world_camera[:3, :3].T + world_camera[:3, 3] for points, _, _ in readings]
        depth_placed = readings[0][1].sum() * 2 >= len(readings[0][1])
        errors = np.array([rms for _, _, rms in readings])
        placed.setdefault(sighting.side, []).append(_Placed(sighting.t_ns, sighting.score, in_world, errors, depth_placed, world_camera[:3, 3]))
    lifted: dict[str, list[tuple[int, float, np.ndarray]]] = {}
    for side, frames_of_side in placed.items():
        count = counts[side]
        choices = smoothest(side, np.array([f.t_ns for f in frames_of_side]), [f.candidates for f in frames_of_side], [f.errors for f in frames_of_side], options.max_gap_s)
        for frame, choice in zip(frames_of_side, choices):
            world = frame.candidates[choice]
            count.lifted += 1
            count.with_depth += int(frame.depth_placed)
            count.mirrored += int(choice)
            if table is not None and not frame.depth_placed:
                world, moved = rest_on_table(world, frame.camera_position, table)
                count.on_table += int(moved)
            lifted.setdefault(side, []).append((frame.t_ns, frame.score, world))
    tracks = [_track(side, rows, options) for side, rows in sorted(lifted.items())]
    return LiftedHands(tracks, size.length, size.source, counts, warnings)


def _sightings(frames: Iterable[tuple[HandFrame, np.ndarray | None]], options: DepthOptions) -> list[_Sighting]:
    out = []
    for frame, depth in frames:
        if depth is not None and depth.shape != (frame.height, frame.width):
            raise ValueError(f"a depth image registered to {frame.width} x {frame.height} colour images has their size, not {depth.shape[1]} x {depth.shape[0]}")
        for hand in frame.hands:
            pixels = np.ascontiguousarray(hand.image_landmarks[:, :2], dtype=np.float64)
            skin = depth_lifting.skin_depths(depth, pixels, options) if depth is not None else None
            out.append(_Sighting(frame.t_ns, hand.side, float(hand.score), pixels, np.ascontiguousarray(hand.world_landmarks, dtype=np.float64), skin))
    return out


def _rays(sightings: list[_Sighting], camera: CameraModel) -> np.ndarray:
    """(M, 21, 3) undistorted viewing rays (z = 1) of every sighting's landmarks, in one call."""
    import cv2

    if not sightings:
        return np.zeros((0, 21, 3))
    pixels = np.concatenate([s.pixels for s in sightings]).reshape(-1, 1, 2)
    normalised = cv2.undistortPoints(pixels, camera.intrinsics, camera.distortion).reshape(len(sightings), -1, 2)
    return np.concatenate([normalised, np.ones(normalised.shape[:2] + (1,))], axis=2)


# ------------------------------------------------------------------ the hand's size


@dataclass(frozen=True)
class HandSize:
    """One hand length for the recording, and the world landmarks' proportions to scale each frame's shape by."""

    length: float  # m, wrist crease to middle fingertip
    source: str
    chain_per_skeleton: float  # median middle-finger chain over median sum of all 20 bones

    def scale(self, world: np.ndarray) -> float:
        """The factor taking one frame's world landmarks (21, 3) to the operator's hand."""
        return self.length / (self.chain_per_skeleton * max(float(skeleton_lengths(world[None])[0]), 1e-6))


def chain_lengths(world: np.ndarray) -> np.ndarray:
    """(M,) lengths from the wrist along the middle finger to its tip of landmarks (M, 21, 3)."""
    return np.linalg.norm(np.diff(world[:, MIDDLE_CHAIN], axis=1), axis=2).sum(axis=1)


def skeleton_lengths(world: np.ndarray) -> np.ndarray:
    """(M,) sums of the 20 bone lengths of landmarks (M, 21, 3): a hand's size in any pose."""
    return np.linalg.norm(world[:, BONES[:, 1]] - world[:, BONES[:, 0]], axis=2).sum(axis=1)


def hand_size(sightings: list[_Sighting], rays: np.ndarray, options: LiftingOptions) -> tuple[HandSize, list[str]]:
    """The operator's hand length, where it came from, and a warning when it is assumed."""
    world = np.stack([s.world for s in sightings]) if sightings else np.zeros((0, 21, 3))
    skeleton = skeleton_lengths(world)
    proportion = float(np.median(chain_lengths(world)) / np.median(skeleton)) if sightings else 0.5
    if options.hand_length is not None:
        return HandSize(options.hand_length, "given", proportion), []
    measured = [r * size for r, size in zip((_palm_ratio(s, ray) for s, ray in zip(sightings, rays)), skeleton) if r is not None]
    if len(measured) >= options.min_depth_frames:
        return HandSize(proportion * float(np.median(measured)), f"measured in depth in {len(measured)} frames", proportion), []
    warning = (
        f"the operator's hand length is unknown: {DEFAULT_HAND_LENGTH:g} m, an average adult's, sets the hands' distances "
        "from the camera (10 % off it, they are 10 % off); measure the hand (wrist crease to middle fingertip) and give it"
    )
    return HandSize(DEFAULT_HAND_LENGTH, "assumed", proportion), [warning]


def _palm_ratio(sighting: _Sighting, rays: np.ndarray) -> float | None:
    """How many times larger the palm is in depth than in the world landmarks, or None."""
    if sighting.skin is None:
        return None
    depths = depth_lifting.landmark_depths(sighting.skin, rays, NOMINAL_HAND_LENGTH)
    if np.isfinite(depths[PALM]).sum() < MIN_PALM_DEPTHS:
        return None
    pairs = [(a, b) for a, b in PALM_PAIRS if np.isfinite(depths[a]) and np.isfinite(depths[b])]
    index_a, index_b = np.array(pairs).T
    measured = rays * depths[:, None]
    in_depth = np.linalg.norm(measured[index_a] - measured[index_b], axis=1)
    in_shape = np.linalg.norm(sighting.world[index_a] - sighting.world[index_b], axis=1)
    usable = in_shape > 1e-3
    return float(np.median(in_depth[usable] / in_shape[usable])) if usable.any() else None


# ------------------------------------------------------------------ one hand in one frame


def _in_camera(sighting: _Sighting, rays: np.ndarray, size: HandSize, camera: CameraModel, options: LiftingOptions) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The readings of the hand in the camera frame: landmarks (21, 3), which of them came
    from depth, the reprojection error (px). Without depth, the shape and its mirror in
    depth (hands/depth_sign.py); none without a pose."""
    shape = sighting.world * size.scale(sighting.world)
    pose = hand_pose(sighting.pixels, shape, camera, rays, options.pnp)
    if pose is None:
        return []
    if sighting.skin is not None:
        return [(*depth_lifting.fused(rays, sighting.skin, shape, pose, size.length, options.depth), pose.rms_px)]
    no_depth = np.zeros(len(shape), dtype=bool)
    readings = [(pose.on_rays(shape, rays), no_depth, pose.rms_px)]
    mirror = mirrored_in_depth(shape)
    other = hand_pose(sighting.pixels, mirror, camera, rays, options.pnp)
    if other is not None:
        readings.append((other.on_rays(mirror, rays), no_depth, other.rms_px))
    return readings


def rest_on_table(points: np.ndarray, camera_position: np.ndarray, table: TableSurface) -> tuple[np.ndarray, bool]:
    """Landmarks (21, 3, world) with any under the table's top (over its footprint) moved
    with the whole hand along the viewing rays towards the camera, until the lowest lies on
    the top; unchanged, and False, when none is under it or the camera is not above it."""
    drop = camera_position[2] - points[:, 2]  # how far each landmark lies below the camera
    under = (points[:, 2] < table.height) & (drop > 0) & table.covers(points)
    if not under.any() or camera_position[2] <= table.height:
        return points, False
    scale = float(np.min((camera_position[2] - table.height) / drop[under]))  # along the rays: 1 keeps the hand where it is
    return camera_position + scale * (points - camera_position), True


# ------------------------------------------------------------------ tracks


def _track(side: str, rows: list[tuple[int, float, np.ndarray]], options: LiftingOptions) -> HandTrack:
    rows.sort(key=lambda r: r[0])
    t_ns = np.array([r[0] for r in rows], dtype=np.int64)
    landmarks = np.stack([r[2] for r in rows]).reshape(len(rows), -1)
    breaks = np.flatnonzero(np.diff(t_ns) > options.max_gap_s * 1e9) + 1
    filtered = np.concatenate([
        moving_average(hampel(run, options.hampel_window, options.hampel_sigmas), options.average_window)
        for run in np.split(landmarks, breaks)
    ])  # fmt: skip
    return HandTrack(side, t_ns, filtered.reshape(-1, 21, 3), np.array([r[1] for r in rows]))
