"""Objects found in the colour images by their appearance (docs/perception.md, "Objects found in the images").

Input: the colour frames of one camera, one at a time (`CameraStream.frames()`: the video
is never held), the camera model and the camera's pose at each frame
(perception/camera_poses.py), the cell's table top, and the objects to find, each with its
appearance (`cell.Appearance`: a colour range or an image crop) and its size. Output: per
object, the frames it was found in with its world position (the centre of its box) and a
score; the frames it was not found in are absent.

Per frame and object:

1. Where it is in the image.
   - A colour range: the frame's HSV image (converted once per frame) back-projected
     through a hue-saturation histogram that is 255 inside the range (cv2.calcBackProject;
     a hue range with h_min > h_max wraps through 0), masked by the value range, opened
     by a small ellipse against speckle and closed by a larger one across rims and
     highlights. Tracked: CamShift moves the last window onto the object within a region
     around it, and the mask pixels in the new window are the object. Until first found,
     and in every `relocate_after`-th frame of a run it is not found in: a global search
     over the connected components of the whole frame's mask, taking the one that fits
     best over the table.
   - An image crop: template matching (cv2.matchTemplate, normalised correlation
     coefficient; the crop's alpha channel as mask) over scales and turns in the image.
     Tracked: in colour, in a region around the last match, at its scale times 2^(±1/8)
     and its turn ±10 degrees. Searched: in grey on the frame shrunk to `search_width`
     pixels, at every scale of `scales` and turn of `turns`, the best peaks refined as when
     tracked. A turned crop without alpha is cut to the largest rectangle inside it (no
     mask: several times faster). The match's centre is the object's.
2. Into the world frame.
   - Colour only: by its foot. The outline's furthest point towards the camera (in the
     middle of its width) is the foot nearest the camera; its ray meets the table top
     there, and the centre is half the object's depth further on and half its height up.
     A camera that was placed by points on the table (calibrate --points) is best
     determined on that plane, and a hand holding the object from above leaves its foot
     in view. A crop's match (whose edges are not the object's) and a camera nearly
     straight above: the ray through the centre meets the plane of the object's centre
     standing on the table.
   - RGB-D: the median depth of the object's pixels (the mask in the window; for a crop
     the middle half of the match, within its alpha) puts its visible surface on the ray;
     the centre lies further along the ray by the mean depth of the visible faces of its
     box (upright, axis-aligned with the world) behind their nearest point, weighted by
     the area each shows. Fewer than `min_depth_pixels` readings: colour only.
3. Score and gates. Colour: the fit, the area found over the silhouette of the object's
   box there, must be `min_fit` to `max_area_ratio` (else it is something else of that
   colour); the score is the fit over the object's own fit in full view (the 90th
   percentile of its sightings' fits: its shape and the camera's calibration make it
   differ from 1), capped at 1: the fraction of it in view. A crop: the correlation.
   A position is dropped when the score is below `min_score` (`min_correlation` for a
   crop); when it is further from the last sighting than the object could have moved
   since (`max_speed` times the time, plus `jump_slack`); and when it lies in the window
   another object of the same appearance took in this frame. A dropped frame leaves the
   window where the object was last seen.

So a hand that covers the object does not move it: the frames in which less than
`min_score` of it shows are absent, and between them the window waits where it was. A
partly covered object still found is off by up to a quarter of its size. An object that
is carried moves, and the sightings follow it as long as enough of it shows between the
fingers; with colour only each is placed as if standing on the table, so a lifted object
is placed beyond where it is along its ray: lifted by h, by h times the horizontal
distance from the camera over the camera's height above it (on the real clip's camera,
about 45 degrees down, a mug lifted 5 cm is placed about 4 cm too far). With depth the
lift is measured. Two objects of the same appearance take different blobs, but which is
which is decided by the declared order at the first frame, not by the images.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from demo2prog.cell import Appearance, Cell
from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.recording import CameraFrame, Recording
from demo2prog.perception.camera_poses import CameraPoses
from demo2prog.perception.markers import CameraModel

if TYPE_CHECKING:
    from demo2prog.perception.hands.lifting import TableSurface

Window = tuple[int, int, int, int]  # x, y, width, height in pixels
SILHOUETTE_POINTS = 16  # around each of the top and bottom ellipses of an object's expected silhouette
MAX_COMPONENTS = 20  # of a global colour search, the largest
MAX_PEAKS = 5  # of a global template search, the best
FOOT_MIN_SLANT_DEG = 10.0  # a ray nearer the vertical sees no foot under the object
FOOT_BAND = 0.3  # the middle of an outline's width (a fraction of its half width) its foot is looked for in
FOOT_PERCENTILE = 98  # of the outline's pixels towards the camera: its edge, not a stray pixel
REFERENCE_HISTORY = 300  # colour: the last fits of a found object its unhidden fit is taken from


@dataclass(frozen=True)
class AppearanceOptions:
    every: int = 1  # every n-th colour frame (find_cell_objects)
    min_score: float = 0.5  # colour: the fraction of the object in view (its fit over its fit in full view) a sighting needs
    min_correlation: float = 0.6  # image crop: the correlation a match needs
    min_fit: float = 0.2  # colour: an area under this times the silhouette of the object's box is not the object
    max_area_ratio: float = 3.0  # colour: an area more than this times the expected is something else
    max_speed: float = 3.0  # m/s an object may move between two sightings (a hand's)
    jump_slack: float = 0.05  # m, added to the distance max_speed allows
    relocate_after: int = 3  # lost, the whole frame is searched in every this many frames
    opening_px: int = 5  # diameter of the ellipse the colour mask is opened by (speckle)
    closing_px: int = 9  # and then closed by (a rim, a highlight or a finger across the object)
    min_blob_px: int = 30  # colour: fewer pixels are no object
    scales: tuple[float, ...] = tuple(2.0 ** (k / 3) for k in range(-3, 4))  # of an image crop, searched
    turns: tuple[float, ...] = tuple(float(a) for a in range(0, 360, 30))  # degrees an image crop is searched turned by
    search_width: int = 320  # px: a global crop search runs on the grey frame shrunk to this width
    min_depth_pixels: int = 20  # depth readings a depth placement needs

    def __post_init__(self) -> None:
        if min(self.every, self.relocate_after, self.opening_px, self.closing_px, self.min_blob_px, self.min_depth_pixels) < 1:
            raise ValueError("AppearanceOptions: every, relocate_after, opening_px, closing_px, min_blob_px, min_depth_pixels >= 1")
        if not (0 < self.min_score <= 1 and 0 < self.min_correlation <= 1 and 0 < self.min_fit < 1 < self.max_area_ratio):
            raise ValueError("AppearanceOptions: min_score and min_correlation in (0, 1], 0 < min_fit < 1 < max_area_ratio")
        if not (self.max_speed > 0 and self.jump_slack >= 0 and self.scales and min(self.scales) > 0 and self.turns and self.search_width >= 64):
            raise ValueError("AppearanceOptions: max_speed positive, jump_slack not negative, scales positive, turns given, search_width >= 64")


@dataclass(frozen=True)
class AppearanceTarget:
    """An object to find: its id, how it looks and the size of its box (m)."""

    object_id: str
    appearance: Appearance
    size: tuple[float, float, float]


@dataclass
class ObjectSightings:
    """Where one object was seen: one row per frame it was found in, world frame."""

    object_id: str
    t_ns: np.ndarray  # (M,) int64, increasing
    position: np.ndarray  # (M, 3) m, the centre of the object's box
    score: np.ndarray  # (M,) in [0, 1]: colour, the fraction in view; crop, the correlation
    with_depth: np.ndarray  # (M,) bool, placed by the depth image (else on the standing-height plane)

    def __post_init__(self) -> None:
        self.t_ns = np.asarray(self.t_ns, dtype=np.int64).reshape(-1)
        self.position = np.asarray(self.position, dtype=np.float64).reshape(-1, 3)
        self.score = np.asarray(self.score, dtype=np.float64).reshape(-1)
        self.with_depth = np.asarray(self.with_depth, dtype=bool).reshape(-1)

    def __len__(self) -> int:
        return len(self.t_ns)

    def median_between(self, start_ns: int, end_ns: int) -> np.ndarray | None:
        """(3,) the median position of the sightings from `start_ns` to `end_ns`, or None."""
        inside = (self.t_ns >= start_ns) & (self.t_ns <= end_ns)
        return np.median(self.position[inside], axis=0) if inside.any() else None

    def seen_at(self, t_ns: int, window_ns: int) -> np.ndarray | None:
        """(3,) the score-weighted mean position of the sightings in the `window_ns` up to
        `t_ns`, or None (the hand's inference: which part lay where a grasp began)."""
        rows = (self.t_ns >= t_ns - window_ns) & (self.t_ns <= t_ns) & (self.score > 0)
        if not rows.any():
            return None
        weights = self.score[rows] / self.score[rows].sum()
        return weights @ self.position[rows]


@dataclass
class FoundObjects:
    sightings: dict[str, ObjectSightings]  # by object id, one per target (empty when never found)
    frames: int = 0  # colour frames looked at
    seconds: float = 0.0  # wall time, decoding included
    processing_seconds: float = 0.0  # of it, finding and placing the objects
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


# ------------------------------------------------------------------ entry points


def find_cell_objects(
    demo: str,
    recording: Recording,
    cell: Cell,
    ancestors: Callable[[str], list[str]] | None = None,
    options: AppearanceOptions | None = None,
    fov: float | None = None,
    only: Collection[str] | None = None,
    camera: tuple[CameraModel, CameraPoses] | None = None,
) -> FoundObjects:
    """The cell's objects that have an appearance (their own or their classes',
    `ancestors(owl_class)` most specific first), or of them `only` those named, found in
    the recording's first colour stream. `camera`: the camera model and its poses at the
    frames of that stream as the hand-estimation stage found them (None: found here as
    that stage finds them; `fov`: --fov). No images or no appearance: nothing found, no
    notes."""
    from demo2prog.perception.hands.stage import camera_poses, stream_camera, table_surface

    options = options or AppearanceOptions()
    targets = appearance_targets(cell, ancestors or (lambda owl_class: [owl_class]))
    targets = [t for t in targets if only is None or t.object_id in only]
    if not targets or not recording.cameras:
        return FoundObjects({})
    stream = recording.cameras[0]
    warnings: list[str] = []
    if camera is None:
        model, warnings = stream_camera(demo, recording, stream, cell, fov)
        camera = model, camera_poses(demo, recording, stream, cell, model)
    found = find_objects(stream.frames(options.every), *camera, table_surface(cell), targets, options, stream.topic)
    found.warnings[:0] = warnings
    return found


def appearance_targets(cell: Cell, ancestors: Callable[[str], list[str]]) -> list[AppearanceTarget]:
    """The cell's objects with an appearance, in declared order (the table is never one).
    An appearance without a size is a DemoError at the appearance."""
    targets = []
    for cell_object in cell.objects:
        spec = cell.spec_for(cell_object.id, ancestors(cell_object.owl_class))
        if spec.appearance is None or cell_object.id == cell.table.id:
            continue
        if spec.size is None:
            raise DemoError(
                cell.path,
                f"object '{cell_object.id}': finding it by its appearance needs its size (here or in its class '{cell_object.owl_class}')",
                Location(line=spec.appearance.line or cell_object.line),
            )
        targets.append(AppearanceTarget(cell_object.id, spec.appearance, spec.size))
    return targets


def find_objects(
    frames: Iterable[CameraFrame],
    camera: CameraModel,
    poses: CameraPoses,
    table: TableSurface,
    targets: list[AppearanceTarget],
    options: AppearanceOptions | None = None,
    topic: str = "the colour images",
) -> FoundObjects:
    """Each target found in `frames` (read one at a time, never held) and placed in the
    world frame; a note per object, a warning for one never found."""
    options = options or AppearanceOptions()
    trackers = [_Tracker(target, _finder(target.appearance, options), table, options) for target in targets]
    count = no_pose = 0
    start = time.perf_counter()
    processing = 0.0
    for frame in frames:
        count += 1
        world_camera = poses.at(frame.t_ns)
        if world_camera is None:
            no_pose += 1
            continue
        begun = time.perf_counter()
        view = _View(frame.rgb, frame.depth, world_camera, camera)
        claimed: dict[str, list[Window]] = {}
        for tracker in trackers:
            tracker.step(view, frame.t_ns, claimed.setdefault(_appearance_key(tracker.target.appearance), []))
        processing += time.perf_counter() - begun
    found = FoundObjects({t.target.object_id: t.sightings() for t in trackers}, count, time.perf_counter() - start, processing)
    for tracker in trackers:
        found.notes.append(tracker.note(count))
        if not len(found.sightings[tracker.target.object_id]):
            found.warnings.append(tracker.never_found(count, topic))
    if no_pose:
        found.notes.append(f"objects not looked for in {no_pose} of {count} frames of {topic}: the camera's pose is unknown there")
    return found


def _appearance_key(appearance: Appearance) -> str:
    return repr(appearance.hsv) if appearance.hsv is not None else f"image:{appearance.image_name}"


# ------------------------------------------------------------------ one frame


class _View:
    """One frame as the finders see it: its images (HSV and a shrunk copy made when first
    asked for) and the camera's pose."""

    def __init__(self, rgb: np.ndarray, depth: np.ndarray | None, world_camera: np.ndarray, camera: CameraModel):
        self.rgb, self.depth, self.world_camera, self.camera = rgb, depth, world_camera, camera
        self._hsv: np.ndarray | None = None
        self._shrunk: dict[tuple[int, bool], tuple[np.ndarray, float]] = {}

    @property
    def size(self) -> tuple[int, int]:
        return self.rgb.shape[1], self.rgb.shape[0]

    @property
    def hsv(self) -> np.ndarray:
        import cv2

        if self._hsv is None:
            self._hsv = cv2.cvtColor(self.rgb, cv2.COLOR_RGB2HSV)
        return self._hsv

    def shrunk(self, width: int, grey: bool = False) -> tuple[np.ndarray, float]:
        """The image (colour, or `grey`) at most `width` pixels wide, and its scale (<= 1)."""
        import cv2

        if (width, grey) not in self._shrunk:
            factor = min(1.0, width / self.size[0])
            image = self.rgb if factor == 1.0 else cv2.resize(self.rgb, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA)
            self._shrunk[(width, grey)] = (cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if grey else image, factor)
        return self._shrunk[(width, grey)]

    def ray(self, pixel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The viewing ray through an image point: (its point at depth 1 in the camera frame
        (x, y, 1), its unit direction in the world frame)."""
        import cv2

        normalised = cv2.undistortPoints(np.asarray(pixel, dtype=np.float64).reshape(1, 1, 2), self.camera.intrinsics, self.camera.distortion)
        in_camera = np.array([*normalised.reshape(2), 1.0])
        direction = self.world_camera[:3, :3] @ in_camera
        return in_camera, direction / np.linalg.norm(direction)

    def project(self, points: np.ndarray) -> np.ndarray | None:
        """World points (N, 3) -> pixels (N, 2); None if any is not in front of the camera."""
        import cv2

        camera_world = np.linalg.inv(self.world_camera)
        in_camera = points @ camera_world[:3, :3].T + camera_world[:3, 3]
        if (in_camera[:, 2] <= 1e-6).any():
            return None
        pixels, _ = cv2.projectPoints(in_camera, np.zeros(3), np.zeros(3), self.camera.intrinsics, self.camera.distortion)
        return pixels.reshape(-1, 2)


@dataclass
class _Candidate:
    """Where a finder sees the object in one frame."""

    window: Window
    centre: np.ndarray  # (2,) px, the image position that is lifted
    measure: float  # colour: the area in pixels; crop: the correlation
    extent: np.ndarray  # (h, w) bool in the window: what the object covers (its outline: its foot)
    core: np.ndarray  # (h, w) bool in the window: pixels surely on the object (its depth)
    scale: float = 1.0  # crop: of the template matched
    turn: float = 0.0  # crop: degrees the template matched is turned by in the image


class _Finder(Protocol):
    """Where an appearance is in a frame: near its last place (`track`), or anywhere (`search`)."""

    def track(self, view: _View, last: _Candidate) -> list[_Candidate]: ...

    def search(self, view: _View) -> list[_Candidate]: ...


def _finder(appearance: Appearance, options: AppearanceOptions) -> _Finder:
    if appearance.hsv is not None:
        return _ColourFinder(appearance.hsv, options)
    return _CropFinder(appearance.image, appearance.mask, options)


def _grown(window: Window, size: tuple[int, int], margin: float = 1.0) -> Window:
    """The window grown by `margin` times its width and height on each side, inside the image."""
    x, y, w, h = window
    dx, dy = int(math.ceil(margin * max(w, 1))), int(math.ceil(margin * max(h, 1)))
    x0, y0 = max(0, x - dx), max(0, y - dy)
    x1, y1 = min(size[0], x + w + dx), min(size[1], y + h + dy)
    return x0, y0, max(0, x1 - x0), max(0, y1 - y0)


def _inside(point: np.ndarray, window: Window) -> bool:
    x, y, w, h = window
    return x <= point[0] < x + w and y <= point[1] < y + h


# ------------------------------------------------------------------ colour


class _ColourFinder:
    """A colour range, back-projected and tracked with CamShift."""

    def __init__(self, hsv: tuple[int, ...], options: AppearanceOptions):
        import cv2

        h_min, s_min, v_min, h_max, s_max, v_max = hsv
        hues = np.r_[h_min:180, 0 : h_max + 1] if h_min > h_max else np.arange(h_min, h_max + 1)
        self.histogram = np.zeros((180, 256), dtype=np.float32)
        self.histogram[np.ix_(hues, np.arange(s_min, s_max + 1))] = 255.0
        self.value_low, self.value_high = np.array([0, 0, v_min], np.uint8), np.array([255, 255, v_max], np.uint8)
        self.opening = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (options.opening_px, options.opening_px))
        self.closing = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (options.closing_px, options.closing_px))
        self.options = options

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """(h, w) uint8, 255 where a pixel of `hsv` is in the range."""
        import cv2

        hue_saturation = cv2.calcBackProject([hsv], [0, 1], self.histogram, [0, 180, 0, 256], 1)
        in_range = cv2.bitwise_and(hue_saturation, cv2.inRange(hsv, self.value_low, self.value_high))
        return cv2.morphologyEx(cv2.morphologyEx(in_range, cv2.MORPH_OPEN, self.opening), cv2.MORPH_CLOSE, self.closing)

    def track(self, view: _View, last: _Candidate) -> list[_Candidate]:
        import cv2

        rx, ry, rw, rh = region = _grown(last.window, view.size)
        if rw == 0 or rh == 0:
            return []
        mask = self.mask(np.ascontiguousarray(view.hsv[ry : ry + rh, rx : rx + rw]))
        x, y, w, h = last.window
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1.0)
        _, (wx, wy, ww, wh) = cv2.CamShift(mask, (x - rx, y - ry, max(w, 1), max(h, 1)), criteria)
        if ww <= 0 or wh <= 0:
            return []
        inside = mask[wy : wy + wh, wx : wx + ww] > 0
        area = int(inside.sum())
        if area < self.options.min_blob_px:
            return []
        rows, columns = np.nonzero(inside)
        centre = np.array([columns.mean() + wx + rx, rows.mean() + wy + ry])
        return [_Candidate((wx + region[0], wy + region[1], ww, wh), centre, float(area), inside, inside)]

    def search(self, view: _View) -> list[_Candidate]:
        import cv2

        _, labels, stats, centroids = cv2.connectedComponentsWithStats(self.mask(view.hsv), connectivity=8)
        areas = stats[1:, cv2.CC_STAT_AREA]
        order = [i + 1 for i in np.argsort(-areas, kind="stable")[:MAX_COMPONENTS] if areas[i] >= self.options.min_blob_px]
        candidates = []
        for label in order:
            x, y, w, h = (int(v) for v in stats[label, :4])
            pixels = labels[y : y + h, x : x + w] == label
            candidates.append(_Candidate((x, y, w, h), centroids[label].astype(np.float64), float(stats[label, cv2.CC_STAT_AREA]), pixels, pixels))
        return candidates


# ------------------------------------------------------------------ image crops


class _CropFinder:
    """An image crop, found by template matching over scales and turns in the image."""

    TRACK_SCALES = (2.0 ** (-1 / 8), 1.0, 2.0 ** (1 / 8))  # times the last match's, while tracked
    TRACK_TURNS = (-10.0, 0.0, 10.0)  # degrees added to the last match's

    def __init__(self, image: np.ndarray, mask: np.ndarray | None, options: AppearanceOptions):
        import cv2

        self.image, self.mask, self.options = image, mask, options
        self.grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        self._templates: dict[tuple[int, int, int, bool], tuple[np.ndarray, np.ndarray | None] | None] = {}

    def template(self, scale: float, turn: float, grey: bool = False) -> tuple[np.ndarray, np.ndarray | None] | None:
        """The crop (colour, or `grey`) at `scale`, turned by `turn` degrees (anticlockwise in
        the image), and its mask (None: all of it); None when under 8 pixels a side."""
        height, width = self.image.shape[:2]
        size = (round(width * scale), round(height * scale))
        key = (*size, round(turn) % 360, grey)
        if key not in self._templates:
            self._templates[key] = None if min(size) < 8 else _turned(self.grey if grey else self.image, self.mask, size, key[2])
        return self._templates[key]

    def _best(self, image: np.ndarray, scale: float, turn: float, offset: tuple[int, int]) -> _Candidate | None:
        """The best match of the crop at `scale` and `turn` in `image` (its top-left at
        `offset` in the frame)."""
        import cv2

        template = self.template(scale, turn)
        response = None if template is None else _response(image, *template)
        if response is None:
            return None
        _, value, _, (x, y) = cv2.minMaxLoc(response)
        height, width = template[0].shape[:2]
        window = (x + offset[0], y + offset[1], width, height)
        extent = np.ones((height, width), dtype=bool) if template[1] is None else template[1] > 0
        centre = np.array([window[0] + (width - 1) / 2, window[1] + (height - 1) / 2])
        return _Candidate(window, centre, float(value), extent, _middle(extent), scale, turn)

    def track(self, view: _View, last: _Candidate) -> list[_Candidate]:
        return self._around(view, last.window, last.scale, last.turn)

    def _around(self, view: _View, window: Window, scale: float, turn: float) -> list[_Candidate]:
        """The best match in a region about `window`, at scales and turns near the given."""
        x, y, w, h = _grown(window, view.size)
        region = view.rgb[y : y + h, x : x + w]
        tried = (self._best(region, scale * step, turn + angle, (x, y)) for step in self.TRACK_SCALES for angle in self.TRACK_TURNS)
        found = [c for c in tried if c is not None]
        return [max(found, key=lambda c: c.measure)] if found else []

    def search(self, view: _View) -> list[_Candidate]:
        """The best peaks over the shrunk grey frame at every scale and turn, each refined in
        colour at full size."""
        image, factor = view.shrunk(self.options.search_width, grey=True)
        peaks: list[tuple[float, int, int, float, float, int, int]] = []  # correlation, x, y (shrunk), scale, turn, template size
        for scale in self.options.scales:
            for turn in self.options.turns:
                template = self.template(scale * factor, turn, grey=True)
                response = None if template is None else _response(image, *template)
                if response is None:
                    continue
                height, width = template[0].shape[:2]
                peaks += [(value, x, y, scale, turn, width, height) for value, x, y in _peaks(response, width, height, MAX_PEAKS)]
        peaks.sort(key=lambda p: -p[0])
        candidates = []
        for _, x, y, scale, turn, width, height in peaks[:MAX_PEAKS]:
            coarse = (int(x / factor), int(y / factor), int(math.ceil(width / factor)), int(math.ceil(height / factor)))
            candidates += self._around(view, _grown(coarse, view.size, 0.25), scale, turn)
        return candidates


def _turned(image: np.ndarray, mask: np.ndarray | None, size: tuple[int, int], turn: int) -> tuple[np.ndarray, np.ndarray | None]:
    """An image resized to `size` and turned by `turn` degrees about its centre. Without a
    mask, the largest rectangle of its proportions inside the turned image (no mask needed,
    which matches several times faster); with one, the whole turned image on a canvas, the
    mask turned with it (uint8)."""
    import cv2

    interpolation = cv2.INTER_AREA if size[0] < image.shape[1] else cv2.INTER_LINEAR
    scaled = cv2.resize(image, size, interpolation=interpolation)
    alpha = None if mask is None else cv2.resize(mask.astype(np.uint8) * 255, size, interpolation=cv2.INTER_NEAREST)
    if turn == 0:
        return scaled, alpha
    cos, sin = abs(math.cos(math.radians(turn))), abs(math.sin(math.radians(turn)))
    width, height = size
    canvas = (int(math.ceil(width * cos + height * sin)), int(math.ceil(width * sin + height * cos)))
    rotation = cv2.getRotationMatrix2D(((width - 1) / 2, (height - 1) / 2), turn, 1.0)
    rotation[:, 2] += [(canvas[0] - width) / 2, (canvas[1] - height) / 2]
    turned = cv2.warpAffine(scaled, rotation, canvas, flags=cv2.INTER_LINEAR)
    if alpha is not None:
        return turned, np.where(cv2.warpAffine(alpha, rotation, canvas, flags=cv2.INTER_NEAREST) >= 128, 255, 0).astype(np.uint8)
    shrink = min(width / (width * cos + height * sin), height / (width * sin + height * cos))  # the inscribed rectangle
    inner = (max(1, int(width * shrink)), max(1, int(height * shrink)))
    x0, y0 = (canvas[0] - inner[0]) // 2, (canvas[1] - inner[1]) // 2
    return np.ascontiguousarray(turned[y0 : y0 + inner[1], x0 : x0 + inner[0]]), None


def _response(image: np.ndarray, template: np.ndarray, mask: np.ndarray | None) -> np.ndarray | None:
    """The normalised correlation coefficient of `template` at every place in `image`
    (-1 where it is undefined: a flat patch); None when the template does not fit in it."""
    import cv2

    if image.shape[0] < template.shape[0] or image.shape[1] < template.shape[1]:
        return None
    response = cv2.matchTemplate(image, template, cv2.TM_CCOEFF_NORMED, mask=mask)
    return np.nan_to_num(response, nan=-1.0, posinf=-1.0, neginf=-1.0)


def _middle(extent: np.ndarray) -> np.ndarray:
    """The middle half (across and down) of a match, within the crop's alpha: the pixels
    whose depth is the object's, not the table's around it."""
    height, width = extent.shape
    middle = np.zeros_like(extent)
    middle[height // 4 : height - height // 4, width // 4 : width - width // 4] = True
    return middle & extent


def _peaks(response: np.ndarray, width: int, height: int, count: int) -> list[tuple[float, int, int]]:
    """The `count` best maxima of a match response, each at least a template apart."""
    import cv2

    response = response.copy()
    out = []
    for _ in range(count):
        _, value, _, (x, y) = cv2.minMaxLoc(response)
        if value <= -1.0:
            break
        out.append((float(value), x, y))
        response[max(0, y - height // 2) : y + height // 2 + 1, max(0, x - width // 2) : x + width // 2 + 1] = -1.0
    return out


# ------------------------------------------------------------------ into the world


def foot_position(view: _View, candidate: _Candidate, size: tuple[float, float, float], table_height: float) -> np.ndarray | None:
    """Colour only: the object's centre from its foot, standing on the table. The outline's
    furthest point towards the camera (along the image direction of the horizontal from the
    object to the camera, within the middle of the outline's width) is the foot nearest the
    camera; its ray meets the table top there, and the centre is half the object's depth
    further away and half its height up. A camera nearly straight above (the ray within
    FOOT_MIN_SLANT_DEG of the vertical) sees no foot: the centroid's ray, as
    `standing_position`."""
    guess = standing_position(view, candidate.centre, size, table_height)
    if guess is None:
        return None
    toward = view.world_camera[:3, 3] - guess
    if math.hypot(toward[0], toward[1]) < math.tan(math.radians(FOOT_MIN_SLANT_DEG)) * toward[2]:
        return guess
    toward = np.array([toward[0], toward[1], 0.0]) / math.hypot(toward[0], toward[1])
    base = guess - np.array([0.0, 0.0, size[2] / 2])
    ends = view.project(np.array([base, base + 0.01 * toward]))
    step = None if ends is None else ends[1] - ends[0]
    if step is None or np.linalg.norm(step) < 1e-6:
        return guess
    along_axis = step / np.linalg.norm(step)
    rows, columns = np.nonzero(candidate.extent)
    offsets = np.column_stack([columns + candidate.window[0], rows + candidate.window[1]]) - candidate.centre
    along, across = offsets @ along_axis, offsets @ np.array([-along_axis[1], along_axis[0]])
    middle = np.abs(across) <= FOOT_BAND * np.ptp(across) / 2
    if middle.sum() < 3:
        return guess
    foot_pixel = candidate.centre + along_axis * np.percentile(along[middle], FOOT_PERCENTILE)
    foot = standing_position(view, foot_pixel, (0.0, 0.0, 0.0), table_height)
    if foot is None:
        return guess
    half_depth = math.hypot(size[0] / 2 * toward[0], size[1] / 2 * toward[1])
    return foot - half_depth * toward + np.array([0.0, 0.0, size[2] / 2])


def standing_position(view: _View, pixel: np.ndarray, size: tuple[float, float, float], table_height: float) -> np.ndarray | None:
    """Colour only: where the ray through `pixel` meets the plane of the object's centre
    standing on the table (None: the ray does not go down to it)."""
    origin = view.world_camera[:3, 3]
    _, direction = view.ray(pixel)
    centre_height = table_height + size[2] / 2
    if direction[2] >= -1e-9 or origin[2] <= centre_height:
        return None
    return origin + direction * ((centre_height - origin[2]) / direction[2])


def depth_position(view: _View, candidate: _Candidate, size: tuple[float, float, float], min_pixels: int) -> np.ndarray | None:
    """RGB-D: the object's centre from the median depth of its pixels, or None with fewer
    than `min_pixels` readings."""
    if view.depth is None:
        return None
    x, y, w, h = candidate.window
    region = view.depth[y : y + h, x : x + w]  # registered to the colour image: the same size
    readings = region[candidate.core[: region.shape[0], : region.shape[1]]]
    readings = readings[np.isfinite(readings) & (readings > 0)]
    if len(readings) < min_pixels:
        return None
    in_camera, direction = view.ray(candidate.centre)
    surface = view.world_camera[:3, :3] @ (in_camera * float(np.median(readings))) + view.world_camera[:3, 3]
    return surface + direction * visible_depth_offset(direction, size)


def visible_depth_offset(direction: np.ndarray, size: tuple[float, float, float]) -> float:
    """How far behind the visible surface of an upright box (axis-aligned with the world)
    its centre lies along a viewing ray `direction` (unit, world): each face that faces
    the camera lies half the box's extent along its axis times the ray's component on
    that axis in front of the centre, and shows an area of the face's area times that
    component; the offset is the area-weighted mean."""
    component = np.abs(np.asarray(direction, dtype=np.float64))
    extent = np.asarray(size, dtype=np.float64)
    face_areas = np.array([extent[1] * extent[2], extent[0] * extent[2], extent[0] * extent[1]])
    shown = face_areas * component
    return float(np.sum(shown * component * extent / 2) / np.sum(shown)) if shown.sum() > 0 else 0.0


def silhouette_area(view: _View, position: np.ndarray, size: tuple[float, float, float]) -> float | None:
    """The image area (px²) of an upright elliptic cylinder of the object's box at
    `position`: the silhouette the object is expected to have there, whatever its yaw."""
    import cv2

    angles = np.linspace(0.0, 2 * np.pi, SILHOUETTE_POINTS, endpoint=False)
    ring = np.column_stack([size[0] / 2 * np.cos(angles), size[1] / 2 * np.sin(angles)])
    points = np.vstack([np.column_stack([ring, np.full(len(ring), dz)]) for dz in (-size[2] / 2, size[2] / 2)]) + position
    pixels = view.project(points)
    if pixels is None:
        return None
    return float(cv2.contourArea(cv2.convexHull(pixels.astype(np.float32))))


# ------------------------------------------------------------------ one object over the frames


@dataclass
class _Counts:
    found: int = 0
    with_depth: int = 0
    low_score: int = 0  # frames a candidate was there but too little of it (or too weak a match)
    jumps: int = 0  # frames the only candidates were too far from the last sighting


class _Tracker:
    def __init__(self, target: AppearanceTarget, finder: _Finder, table: TableSurface, options: AppearanceOptions):
        self.target, self.finder, self.table, self.options = target, finder, table, options
        self.last: _Candidate | None = None
        self.lost = 0
        self.last_t_ns: int | None = None
        self.last_position: np.ndarray | None = None
        self.rows: list[tuple[int, np.ndarray, float, bool]] = []
        self.counts = _Counts()
        self.colour = target.appearance.hsv is not None
        self.min_score = options.min_score if self.colour else options.min_correlation
        self.fits: deque[float] = deque(maxlen=REFERENCE_HISTORY)  # colour: area over the box's silhouette, of the sightings

    def step(self, view: _View, t_ns: int, claimed: list[Window]) -> None:
        """Find the object in one frame; a sighting is kept, and its window claimed."""
        reasons: list[str] = []
        kept = None
        if self.last is not None:
            kept = self._best(view, self.finder.track(view, self.last), t_ns, claimed, reasons, searched=False)
        if kept is None and self._searches():
            kept = self._best(view, self.finder.search(view), t_ns, claimed, reasons, searched=True)
        if kept is None:
            self.lost += 1
            self.counts.low_score += "score" in reasons
            self.counts.jumps += "jump" in reasons and "score" not in reasons
            return
        candidate, position, score, with_depth, fit = kept
        if self.colour:
            self.fits.append(fit)
        self.last, self.lost, self.last_t_ns, self.last_position = candidate, 0, t_ns, position
        self.rows.append((t_ns, position, score, with_depth))
        self.counts.found += 1
        self.counts.with_depth += with_depth
        claimed.append(candidate.window)

    def _searches(self) -> bool:
        """The whole frame is searched until the object is first found, then in every
        `relocate_after`-th frame of a run of frames it is not found in."""
        return self.last is None or (self.lost + 1) % self.options.relocate_after == 0

    def _best(self, view: _View, candidates: list[_Candidate], t_ns: int, claimed: list[Window], reasons: list[str], searched: bool):
        """The preferred candidate that passes the gates: (candidate, position, score, with
        depth, fit) or None."""
        best, best_preference = None, -math.inf
        for candidate in candidates:
            placed = self._place(view, candidate)
            if placed is None:
                continue
            position, with_depth = placed
            if searched and not bool(self.table.covers(position[None])[0]):
                continue
            judged = self._score(view, candidate, position)
            if judged is None or judged[0] < self.min_score:
                reasons.append("score")
                continue
            if not self._reachable(position, t_ns) or any(_inside(candidate.centre, w) for w in claimed):
                reasons.append("jump")
                continue
            score, preference, fit = judged
            if preference > best_preference:
                best, best_preference = (candidate, position, score, with_depth, fit), preference
        return best

    def reference_fit(self) -> float | None:
        """Colour: the fit of the object in full view, the 90th percentile of its sightings'
        fits (None before the first). Its silhouette differs from its box's by its shape,
        and by the camera's calibration; scored against it, a hidden part is what lowers a score."""
        return float(np.percentile(self.fits, 90)) if self.fits else None

    def _score(self, view: _View, candidate: _Candidate, position: np.ndarray) -> tuple[float, float, float] | None:
        """(score, preference among candidates, fit) of a placed candidate, or None when it
        is not the object. A crop: its correlation. Colour: the fit (its area over the
        silhouette of the object's box there) within min_fit..max_area_ratio; the score the
        fit over the reference fit, capped at 1 (1 for the first sighting, which sets it)."""
        if not self.colour:
            return max(0.0, candidate.measure), candidate.measure, math.nan
        expected = silhouette_area(view, position, self.target.size)
        if not expected:
            return None
        fit = candidate.measure / expected
        if not self.options.min_fit <= fit <= self.options.max_area_ratio:
            return None
        reference = self.reference_fit()
        relative = fit / (reference or fit)
        return min(1.0, relative), -abs(math.log(relative)), fit

    def _place(self, view: _View, candidate: _Candidate) -> tuple[np.ndarray, bool] | None:
        position = depth_position(view, candidate, self.target.size, self.options.min_depth_pixels)
        if position is not None:
            return position, True
        if self.colour:
            position = foot_position(view, candidate, self.target.size, self.table.height)
        else:  # a match's window is the crop's, turned and cut: its centre is the object's, its edges are not
            position = standing_position(view, candidate.centre, self.target.size, self.table.height)
        return None if position is None else (position, False)

    def _reachable(self, position: np.ndarray, t_ns: int) -> bool:
        if self.last_position is None:
            return True
        reach = self.options.jump_slack + self.options.max_speed * abs(t_ns - self.last_t_ns) / 1e9
        return float(np.linalg.norm(position - self.last_position)) <= reach

    def sightings(self) -> ObjectSightings:
        rows = self.rows
        return ObjectSightings(
            self.target.object_id,
            np.array([r[0] for r in rows], dtype=np.int64),
            np.array([r[1] for r in rows]).reshape(-1, 3),
            np.array([r[2] for r in rows]),
            np.array([r[3] for r in rows], dtype=bool),
        )

    def note(self, frames: int) -> str:
        counts = self.counts
        depth = f", {counts.with_depth} with depth" if counts.with_depth else ""
        missed = []
        if counts.low_score:
            missed.append(f"{counts.low_score} too little in view")
        if counts.jumps:
            missed.append(f"{counts.jumps} too far from its last sighting")
        dropped = f"; dropped: {', '.join(missed)}" if missed else ""
        reference = self.reference_fit()
        fit = f" (in full view {reference:.2f} of its box's silhouette)" if reference is not None else ""
        return f"{self.target.object_id}: found in {counts.found} of {frames} frames by its {self.target.appearance.label()}{fit}{depth}{dropped}"

    def never_found(self, frames: int, topic: str) -> str:
        appearance = self.target.appearance
        return (
            f"object '{self.target.object_id}' was not found in any of the {frames} frames of {topic} by its {appearance.label()} "
            f"(the cell's line {appearance.line}): nothing of the images places it"
        )
