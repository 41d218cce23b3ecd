"""Rendered scenes of coloured and textured boxes on a table, of known poses, for finding
objects by their appearance (tests/test_appearance.py, benchmarks/appearance.py).

The renderer is the synth one (pybullet's TinyRenderer, demo2prog/synth/render.py): RGB-D
images from a pinhole camera looking down at the table at a slant, as a camera on a tripod
beside a bench does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from demo2prog.ir.geometry import Pose, quat_from_rpy
from demo2prog.ir.recording import CameraFrame
from demo2prog.perception.markers import CameraModel
from demo2prog.synth.render import CameraSpec, Renderer

from synthetic_hands import look_at

FPS = 10.0
BLUE = (0.15, 0.30, 0.85, 1.0)
RED = (0.85, 0.12, 0.10, 1.0)
SKIN = (0.80, 0.60, 0.45, 1.0)
GREEN = (0.20, 0.70, 0.25, 1.0)  # these in none of the scenes here (parts of generated demonstrations: tests/untracked_parts.py)
YELLOW = (0.85, 0.80, 0.10, 1.0)
MAGENTA = (0.75, 0.15, 0.70, 1.0)
BLUE_HSV = [100, 120, 60, 130, 255, 255]  # OpenCV's HSV ranges of the colours as rendered
RED_HSV = [170, 120, 60, 8, 255, 255]  # a hue range through 0
GREEN_HSV = [45, 100, 60, 75, 255, 255]
YELLOW_HSV = [20, 120, 60, 35, 255, 255]
MAGENTA_HSV = [140, 120, 60, 165, 255, 255]


@dataclass
class Box:
    """A box of the scene; `pose(k)` its pose in frame k (None: not in the scene then)."""

    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    pose: Callable[[int], Pose | None]
    texture: np.ndarray | None = None  # RGB image on its top face


def slanted_camera(width: int = 640, height: int = 480, focal: float = 600.0, eye=(0.0, -0.55, 0.75), target=(0.0, 0.05, 0.0)) -> CameraSpec:
    """A camera about 0.9 m from the middle of the table, looking down at about 50 degrees."""
    pose = Pose.from_matrix(look_at(np.array(eye, dtype=float), np.array(target, dtype=float))).rounded(9)
    return CameraSpec(width, height, focal, focal, (width - 1) / 2, (height - 1) / 2, pose, frame_id="camera", near=0.05, far=3.0)


def camera_model(spec: CameraSpec) -> CameraModel:
    return CameraModel(spec.intrinsics(), np.zeros(5), spec.pose, "synthetic")


def standing(x: float, y: float, size: tuple[float, float, float], yaw_deg: float = 0.0, lift: float = 0.0) -> Pose:
    """A box standing on the table (whose top is z = 0) at (x, y), turned by `yaw_deg`, raised by `lift`."""
    return Pose.from_arrays(np.array([x, y, size[2] / 2 + lift]), quat_from_rpy(0.0, 0.0, np.radians(yaw_deg)))


def texture(rng: np.random.Generator, side: int = 96) -> np.ndarray:
    """A label of coloured blobs and stripes: texture a template can be matched by."""
    import cv2

    image = np.full((side, side, 3), 235, dtype=np.uint8)
    for _ in range(14):
        centre = tuple(int(v) for v in rng.integers(0, side, 2))
        colour = tuple(int(v) for v in rng.integers(0, 200, 3))
        cv2.circle(image, centre, int(rng.integers(side // 12, side // 5)), colour, -1)
    cv2.rectangle(image, (side // 8, side // 8), (side - side // 8, side // 3), (20, 20, 20), 3)
    return image


def render(boxes: list[Box], camera: CameraSpec, frames: int, supersample: int = 2) -> list[CameraFrame]:
    """RGB-D frames of the boxes at their poses, FPS frames a second from t = 0."""
    out = []
    parked = Pose((0.0, 0.0, -5.0))  # a box out of the scene: under the table
    with Renderer(camera, supersample) as renderer:
        bodies = []
        for box in boxes:
            body = renderer.box(box.size, box.rgba, parked)
            label = None
            if box.texture is not None:
                label = renderer.quad(box.texture, box.size[0] * 0.96, box.size[1] * 0.96, parked)
            bodies.append((body, label))
        for k in range(frames):
            for box, (body, label) in zip(boxes, bodies):
                pose = box.pose(k) or parked
                renderer.place(body, pose)
                if label is not None:
                    renderer.place(label, pose.compose(Pose((0.0, 0.0, box.size[2] / 2 + 0.0005))))
            rgb, depth = renderer.render()
            out.append(CameraFrame(k, frame_time(k), rgb, depth))
    return out


def frame_time(k: int) -> int:
    return round(k * 1e9 / FPS)


def crop_of(frame: CameraFrame, camera: CameraSpec, pose: Pose, size: tuple[float, float, float]) -> np.ndarray:
    """The image of a box in a frame: the bounding rectangle of its projected corners."""
    corners = np.array([[sx, sy, sz] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5) for sz in (-0.5, 0.5)]) * np.array(size)
    world = corners @ pose.matrix()[:3, :3].T + pose.p
    camera_world = np.linalg.inv(camera.pose.matrix())
    in_camera = world @ camera_world[:3, :3].T + camera_world[:3, 3]
    pixels = in_camera[:, :2] / in_camera[:, 2:] * [camera.fx, camera.fy] + [camera.cx, camera.cy]
    (x0, y0), (x1, y1) = np.floor(pixels.min(axis=0)).astype(int), np.ceil(pixels.max(axis=0)).astype(int)
    return np.ascontiguousarray(frame.rgb[y0 : y1 + 1, x0 : x1 + 1])
