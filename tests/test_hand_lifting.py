"""Estimated hands lifted into the world frame (perception/hands/lifting.py, pnp.py, depth.py
and perception/camera_poses.py), each geometric step against synthetic hands of known pose
projected with a camera model (tests/synthetic_hands.py), with its error bound stated:

- colour only (PnP), 0.5 px landmark noise, hands at 0.5-1.5 m, up to 60 degrees tilted:
  across the viewing ray, 95 % of landmarks within 1 mm per metre of distance; along it, 95 %
  of hands within 1.5 % of the distance with the exact hand shape, 4 % with the world
  landmarks' shape 2 mm and 2 degrees off (as the landmark model's are);
- RGB-D, depth with holes, sensor noise and flying pixels at the edges: median 2.5 mm,
  95 % within 8 mm, none beyond 25 mm, at 0.5-1.1 m;
- the table as a floor: a hand placed under the table's top without depth rests on it
  (lowest landmark within 1 mm of the top), each landmark still on its viewing ray;
- the world marker (8 cm) seen by a camera moving round it at 0.6-0.9 m: camera position
  within 2 mm and 0.2 degrees at every frame, gaps of a few frames included.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from demo2prog.cell import WorldMarker
from demo2prog.diagnostics import DemoError
from demo2prog.ir.geometry import Pose, quat_from_rpy
from demo2prog.perception.camera_poses import CameraPoses, WorldMarkerOptions, fixed_camera, fov_camera, smooth_poses, world_marker_poses
from demo2prog.perception.hands import depth as depth_lifting
from demo2prog.perception.hands.lifting import DEFAULT_HAND_LENGTH, LiftingOptions, TableSurface, lift_hands
from demo2prog.perception.markers import CameraModel

from synthetic_hands import DepthRenderer, MarkerScene, estimated, frame, hand_shape, hand_spheres, look_at, posed_hand, with_holes

HD = (1280, 720)
HD_CAMERA = CameraModel(
    np.array([[905.0, 0.0, 641.3], [0.0, 903.5, 358.2], [0.0, 0.0, 1.0]]), np.array([0.09, -0.21, 0.0006, -0.0004, 0.08]), Pose(), "test"
)
VGA = (640, 480)
VGA_CAMERA = CameraModel(np.array([[610.0, 0.0, 321.3], [0.0, 609.0, 238.2], [0.0, 0.0, 1.0]]), np.array([0.05, -0.1, 0.0003, -0.0002, 0.02]), Pose(), "test")
GRASPS = ["NoGrasp", "SmallDiameter", "Tripod", "TipPinch"]
SECOND = 1_000_000_000
APART = LiftingOptions(hand_length=0.18)  # frames a second apart: each hand its own run, not filtered with others


def _one_frame_each(hands, size) -> list:
    """Each (hand, depth) in its own frame, a second apart."""
    return [(frame(k * SECOND, [hand], size), depth) for k, (hand, depth) in enumerate(hands)]


def _still(frames) -> CameraPoses:
    return fixed_camera(Pose(), np.array([f.t_ns for f, _ in frames]), "test")


def _along_and_across(lifted: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Errors (m) along each true landmark's viewing ray and across it."""
    error = lifted - truth
    ray = truth / np.linalg.norm(truth, axis=-1, keepdims=True)
    along = np.sum(error * ray, axis=-1)
    return along, np.linalg.norm(error - along[..., None] * ray, axis=-1)


def _colour_only(rng, distance: float, count: int, **noise):
    truths, hands = [], []
    for k in range(count):
        side = "left" if k % 2 else "right"
        truth = posed_hand(rng, HD_CAMERA, HD, distance, GRASPS[k % len(GRASPS)], side)
        truths.append(truth)
        hands.append((estimated(truth, HD_CAMERA, rng, side, **noise), None))
    return np.array(truths), hands


