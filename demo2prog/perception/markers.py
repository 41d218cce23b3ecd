"""Object poses from ArUco markers in the recording's colour images (docs/perception.md).

For every colour frame: detect the cell's markers (`cv2.aruco.ArucoDetector`), refine
each marker's outline to a fraction of a pixel by fitting lines to its four edges, and
estimate the marker's pose in the camera with `cv2.solvePnP` (IPPE_SQUARE). With a
depth image registered to the colour image, the depth over the marker's inner area
then corrects the pose: its median sets the distance along the viewing ray and a plane
fitted to it sets the marker's normal (a small marker seen from a metre away gives
PnP a good position across the image but a poor distance and tilt). The camera
calibration moves the pose into the world frame, the marker's pose on its object
(from the cell) into the object frame. Each marked object that is seen becomes an
`ObjectTrack` on the colour topic; it replaces any track of that object the recording
carried on /demo/objects or /tf, or the cell gave as a fixture ("markers win").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demo2prog.cell import Cell, ObjectMarker
from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.geometry import Pose, quat_from_matrix
from demo2prog.ir.recording import CameraStream, ObjectTrack, Recording

DEPTH_SYNC_NS = 20_000_000  # a depth image belongs to the colour frame within 20 ms of it
INNER_AREA = 0.8  # depth is read over the marker shrunk to this fraction about its centre
MIN_DEPTH_PIXELS = 30
MAX_PLANE_RMS = 0.003  # m; a worse plane fit (a hand over the marker) keeps the PnP tilt


@dataclass
class CameraModel:
    """What turns pixels into world coordinates: intrinsics, distortion, camera pose."""

    intrinsics: np.ndarray  # (3, 3)
    distortion: np.ndarray  # OpenCV order
    pose: Pose  # the optical frame in the world frame
    source: str  # where it came from, for notes


@dataclass
class MarkerObservation:
    t_ns: int
    marker_id: int
    corners: np.ndarray  # (4, 2) px, refined, in the marker's order (top-left, clockwise)
    camera_pose: np.ndarray  # (4, 4) marker in the camera frame
    depth_used: bool


def locate_marked_objects(demo: str, recording: Recording, cell: Cell, ancestors: Callable[[str], list[str]]) -> list[str]:
    """Give the cell's marked objects their poses from the recording's images, in place.

    Returns warnings (a marker never seen). A recording without images is left as it is.
    """
    if not recording.cameras:
        return []
    stream = recording.cameras[0]
    markers = cell.markers(ancestors)
    if not markers:
        recording.notes.append(f"no marker looked for in the {stream.frame_count} colour images on {stream.topic}: the cell defines none")
        _require_objects(demo, recording, stream, cell, ancestors)
        return []
    camera = camera_model(demo, recording, stream, cell)
    observations, unknown = observe_markers(stream, camera, cell.marker_dictionary, {m.id: m.size for m in markers})
    tracks = object_tracks(observations, markers, camera, stream.topic)
    found = {t.id for t in tracks}
    recording.objects = sorted([o for o in recording.objects if o.id not in found] + tracks, key=lambda o: o.id)
    depth = "with depth" if any(o.depth_used for o in observations) else "without depth"
    recording.notes.append(
        f"object poses from markers on {stream.topic} ({camera.source}, {depth}): "
        + (", ".join(f"{t.id} ({len(t.t_ns)} frames)" for t in tracks) or "none")
    )
    if unknown:
        recording.notes.append(f"markers seen that the cell does not name: {', '.join(map(str, sorted(unknown)))}")
    warnings = [
        f"object '{m.object_id}' carries marker {m.id} ({cell.marker_dictionary}), which none of the "
        f"{stream.frame_count} colour images on {stream.topic} shows"
        for m in markers
        if m.object_id not in found
    ]
    _require_objects(demo, recording, stream, cell, ancestors)
    return warnings


def _require_objects(demo: str, recording: Recording, stream: CameraStream, cell: Cell, ancestors: Callable[[str], list[str]]) -> None:
    """A hand demonstration needs object poses: tracked, from markers, or of parts the cell
    declares for the hand to find (perception/objects_from_hand.py)."""
    from demo2prog.perception.objects_from_hand import declared_parts

    if recording.hands and not recording.objects and not declared_parts(cell, set(), ancestors, {}):
        raise DemoError(
            demo,
            f"no object poses: no /demo/objects or /tf objects, and none of the cell's markers is seen in the images on {stream.topic}; "
            "a hand demonstration needs object poses",
        )


def camera_model(demo: str, recording: Recording, stream: CameraStream, cell: Cell) -> CameraModel:
    """The cell's calibration for the stream's frame, else CameraInfo and /tf_static."""
    calibration = cell.cameras.get(stream.frame_id)
    if calibration is not None:
        if (calibration.width, calibration.height) != (stream.width, stream.height):
            raise DemoError(
                cell.path,
                f"camera '{stream.frame_id}': {calibration.path} calibrates {calibration.width}x{calibration.height} images, "
                f"the recording's are {stream.width}x{stream.height}",
            )
        if calibration.world_frame != recording.world_frame:
            raise DemoError(
                cell.path,
                f"camera '{stream.frame_id}': {calibration.path} gives the camera pose in '{calibration.world_frame}', "
                f"the recording's world frame is '{recording.world_frame}'",
            )
        return CameraModel(calibration.intrinsics, calibration.distortion, calibration.pose, Path(calibration.path).name)
    if stream.intrinsics is None or stream.world_pose is None:
        missing = "camera info" if stream.intrinsics is None else f"a /tf_static transform from '{recording.world_frame}' to '{stream.frame_id}'"
        raise DemoError(
            demo,
            f"the colour images of camera '{stream.frame_id}' need a calibration: the recording has no {missing}, "
            "and the cell's 'cameras' section names no calibration file for that frame (demo2prog calibrate writes one)",
            Location(topic=stream.topic),
        )
    return CameraModel(stream.intrinsics, camera_info_distortion(demo, stream), stream.world_pose, "camera info and /tf_static")


def camera_info_distortion(demo: str, stream: CameraStream) -> np.ndarray:
    """The distortion coefficients the recording's camera info gives, in OpenCV order."""
    if stream.distortion_model not in ("plumb_bob", "rational_polynomial") and np.any(stream.distortion):
        raise DemoError(
            demo,
            f"camera info distortion model '{stream.distortion_model}' is not supported (plumb_bob, rational_polynomial); "
            "calibrate the camera with demo2prog calibrate and name the file in the cell",
            Location(topic=stream.topic),
        )
    return stream.distortion if len(stream.distortion) else np.zeros(5)


