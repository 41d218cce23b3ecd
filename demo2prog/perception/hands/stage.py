"""The hand-estimation stage: a recording with colour images and no /demo/hands gets its
hands from the images (docs/perception.md, "The hand-estimation stage").

Between the frontend and perception. The camera model comes from the cell's calibration,
else the recording's CameraInfo (or `--fov` when there is none); the camera's world pose
from the calibration, else /tf_static, else the cell's world marker. The estimator runs
over the (subsampled) colour stream, the hands are lifted into the world frame, and the
`HandTrack`s become the recording's hands, as /demo/hands would give them.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from demo2prog.cell import Cell
from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.recording import CameraStream, HandTrack, Recording
from demo2prog.perception.markers import CameraModel

if TYPE_CHECKING:  # the estimator imports OpenCV: only when the stage runs
    from demo2prog.perception.camera_poses import CameraPoses
    from demo2prog.perception.hands.estimator import HandEstimatorOptions, HandFrame

PROGRESS_AFTER_S = 2.0  # a progress bar on stderr once the estimation has taken this long


@dataclass(frozen=True)
class HandStageOptions:
    fov: float | None = None  # degrees, horizontal: the intrinsics when the recording has none (--fov)
    hand_length: float | None = None  # m (--hand-length); None: from depth, else assumed
    estimator: HandEstimatorOptions | None = None  # None: the defaults
    progress: bool = True  # a progress bar on stderr for a long estimation


@dataclass
class EstimatedHands:
    """The stage's output: the hands in the world frame, and per frame the hands in the image."""

    tracks: list[HandTrack]
    frames: list[HandFrame]  # the estimator's frames (image landmarks, for the report's keyframes)
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    camera: CameraModel | None = None  # the camera the hands were lifted with, and its pose at each frame:
    poses: CameraPoses | None = None  # what a later search of the same images reuses (perception/appearance.py)


def needs_estimation(recording: Recording) -> bool:
    """Colour images, and neither recorded hands nor a taught robot path."""
    return bool(recording.cameras) and not recording.hands and recording.joints is None


def estimate_hands(demo: str, recording: Recording, cell: Cell | None, options: HandStageOptions | None = None) -> EstimatedHands:
    """The hands of the recording's first colour stream, in the world frame.

    `cell` (None: no cell, as for `import --estimate-hands` without one) may calibrate the
    camera or give the world marker. Raises DemoError (exit 2): no camera model or pose,
    no hand in any frame, the models or LiteRT missing."""
    from demo2prog.perception.hands.estimator import HandEstimator
    from demo2prog.perception.hands.lifting import LiftingOptions, lift_hands

    options = options or HandStageOptions()
    stream = recording.cameras[0]
    camera, warnings = stream_camera(demo, recording, stream, cell, options.fov)
    poses = camera_poses(demo, recording, stream, cell, camera)
    try:
        lifting = LiftingOptions(hand_length=options.hand_length)
    except ValueError as problem:
        raise DemoError("--hand-length", str(problem)) from None
    estimator = HandEstimator(options.estimator)
    hand_frames: list[HandFrame] = []

    def estimated() -> Iterator[tuple[HandFrame, np.ndarray | None]]:
        """Each frame's hands with its depth image, which lifting reduces to samples at the
        landmarks as it reads them: no image outlives its frame."""
        for frame in _with_progress(stream.frames(), stream.frame_count, options.progress):
            hand_frames.append(estimator.process(frame.t_ns, frame.rgb, demo))
            yield hand_frames[-1], frame.depth if hand_frames[-1].hands else None

    lifted = lift_hands(estimated(), camera, poses, lifting, table_surface(cell))
    found = sum(1 for f in hand_frames if f.hands)
    if not found:
        raise DemoError(demo, f"no hand found in {len(hand_frames)} frames of {stream.topic}", Location(topic=stream.topic))
    notes = [f"hands estimated from {len(hand_frames)} frames of {stream.topic} (a hand in {found})", lifted.note(poses.source)]
    return EstimatedHands(lifted.tracks, hand_frames, notes, warnings + lifted.warnings, camera, poses)