def _lifted_in_order(result, frames) -> np.ndarray:
    """The lifted landmarks of one-hand frames, in the frames' order, whatever the side."""
    by_time = {int(t): lm for track in result.tracks for t, lm in zip(track.t_ns, track.landmarks)}
    return np.array([by_time[f.t_ns] for f, _ in frames])


# ------------------------------------------------------------------ colour only: PnP


@pytest.mark.parametrize("distance", [0.5, 1.0, 1.5])
def test_pnp_lifting_is_within_its_bounds_at_each_distance(distance):
    rng = np.random.default_rng(round(distance * 10))
    truths, hands = _colour_only(rng, distance, 48, pixel_noise=0.5)
    frames = _one_frame_each(hands, HD)
    lifted = _lifted_in_order(lift_hands(frames, HD_CAMERA, _still(frames), APART), frames)
    along, across = _along_and_across(lifted, truths)
    assert np.percentile(across, 95) < 0.0015 * distance  # 0.5 px at 905 px is 0.55 mm per metre on each axis: 1.35 mm at 95 %
    hand_depth_error = np.abs(along.mean(axis=1)) / distance
    assert np.percentile(hand_depth_error, 95) < 0.015

    truths, hands = _colour_only(rng, distance, 48, pixel_noise=0.5, shape_noise=0.002, rotation_noise_deg=2.0)
    frames = _one_frame_each(hands, HD)
    lifted = _lifted_in_order(lift_hands(frames, HD_CAMERA, _still(frames), APART), frames)
    along, across = _along_and_across(lifted, truths)
    assert np.percentile(across, 95) < 0.0015 * distance + 0.001  # on its ray at a depth a little off
    hand_depth_error = np.abs(along.mean(axis=1)) / distance
    assert np.percentile(hand_depth_error, 95) < 0.04 and hand_depth_error.max() < 0.06


def test_a_landmark_far_off_is_an_outlier_placed_by_the_hand_shape():
    rng = np.random.default_rng(11)
    truth = posed_hand(rng, HD_CAMERA, HD, 0.8, "Tripod", "right")
    hand = estimated(truth, HD_CAMERA, rng, pixel_noise=0.5)
    hand.image_landmarks[[8, 16], :2] += [[30.0, -25.0], [-28.0, 20.0]]  # the index and ring tips mislocated
    frames = _one_frame_each([(hand, None)], HD)
    lifted = _lifted_in_order(lift_hands(frames, HD_CAMERA, _still(frames), APART), frames)[0]
    error = np.linalg.norm(lifted - truth, axis=1)
    assert np.all(error[[8, 16]] < 0.01)  # from the shape, not on the mislocated rays (30 px = 26 mm there)
    assert np.median(np.delete(error, [8, 16])) < 0.004


def test_unknown_intrinsics_take_the_field_of_view_with_a_warning():
    camera, warning = fov_camera(1280, 720, 70.0)
    focal = 640 / np.tan(np.radians(35.0))
    assert np.allclose(camera.intrinsics, [[focal, 0, 639.5], [0, focal, 359.5], [0, 0, 1]]) and not camera.distortion.any()
    assert "--fov 70" in warning and "intrinsics are unknown" in warning and "\n" not in warning
    with pytest.raises(ValueError, match="1..170 degrees"):
        fov_camera(1280, 720, 180.0)
    # Images taken by that camera lift as they would with its calibration.
    rng = np.random.default_rng(5)
    truths, hands = [], []
    for k in range(12):
        truth = posed_hand(rng, camera, HD, 0.9, GRASPS[k % 4], "right")
        truths.append(truth)
        hands.append((estimated(truth, camera, rng, pixel_noise=0.5), None))
    frames = _one_frame_each(hands, HD)
    along, across = _along_and_across(_lifted_in_order(lift_hands(frames, camera, _still(frames), APART), frames), np.array(truths))
    assert np.percentile(across, 95) < 0.0015 * 0.9 and np.percentile(np.abs(along.mean(axis=1)), 95) < 0.015 * 0.9


# ------------------------------------------------------------------ the hand's size