# ------------------------------------------------------------------ observation


def observe_markers(
    stream: CameraStream, camera: CameraModel, dictionary: str, sizes: dict[int, float]
) -> tuple[list[MarkerObservation], set[int]]:
    """Every marker of `sizes` (id -> edge length) in every colour frame, posed in the camera."""
    import cv2

    detector = MarkerDetector(dictionary)
    observations: list[MarkerObservation] = []
    unknown: set[int] = set()
    for frame in stream.frames(depth_tolerance_ns=DEPTH_SYNC_NS):
        gray = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        outlines = detector.outlines(gray)
        if not outlines:
            continue
        unknown.update(i for i in outlines if i not in sizes)
        for marker_id, outline in sorted(outlines.items()):
            if marker_id not in sizes:
                continue
            refined = detector.refined(gray, outline)
            pose, depth_used = marker_pose(refined, sizes[marker_id], camera, frame.depth)
            if pose is not None:
                observations.append(MarkerObservation(frame.t_ns, marker_id, refined, pose, depth_used))
    return observations, unknown


class MarkerDetector:
    """ArUco markers of one dictionary in grey images: outlines, then refined corners."""

    def __init__(self, dictionary: str) -> None:
        import cv2

        aruco = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE  # refine_corners does better on small markers
        self._detector = cv2.aruco.ArucoDetector(aruco, parameters)
        self.cells = aruco.markerSize + 2  # bits across a marker, its black border included

    def outlines(self, gray: np.ndarray) -> dict[int, np.ndarray]:
        """id -> (4, 2) px corners as detected; an id seen twice keeps the larger outline."""
        corners, ids, _ = self._detector.detectMarkers(gray)
        best: dict[int, np.ndarray] = {}
        if ids is None:
            return best
        for marker_id, outline in zip(ids.ravel().tolist(), corners):
            outline = outline.reshape(4, 2).astype(np.float64)
            if marker_id not in best or _perimeter(outline) > _perimeter(best[marker_id]):
                best[int(marker_id)] = outline
        return best

    def refined(self, gray: np.ndarray, outline: np.ndarray) -> np.ndarray:
        return refine_corners(gray, outline, self.cells)