def with_estimated_hands(recording: Recording, estimated: EstimatedHands | None) -> Recording:
    """The recording with the estimated hands as its hands (in place), and the notes."""
    if estimated is not None:
        recording.hands = list(estimated.tracks)
        recording.notes.extend(estimated.notes)
    return recording


def _with_progress(frames: Iterable, total: int, enabled: bool) -> Iterator:
    """The frames, with a click progress bar on stderr once PROGRESS_AFTER_S have passed."""
    start = time.perf_counter()
    bar = None
    try:
        for done, frame in enumerate(frames):
            if bar is None and enabled and time.perf_counter() - start > PROGRESS_AFTER_S:
                import click

                bar = click.progressbar(length=total, label="estimating hands", file=sys.stderr, show_pos=True)
                bar.__enter__()
                bar.update(done)
            yield frame
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.__exit__(None, None, None)


def table_surface(cell: Cell | None):
    """The cell's table top as a floor for the hands: bounded by the table object's footprint
    when the cell places it and gives its size; None without a cell."""
    from demo2prog.perception.hands.lifting import TableSurface

    if cell is None:
        return None
    table = cell.object(cell.table.id) if cell.table.id else None
    if table is None or table.pose is None or table.spec.size is None:
        return TableSurface(cell.table.height)
    half = (table.spec.size[0] / 2, table.spec.size[1] / 2)
    return TableSurface(cell.table.height, table.pose.matrix(), half)


# ------------------------------------------------------------------ the camera


def stream_camera(demo: str, recording: Recording, stream: CameraStream, cell: Cell | None, fov: float | None) -> tuple[CameraModel, list[str]]:
    """The camera model (its pose: the calibration's or /tf_static's, else the identity,
    replaced by `camera_poses`) and the warnings it comes with."""
    from demo2prog.ir.geometry import Pose
    from demo2prog.perception.camera_poses import fov_camera
    from demo2prog.perception.markers import camera_info_distortion, camera_model

    if _calibrated(stream, cell):
        return camera_model(demo, recording, stream, cell), []
    pose = stream.world_pose or Pose()
    if fov is not None:
        try:
            camera, warning = fov_camera(stream.width, stream.height, fov, pose)
        except ValueError as problem:
            raise DemoError("--fov", str(problem)) from None
        return camera, [warning]
    if stream.intrinsics is None:
        missing = f"the colour images of camera '{stream.frame_id}' have no camera model: the recording has no camera info and the cell's "
        fixes = "'cameras' section names no calibration for that frame; give one (demo2prog calibrate), --camera for a video, or --fov DEG"
        raise DemoError(demo, missing + fixes, Location(topic=stream.topic))
    source = "camera info and /tf_static" if stream.world_pose is not None else "camera info"
    return CameraModel(stream.intrinsics, camera_info_distortion(demo, stream), pose, source), []


def camera_poses(demo: str, recording: Recording, stream: CameraStream, cell: Cell | None, camera: CameraModel):
    """The camera's world pose at each colour frame: fixed when the calibration or /tf_static
    gives it, else from the cell's world marker; neither is an error."""
    from demo2prog.perception.camera_poses import fixed_camera, world_marker_poses

    if _calibrated(stream, cell):
        return fixed_camera(camera.pose, stream.color_t_ns, camera.source)
    if stream.world_pose is not None:
        return fixed_camera(stream.world_pose, stream.color_t_ns, "/tf_static")
    if cell is not None and cell.world_marker is not None:
        frames = ((f.t_ns, f.rgb, f.depth) for f in stream.frames())
        return world_marker_poses(frames, camera, cell.world_marker, demo, stream.topic)
    raise DemoError(
        demo,
        f"the camera '{stream.frame_id}' has no pose in the world frame '{recording.world_frame}': the recording has no /tf_static "
        "transform to it, the cell's 'cameras' section names no calibration for it and the cell has no world_marker; "
        "hands estimated from the images and objects found in them need one of them",
        Location(topic=stream.topic),
    )


def _calibrated(stream: CameraStream, cell: Cell | None) -> bool:
    """The cell's 'cameras' section calibrates the stream's camera."""
    return cell is not None and stream.frame_id in cell.cameras