def test_without_depth_the_given_hand_length_or_the_default_with_a_warning_sets_the_scale():
    rng = np.random.default_rng(7)
    hands, truths = [], []
    for k in range(20):
        truth = posed_hand(rng, HD_CAMERA, HD, 0.7, GRASPS[k % 4], "right", hand_length=0.195)
        truths.append(truth)
        hand = estimated(truth, HD_CAMERA, rng, pixel_noise=0.3)
        scaled = hand.world_landmarks * rng.uniform(0.8, 1.2)  # the model's own scale varies from frame to frame
        hands.append((type(hand)(hand.side, hand.side_score, hand.score, hand.image_landmarks, scaled, hand.region), None))
    frames = _one_frame_each(hands, HD)
    given = lift_hands(frames, HD_CAMERA, _still(frames), LiftingOptions(hand_length=0.195))
    assert (given.hand_length, given.hand_length_source, given.warnings) == (0.195, "given", [])
    along, _ = _along_and_across(_lifted_in_order(given, frames), np.array(truths))
    assert np.percentile(np.abs(along.mean(axis=1)), 95) < 0.015 * 0.7

    assumed = lift_hands(frames, HD_CAMERA, _still(frames), LiftingOptions())
    assert (assumed.hand_length, assumed.hand_length_source) == (DEFAULT_HAND_LENGTH, "assumed")
    assert len(assumed.warnings) == 1 and "hand length is unknown" in assumed.warnings[0]
    ratio = np.linalg.norm(_lifted_in_order(assumed, frames), axis=2) / np.linalg.norm(np.array(truths), axis=2)
    assert np.median(ratio) == pytest.approx(DEFAULT_HAND_LENGTH / 0.195, rel=0.01)  # a shorter hand assumed: nearer


def test_a_hand_placed_under_the_table_without_depth_rests_on_its_top():
    """A camera 1 m above a table looks down at a slant at hands resting on it; the hand
    length assumed is 25 % too long, which places them 25 % too far, under the top. Over
    the table they are moved back along the viewing rays until the lowest landmark lies on
    the top; beyond its footprint they stay where PnP put them."""
    rng = np.random.default_rng(5)
    world_camera = look_at(np.array([0.0, -0.6, 1.0]), np.array([0.0, 0.1, 0.0]))
    table_pose = Pose.from_arrays(np.array([0.0, 0.1, -0.01]), quat_from_rpy(0.0, 0.0, 0.3))
    table = TableSurface(0.0, table_pose.matrix(), (0.4, 0.3))
    frames, truths = [], []
    for k, (x, y) in enumerate([(-0.2, 0.0), (0.1, 0.2), (0.2, 0.05), (0.9, 0.1)]):  # the last beyond the footprint
        local = hand_shape(GRASPS[k % 4], "right", 0.18)
        world = local - local.mean(axis=0) + np.array([x, y, 0.0])
        world[:, 2] += -world[:, 2].min() + 0.002  # resting: the lowest landmark 2 mm over the top
        truths.append(world)
        in_camera = (world - world_camera[:3, 3]) @ world_camera[:3, :3]
        frames.append((frame(k * SECOND, [estimated(in_camera, HD_CAMERA, rng, pixel_noise=0.2)], HD), None))
    poses = fixed_camera(Pose.from_matrix(world_camera), np.array([f.t_ns for f, _ in frames]), "test")
    too_long = LiftingOptions(hand_length=0.18 * 1.25)
    free = _lifted_in_order(lift_hands(frames, HD_CAMERA, poses, too_long), frames)
    floored = lift_hands(frames, HD_CAMERA, poses, too_long, table)
    rested = _lifted_in_order(floored, frames)
    eye = world_camera[:3, 3]
    assert all(free[k][:, 2].min() < -0.05 for k in range(4))  # 25 % too far: well under the top
    for k in range(3):
        assert abs(rested[k][:, 2].min() - table.height) < 0.001
        rays, moved = free[k] - eye, rested[k] - eye
        scale = np.linalg.norm(moved, axis=1) / np.linalg.norm(rays, axis=1)
        assert np.allclose(moved, rays * scale[:, None], atol=1e-9) and np.ptp(scale) < 1e-9  # the whole hand, along its rays
        assert np.linalg.norm(rested[k] - truths[k], axis=1).max() < 0.03  # resting where it rests, to the shape's error
    assert np.array_equal(rested[3], free[3])  # beyond the table's edge
    assert floored.counts["right"].on_table == 3 and "moved onto it: right 3" in floored.note("test")