def _perimeter(corners: np.ndarray) -> float:
    return float(np.linalg.norm(corners - np.roll(corners, -1, axis=0), axis=1).sum())


def refine_corners(gray: np.ndarray, corners: np.ndarray, cells: int = 6, iterations: int = 2) -> np.ndarray:
    """Sub-pixel corners of a marker: each edge of its black square located along the
    edge normal (centroid of the intensity gradient from the dark border to the white
    quiet zone, at points along the edge), a line fitted to each edge, adjacent lines
    intersected. `corners` (4, 2) in the marker's order, `cells` the bits across the
    marker with its border (6 for 4x4 markers); returns (4, 2)."""
    import cv2

    image = gray.astype(np.float32)
    c = corners.astype(np.float64)
    for _ in range(iterations):
        centre = c.mean(axis=0)
        cell = np.mean(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)) / cells
        half = float(np.clip(0.45 * cell, 1.0, 3.0))  # stay within the border cell and the quiet zone
        offsets = np.arange(-half, half + 1e-9, 0.25)
        middles = (offsets[1:] + offsets[:-1]) / 2
        lines = []
        for i in range(4):
            a, b = c[i], c[(i + 1) % 4]
            along = (b - a) / np.linalg.norm(b - a)
            normal = np.array([along[1], -along[0]])
            if normal @ ((a + b) / 2 - centre) < 0:
                normal = -normal  # outwards
            count = max(6, int(np.linalg.norm(b - a)))
            base = a + np.linspace(0.15, 0.85, count)[:, None] * (b - a)  # (P, 2), away from the corners
            points = base[:, None, :] + offsets[None, :, None] * normal  # (P, O, 2)
            profile = cv2.remap(
                image, points[..., 0].astype(np.float32), points[..., 1].astype(np.float32),
                cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"),
            )
            gradient = np.clip(np.diff(profile, axis=1), 0.0, None)
            weight = gradient.sum(axis=1)
            keep = np.isfinite(weight) & (weight > 1e-3)
            if keep.sum() < 3:
                return corners.astype(np.float64)  # an edge out of the image or washed out
            shift = (gradient[keep] * middles).sum(axis=1) / weight[keep]
            lines.append(_fit_line(base[keep] + shift[:, None] * normal))
        refined = []
        for i in range(4):
            (p1, n1), (p2, n2) = lines[(i - 1) % 4], lines[i]
            matrix = np.array([n1, n2])
            if abs(np.linalg.det(matrix)) < 1e-6:
                return corners.astype(np.float64)
            refined.append(np.linalg.solve(matrix, [n1 @ p1, n2 @ p2]))
        c = np.array(refined)
    return c