def _palm_turns(lifted: np.ndarray, truth: np.ndarray, side: str) -> np.ndarray:
    """Degrees between the lifted hands' palm frames and the true ones, per frame."""
    from demo2prog import handmodel

    relative = np.einsum("nji,njk->nik", handmodel.palm_frames(lifted, side), handmodel.palm_frames(truth, side))
    return np.degrees(np.arccos(np.clip((np.trace(relative, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)))


def _turning_hand(rng, frames: int, mirrored: range) -> tuple[np.ndarray, list]:
    """A right hand 0.8 m away turning 1 degree and moving 3 mm a frame at 30 frames a
    second, the estimator's world landmarks mirrored in depth in the `mirrored` frames (as
    MediaPipe's are in runs of frames on real footage)."""
    from demo2prog.perception.hands.depth_sign import mirrored_in_depth

    start = posed_hand(rng, HD_CAMERA, HD, 0.8, "SmallDiameter", "right", margin=0.35)
    centre = start.mean(axis=0)
    truths, hands = [], []
    for k in range(frames):
        turn = Pose.from_arrays(np.zeros(3), quat_from_rpy(np.radians(k), np.radians(0.5 * k), 0.0)).matrix()[:3, :3]
        truth = (start - centre) @ turn.T + centre + np.array([0.003 * k, 0.0, 0.0])
        hand = estimated(truth, HD_CAMERA, rng, "right", pixel_noise=0.5, shape_noise=0.001)
        if k in mirrored:
            hand.world_landmarks[:] = mirrored_in_depth(hand.world_landmarks)
        truths.append(truth)
        hands.append((frame(k * SECOND // 30, [hand], HD), None))
    return np.array(truths), hands


def test_a_run_of_frames_mirrored_in_depth_is_turned_back_by_continuity():
    rng = np.random.default_rng(3)
    truths, frames = _turning_hand(rng, 40, range(12, 22))
    result = lift_hands(frames, HD_CAMERA, _still(frames), LiftingOptions(hand_length=0.18))
    lifted = _lifted_in_order(result, frames)
    assert _palm_turns(lifted, truths, "right").max() < 15.0
    mirrored = result.counts["right"].mirrored  # the ten, and any frame whose mirror is alike (a hand seen flat)
    assert 10 <= mirrored <= 12 and f"shapes taken mirrored in depth: right {mirrored}" in result.note("test")


def test_a_hand_the_estimator_never_mirrors_keeps_its_shape():
    rng = np.random.default_rng(4)
    truths, frames = _turning_hand(rng, 40, range(0))
    result = lift_hands(frames, HD_CAMERA, _still(frames), LiftingOptions(hand_length=0.18))
    assert result.counts["right"].mirrored == 0 and "mirrored" not in result.note("test")
    assert _palm_turns(_lifted_in_order(result, frames), truths, "right").max() < 15.0


# ------------------------------------------------------------------ RGB-D


@pytest.fixture(scope="module")
def depth_renderer() -> DepthRenderer:
    return DepthRenderer(VGA_CAMERA, VGA)


def _rgbd_hands(renderer: DepthRenderer, rng, distances, per_distance: int, hand_length: float = 0.18, occluded=None):
    """Hands in front of a table 3 cm behind their farthest point, depth with holes and noise."""
    truths, hands = [], []
    for distance in distances:
        for k in range(per_distance):
            truth = posed_hand(rng, VGA_CAMERA, VGA, distance, GRASPS[k % 3], "right", hand_length, tilt_deg=40, margin=0.25)
            centres, radii = hand_spheres(truth, hand_length, rng)
            if occluded is not None:  # a part held 4 cm in front of these landmarks
                blocker = truth[occluded].mean(axis=0) * (1 - 0.04 / distance)
                centres, radii = np.vstack([centres, blocker]), np.append(radii, 0.02)
            depth = renderer.render(centres, radii, np.array([0.0, 0.0, 1.0]), truth[:, 2].max() + 0.03)
            truths.append(truth)
            hands.append((estimated(truth, VGA_CAMERA, rng, pixel_noise=0.5, shape_noise=0.002, rotation_noise_deg=2.0), with_holes(depth, rng, 60, 12)))
    return np.array(truths), hands


def test_depth_lifting_with_holes_and_edges_is_within_its_bounds(depth_renderer):
    rng = np.random.default_rng(3)
    truths, hands = _rgbd_hands(depth_renderer, rng, (0.5, 0.8, 1.1), 12)
    frames = _one_frame_each(hands, VGA)
    result = lift_hands(frames, VGA_CAMERA, _still(frames), APART)
    lifted = _lifted_in_order(result, frames)
    error = np.linalg.norm(lifted - truths, axis=2)
    assert np.isfinite(lifted).all()  # all 21 of every hand, depth or not
    assert np.median(error) < 0.0025 and np.percentile(error, 95) < 0.008 and error.max() < 0.025
    assert result.counts["right"].with_depth >= 18  # at least half the landmarks from depth in half the hands
    # Against colour only on the same images: depth at least halves the error along the rays.
    colour = _lifted_in_order(lift_hands([(f, None) for f, _ in frames], VGA_CAMERA, _still(frames), APART), frames)
    assert np.median(np.abs(_along_and_across(lifted, truths)[0])) < 0.5 * np.median(np.abs(_along_and_across(colour, truths)[0]))


def test_depth_of_something_in_front_of_the_hand_is_not_taken(depth_renderer):
    rng = np.random.default_rng(8)
    tips = [8, 12]
    truths, hands = _rgbd_hands(depth_renderer, rng, (0.7,), 6, occluded=tips)
    frames = _one_frame_each(hands, VGA)
    lifted = _lifted_in_order(lift_hands(frames, VGA_CAMERA, _still(frames), APART), frames)
    error = np.linalg.norm(lifted - truths, axis=2)
    assert error[:, tips].max() < 0.015  # the hand's shape places them, not the part 4 cm nearer
    assert np.median(error) < 0.003


def test_the_hand_length_is_measured_in_depth(depth_renderer):
    rng = np.random.default_rng(4)
    truths, hands = _rgbd_hands(depth_renderer, rng, (0.6, 0.9), 6, hand_length=0.195)
    frames = _one_frame_each(hands, VGA)
    result = lift_hands(frames, VGA_CAMERA, _still(frames), LiftingOptions(min_depth_frames=10))
    assert result.hand_length == pytest.approx(0.195, rel=0.03) and result.warnings == []
    assert result.hand_length_source == "measured in depth in 12 frames"
    few = lift_hands(frames[:9], VGA_CAMERA, _still(frames[:9]), LiftingOptions(min_depth_frames=10))
    assert few.hand_length_source == "assumed"


def test_skin_depth_takes_the_foreground_of_a_window_with_holes_and_an_edge():
    depth = np.full((20, 20), 1.0, dtype=np.float32)  # the table
    depth[:, :10] = 0.70  # a finger over the left half
    depth[5, 9:12] = 0.85  # flying pixels on its edge
    depth[12:16, 8:12] = np.nan  # a hole
    depth[2, 10] = 0.40  # one stray reading nearer than the finger
    on_the_edge, by_the_hole, on_the_table, at_the_border = [10.0, 3.0], [9.0, 14.0], [15.0, 10.0], [3.0, 18.0]
    z = depth_lifting.skin_depths(depth, np.array([on_the_edge, by_the_hole, on_the_table, at_the_border]))
    assert z == pytest.approx([0.70, 0.70, 1.0, 0.70], abs=1e-6)
    too_few = np.full((20, 20), 1.0, dtype=np.float32)
    too_few[:, :10] = 0.70
    too_few[12:17, 7:10] = np.nan
    too_few[16, 7:9] = 0.70  # two finger readings left by a hole: no foreground of 4, so the table behind is it
    assert depth_lifting.skin_depths(too_few, np.array([by_the_hole]))[0] == pytest.approx(1.0)
    assert np.isnan(depth_lifting.skin_depths(np.zeros((20, 20)), np.array([on_the_edge]))).all()  # the driver's "no reading"
    assert np.isnan(depth_lifting.skin_depths(np.full((20, 20), 0.7), np.array([[-5.0, 3.0]]))).all()  # out of the image


# ------------------------------------------------------------------ the world marker

MARKER = WorldMarker("DICT_4X4_50", 7, 0.08, Pose.from_arrays(np.array([0.40, 0.10, 0.0]), quat_from_rpy(0.0, 0.0, np.radians(30.0))), 12)
MARKER_CAMERA = CameraModel(np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]]), np.zeros(5), Pose(), "test")
FRAME_NS = 33_333_333
TOPIC = "/camera/color/image_raw"


def _circling(count: int) -> list[np.ndarray]:
    """A camera going once round the marker at 0.35 m, 0.65-0.85 m above the table (0.7 m/s)."""
    poses = []
    for k in range(count):
        angle = 2 * np.pi * k / count
        eye = np.array([0.40 + 0.35 * np.cos(angle), 0.10 + 0.35 * np.sin(angle), 0.75 + 0.1 * np.sin(2 * angle)])
        poses.append(look_at(eye, np.array([0.45, 0.12, 0.0])))
    return poses


def _pose_errors(estimated_poses: np.ndarray, truth: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    position = np.linalg.norm(estimated_poses[:, :3, 3] - np.array(truth)[:, :3, 3], axis=1)
    turned = np.einsum("nji,njk->nik", estimated_poses[:, :3, :3], np.array(truth)[:, :3, :3])
    angle = np.degrees(np.arccos(np.clip((np.trace(turned, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    return position, angle


@pytest.fixture(scope="module")
def marker_scene() -> MarkerScene:
    return MarkerScene(MARKER.dictionary, MARKER.id, MARKER.size, MARKER.pose, MARKER_CAMERA, VGA, np.random.default_rng(0))


def test_the_world_marker_places_a_moving_camera_across_gaps(marker_scene):
    truth = _circling(90)
    hidden = set(range(30, 34)) | set(range(70, 90))  # 4 frames (0.13 s) and the last 20 (0.67 s) without the marker
    frames = [(k * FRAME_NS, marker_scene.blank() if k in hidden else marker_scene.draw(pose), None) for k, pose in enumerate(truth)]
    poses = world_marker_poses(frames, MARKER_CAMERA, MARKER, "demo.mcap", TOPIC)
    assert (poses.seen, poses.source) == (66, "world marker 7 (DICT_4X4_50)")
    last_seen, gap_frames = 69, WorldMarkerOptions().max_gap_s / (FRAME_NS / 1e9)
    assert poses.valid[: last_seen + 1].all() and not poses.valid[round(last_seen + gap_frames) + 1 :].any()  # within the gap bound only
    known = np.flatnonzero(poses.valid)
    position, angle = _pose_errors(poses.world_camera[known], [truth[k] for k in known])
    assert position[:70].max() < 0.002 and angle[:70].max() < 0.2  # seen, and interpolated over the 4-frame gap
    held = poses.world_camera[70 : round(last_seen + gap_frames) + 1]
    assert np.all(held == poses.world_camera[last_seen])  # the last pose held (not extrapolated) up to 0.5 s after the marker was lost


def test_a_fixed_camera_takes_one_pose_from_every_view_of_the_marker(marker_scene):
    still = look_at(np.array([0.9, 0.3, 0.8]), np.array([0.4, 0.1, 0.0]))
    frames = [(k * FRAME_NS, marker_scene.draw(still, noise=4.0), None) for k in range(20)]
    poses = world_marker_poses(frames, MARKER_CAMERA, MARKER, "demo.mcap", TOPIC, WorldMarkerOptions(fixed=True))
    position, angle = _pose_errors(poses.world_camera, [still] * 20)
    assert np.ptp(poses.world_camera[:, :3, 3], axis=0).max() == 0.0  # one pose
    assert position.max() < 0.002 and angle.max() < 0.2


def test_a_wrong_marker_pose_is_rejected_as_an_outlier():
    truth = _circling(90)
    flipped = np.array(truth)
    flipped[25, :3, 3] += [0.05, -0.03, 0.04]  # an IPPE flip: the camera placed 7 cm off
    stamps = np.arange(90) * FRAME_NS
    smoothed, rejected = smooth_poses(stamps, flipped, stamps, WorldMarkerOptions())
    assert rejected == 1
    position, _ = _pose_errors(smoothed, truth)
    assert position.max() < 0.001  # frame 25 interpolated from its neighbours, the rest unbiased by the smoothing


def test_a_world_marker_never_seen_is_a_located_error(marker_scene):
    frames = [(k * FRAME_NS, marker_scene.blank(), None) for k in range(12)]
    with pytest.raises(DemoError) as caught:
        world_marker_poses(frames, MARKER_CAMERA, MARKER, "demo.mcap", TOPIC)
    error = caught.value
    assert error.exit_status == 2 and "\n" not in str(error)
    assert str(error).startswith(f"demo.mcap:{TOPIC}: world marker 7 (DICT_4X4_50) was not seen in any of the 12 colour images;")
    assert "world_marker, line 12" in str(error)


# ------------------------------------------------------------------ all of it: a moving camera and a moving hand


def test_a_hand_seen_by_a_moving_camera_is_lifted_into_the_world(marker_scene):
    """The world marker places the camera at each frame; PnP places the hand in it; the
    filters take out one frame's mislocated landmarks. Bound: the hand lifted with the
    colour-only bound at 0.6-0.9 m plus the camera's (2 mm), 95 % within 15 mm."""
    rng = np.random.default_rng(9)
    cameras = _circling(60)
    palm_up = np.diag([1.0, -1.0, -1.0])
    frames, truths = [], []
    for k, world_camera in enumerate(cameras):
        local = hand_shape("Tripod", "left", 0.18)
        world = (local - local.mean(axis=0)) @ palm_up.T + [0.45 + 0.002 * k, 0.12, 0.10]  # 10 cm above the table, moving 6 cm/s
        in_camera = (world - world_camera[:3, 3]) @ world_camera[:3, :3]
        hand = estimated(in_camera, MARKER_CAMERA, rng, "left", pixel_noise=0.5, shape_noise=0.002, rotation_noise_deg=2.0)
        if k == 30:
            hand.image_landmarks[:, :2] += 25.0  # one frame's landmarks all mislocated
        frames.append((frame(k * FRAME_NS, [hand], VGA), marker_scene.draw(world_camera)))
        truths.append(world)
    poses = world_marker_poses([(f.t_ns, image, None) for f, image in frames], MARKER_CAMERA, MARKER, "demo.mcap", TOPIC)
    result = lift_hands([(f, None) for f, _ in frames], MARKER_CAMERA, poses, LiftingOptions(hand_length=0.18))
    [track] = result.tracks
    assert track.side == "left" and track.t_ns.dtype == np.int64 and track.landmarks.shape == (60, 21, 3)
    error = np.linalg.norm(track.landmarks - np.array(truths), axis=2)
    assert np.percentile(error, 95) < 0.015 and error[30].max() < 0.02
    assert result.note(poses.source).startswith("hands lifted into the world frame (world marker 7 (DICT_4X4_50); hand length 0.180 m, given): left 60 of 60")