def _fit_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A point on and the unit normal of the total-least-squares line, refitted without outliers."""
    for _ in range(2):
        centre = points.mean(axis=0)
        normal = np.linalg.svd(points - centre)[2][1]
        residual = np.abs((points - centre) @ normal)
        limit = max(3.0 * float(np.median(residual)), 0.05)
        if np.all(residual <= limit) or (residual <= limit).sum() < 3:
            break
        points = points[residual <= limit]
    return centre, normal


def marker_pose(corners: np.ndarray, size: float, camera: CameraModel, depth: np.ndarray | None) -> tuple[np.ndarray | None, bool]:
    """The marker's pose (4, 4) in the camera frame from its corners, corrected by depth."""
    import cv2

    half = size / 2
    model = np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]], dtype=np.float64)
    count, rotations, translations, errors = cv2.solvePnPGeneric(
        model, corners.reshape(4, 1, 2), camera.intrinsics, camera.distortion, flags=cv2.SOLVEPNP_IPPE_SQUARE
    )
    if count == 0:
        return None, False
    order = np.argsort(np.asarray(errors).reshape(-1))
    solutions = [(cv2.Rodrigues(rotations[i])[0], translations[i].reshape(3)) for i in order]
    rotation, translation = solutions[0]  # the lower reprojection error
    surface = _depth_surface(corners, camera, depth) if depth is not None else None
    used = surface is not None
    if used:
        distance, normal = surface
        # Of the two IPPE solutions, the one whose face normal agrees with the depth.
        rotation, translation = max(solutions, key=lambda s: float(s[0][:, 2] @ normal))
        translation = translation * (distance / translation[2])  # along the viewing ray
        x_axis = rotation[:, 0] - (rotation[:, 0] @ normal) * normal
        x_axis /= np.linalg.norm(x_axis)
        rotation = np.column_stack([x_axis, np.cross(normal, x_axis), normal])
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, translation
    return pose, used


def _depth_surface(corners: np.ndarray, camera: CameraModel, depth: np.ndarray) -> tuple[float, np.ndarray] | None:
    """Median depth over the marker's inner area and the normal of a plane fitted to it
    (towards the camera), or None if the depth there is missing or not a plane."""
    import cv2

    centre = corners.mean(axis=0)
    inner = centre + INNER_AREA * (corners - centre)
    low = np.maximum(np.floor(inner.min(axis=0)).astype(int), 0)
    high = np.minimum(np.ceil(inner.max(axis=0)).astype(int), [depth.shape[1] - 1, depth.shape[0] - 1])
    if np.any(high <= low):
        return None
    u, v = np.meshgrid(np.arange(low[0], high[0] + 1), np.arange(low[1], high[1] + 1))
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
    edges = np.roll(inner, -1, axis=0) - inner
    cross = edges[None, :, 0] * (pixels[:, None, 1] - inner[None, :, 1]) - edges[None, :, 1] * (pixels[:, None, 0] - inner[None, :, 0])
    inside = np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)
    pixels = pixels[inside]
    z = depth[pixels[:, 1].astype(int), pixels[:, 0].astype(int)].astype(np.float64)
    valid = np.isfinite(z)
    if valid.sum() < max(MIN_DEPTH_PIXELS, 0.5 * len(z)):
        return None
    pixels, z = pixels[valid], z[valid]
    rays = cv2.undistortPoints(pixels.reshape(-1, 1, 2), camera.intrinsics, camera.distortion).reshape(-1, 2)
    points = np.column_stack([rays * z[:, None], z])
    mean = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - mean, full_matrices=False)
    normal = vt[2] if vt[2] @ mean < 0 else -vt[2]
    if np.sqrt(np.mean(((points - mean) @ normal) ** 2)) > MAX_PLANE_RMS:
        return None
    return float(np.median(z)), normal


# ---------------------------------------------------------------------- tracks


def object_tracks(observations: list[MarkerObservation], markers: list[ObjectMarker], camera: CameraModel, topic: str) -> list[ObjectTrack]:
    """World-frame object poses from the marker observations, one track per seen object."""
    world_camera = camera.pose.matrix()
    tracks = []
    for marker in markers:
        seen = [o for o in observations if o.marker_id == marker.id]
        if not seen:
            continue
        object_marker = np.linalg.inv(marker.pose.matrix())
        poses = world_camera @ np.stack([o.camera_pose for o in seen]) @ object_marker  # (K, 4, 4) object in world
        quaternions = np.array([quat_from_matrix(m[:3, :3]) for m in poses])
        quaternions *= np.where(quaternions[:, 3:] < 0, -1.0, 1.0)  # w >= 0
        tracks.append(
            ObjectTrack(
                id=marker.object_id,
                owl_class=marker.owl_class,
                t_ns=np.array([o.t_ns for o in seen], dtype=np.int64),
                position=poses[:, :3, 3],
                orientation=quaternions,
                source=topic,
            )
        )
    return tracks
