"""RGB-D frames of generated scenes, rendered with pybullet's TinyRenderer (CPU, headless).

Objects are boxes of their sizes; ArUco markers and the ChArUco calibration board are
textured quads (marker images from `cv2.aruco`, written as PNG textures to a temporary
directory that is removed when the renderer closes). The camera is a pinhole without
distortion, fixed in the world.

Pixel convention: OpenCV's, the centre of pixel (u, v) is at integer coordinates (u,
v) and `fx, fy, cx, cy` are those of the CameraInfo `k` matrix. TinyRenderer samples
column i at x = i and row j at y = j + 1 of the viewport (y from the top), so the
OpenGL projection below puts the principal point there; the renderer draws at
`supersample` times the resolution and averages blocks of pixels (a real sensor
integrates light over each pixel), which makes edges sub-pixel accurate. A block's
mean sample lies at (s - 1) / 2 fine pixels from its first one, hence the fine
principal point s * c + (s - 1) / 2.

Depth: TinyRenderer's depth buffer holds OpenGL window depth d in [0, 1]; the metric
depth along the optical axis is z = far * near / (far - (far - near) * d).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

import numpy as np

from demo2prog.ir.geometry import Pose, quat_from_rpy

TABLE_RGBA = (0.62, 0.58, 0.52, 1.0)
QUAD_CELL = 0.01  # m, edge of the triangle pairs textured quads are made of


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera without distortion, fixed in the world."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    pose: Pose  # the optical frame (x right, y down, z forward) in the world frame
    frame_id: str = "camera_color_optical_frame"
    near: float = 0.1  # m, clipping planes of the renderer
    far: float = 3.0

    def intrinsics(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def _overhead_pose() -> Pose:
    """About 1 m above the table looking down at the middle of the scene, image x along
    world -y, a few degrees off square (as a real mount is)."""
    down = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]).T  # columns: camera axes in the world
    tilt = Pose.from_arrays(np.zeros(3), quat_from_rpy(*np.radians([1.5, -2.0, 3.0]))).matrix()[:3, :3]
    rotation = down @ tilt
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation, np.array([0.46, 0.015, 0.0]) - 1.02 * rotation[:, 2]
    return Pose.from_matrix(m).rounded(9)


# The camera of the rendered examples: 640 x 480, about 50 x 38 degrees field of view.
OVERHEAD_CAMERA = CameraSpec(width=640, height=480, fx=692.5, fy=691.8, cx=323.2, cy=237.6, pose=_overhead_pose())


@dataclass
class Frame:
    t_ns: int
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 m along the optical axis, NaN where nothing is


def _pybullet():
    """Import pybullet without the banner its C code prints at import (stdout or stderr)."""
    import sys

    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            import pybullet

            with contextlib.suppress(Exception):
                ctypes.CDLL(None).fflush(None)
    finally:
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)
    return pybullet


class Renderer:
    """A pybullet DIRECT client with a table, boxes and textured quads; `render()` gives RGB-D."""

    def __init__(self, camera: CameraSpec, supersample: int = 2):
        self.p = _pybullet()
        self.camera = camera
        self.supersample = supersample
        self.client = self.p.connect(self.p.DIRECT)
        self._textures = Path(tempfile.mkdtemp(prefix="demo2prog-render-"))
        self._count = 0
        self._view = self._view_matrix(camera.pose)
        self._projection = self._projection_matrix()
        self.box((3.0, 3.0, 0.02), TABLE_RGBA, Pose((0.5, 0.0, -0.01)))  # the table top at z = 0

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_) -> None:
        self.close()

    def close(self) -> None:
        if self.client is not None:
            self.p.disconnect(self.client)
            self.client = None
        shutil.rmtree(self._textures, ignore_errors=True)

    # -- scene

    def box(self, size: tuple[float, float, float], rgba: tuple[float, ...], pose: Pose | None = None) -> int:
        shape = self.p.createVisualShape(self.p.GEOM_BOX, halfExtents=[s / 2 for s in size], rgbaColor=list(rgba), physicsClientId=self.client)
        return self._body(shape, pose)

    def quad(self, image: np.ndarray, width: float, height: float, pose: Pose | None = None) -> int:
        """A flat rectangle of `width` x `height` m in its x-y plane, facing +z, showing
        `image` (grey or RGB, row 0 at +y) stretched over it."""
        import cv2

        # A grid of small triangles: TinyRenderer interpolates texture coordinates linearly
        # in screen space, which bends the texture of a large tilted triangle.
        columns, rows = max(1, int(np.ceil(width / QUAD_CELL))), max(1, int(np.ceil(height / QUAD_CELL)))
        u, v = np.meshgrid(np.linspace(0.0, 1.0, columns + 1), np.linspace(0.0, 1.0, rows + 1))
        uvs = np.column_stack([u.ravel(), v.ravel()])
        vertices = np.column_stack([(uvs[:, 0] - 0.5) * width, (uvs[:, 1] - 0.5) * height, np.zeros(len(uvs))])
        corner = (np.arange(rows)[:, None] * (columns + 1) + np.arange(columns)[None, :]).ravel()
        indices = np.stack([corner, corner + 1, corner + columns + 2, corner, corner + columns + 2, corner + columns + 1], axis=1)
        shape = self.p.createVisualShape(
            self.p.GEOM_MESH,
            vertices=vertices.tolist(),
            indices=indices.ravel().tolist(),
            uvs=uvs.tolist(),
            normals=[[0.0, 0.0, 1.0]] * len(uvs),
            physicsClientId=self.client,
        )
        body = self._body(shape, pose)
        self._count += 1
        path = self._textures / f"texture{self._count}.png"
        cv2.imwrite(str(path), image if image.ndim == 2 else image[..., ::-1])
        texture = self.p.loadTexture(str(path), physicsClientId=self.client)
        self.p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=self.client)
        return body

    def marker(self, dictionary: str, marker_id: int, size: float, pose: Pose | None = None) -> int:
        """An ArUco marker of edge `size` with a white quiet zone one bit wide around it."""
        image, side = marker_texture(dictionary, marker_id, size)
        return self.quad(image, side, side, pose)

    def place(self, body: int, pose: Pose) -> None:
        self.p.resetBasePositionAndOrientation(body, list(pose.position), list(pose.orientation), physicsClientId=self.client)

    def _body(self, shape: int, pose: Pose | None) -> int:
        pose = pose or Pose()
        return self.p.createMultiBody(
            baseMass=0, baseVisualShapeIndex=shape, basePosition=list(pose.position), baseOrientation=list(pose.orientation), physicsClientId=self.client
        )

    # -- camera

    @staticmethod
    def _view_matrix(pose: Pose) -> list[float]:
        """OpenGL view matrix (camera looks along its -z, y up) from the optical frame's pose."""
        view = np.diag([1.0, -1.0, -1.0, 1.0]) @ np.linalg.inv(pose.matrix())
        return view.T.reshape(-1).tolist()  # column-major

    def _projection_matrix(self) -> list[float]:
        c, s = self.camera, self.supersample
        width, height = c.width * s, c.height * s
        fx, fy = c.fx * s, c.fy * s
        cx, cy = c.cx * s + (s - 1) / 2, c.cy * s + (s - 1) / 2
        near, far = c.near, c.far
        m = np.zeros((4, 4))
        m[0, 0], m[0, 2] = 2 * fx / width, 1 - 2 * cx / width
        m[1, 1], m[1, 2] = 2 * fy / height, 2 * (cy + 1) / height - 1
        m[2, 2], m[2, 3] = -(far + near) / (far - near), -2 * far * near / (far - near)
        m[3, 2] = -1.0
        return m.T.reshape(-1).tolist()

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) uint8 RGB and (H, W) float32 depth in metres (NaN: beyond the far plane)."""
        c, s = self.camera, self.supersample
        width, height = c.width * s, c.height * s
        _, _, rgba, buffer, _ = self.p.getCameraImage(
            width, height, self._view, self._projection,
            renderer=self.p.ER_TINY_RENDERER, shadow=0, flags=self.p.ER_NO_SEGMENTATION_MASK,
            lightDirection=[0.3, 0.2, 1.0], lightAmbientCoeff=0.55, lightDiffuseCoeff=0.45, lightSpecularCoeff=0.0,
            physicsClientId=self.client,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].astype(np.float32)
        d = np.asarray(buffer, dtype=np.float64).reshape(height, width)
        z = c.far * c.near / (c.far - (c.far - c.near) * d)
        z[d >= 1.0 - 1e-7] = np.nan
        rgb = rgb.reshape(c.height, s, c.width, s, 3).mean(axis=(1, 3))
        z = z.reshape(c.height, s, c.width, s).mean(axis=(1, 3))
        return np.round(rgb).astype(np.uint8), z.astype(np.float32)


def marker_texture(dictionary: str, marker_id: int, size: float, pixels_per_bit: int = 24) -> tuple[np.ndarray, float]:
    """The marker image with a one-bit white border, and that image's edge length in metres."""
    import cv2

    aruco = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    bits = aruco.markerSize + 2  # the code and its black border
    image = cv2.aruco.generateImageMarker(aruco, marker_id, bits * pixels_per_bit, borderBits=1)
    image = cv2.copyMakeBorder(image, pixels_per_bit, pixels_per_bit, pixels_per_bit, pixels_per_bit, cv2.BORDER_CONSTANT, value=255)
    return image, size * (bits + 2) / bits


@dataclass
class SceneItem:
    """A box (and optionally a marker on it) whose pose follows a list of events."""

    body: int
    marker_body: int | None = None
    marker_pose: Pose | None = None  # in the object frame
    t_ns: list[int] = field(default_factory=list)
    poses: list[Pose] = field(default_factory=list)

    def pose_at(self, t_ns: int) -> Pose:
        index = max(int(np.searchsorted(self.t_ns, t_ns, side="right")) - 1, 0)
        return self.poses[index]


# ------------------------------------------------------------------ scenes

CLASS_RGBA = {
    "MountingPlate": (0.80, 0.80, 0.77, 1.0),
    "DinRail": (0.66, 0.67, 0.70, 1.0),
    "WireDuct": (0.42, 0.45, 0.47, 1.0),
    "DuctCover": (0.55, 0.58, 0.60, 1.0),
    "Tray": (0.20, 0.30, 0.55, 1.0),
    "ToolHolder": (0.25, 0.25, 0.27, 1.0),
    "Screwdriver": (0.85, 0.20, 0.15, 1.0),
    "Screw": (0.75, 0.75, 0.75, 1.0),
    "GroundTerminalBlock": (0.30, 0.60, 0.30, 1.0),
}
DEFAULT_RGBA = (0.30, 0.45, 0.75, 1.0)  # terminal blocks and anything else


def image_times(demo, fps: float) -> np.ndarray:
    """Every k-th hand frame (30 fps) for `fps` images per second."""
    from demo2prog.synth.generator import FPS

    step = round(FPS / fps)
    if step < 1 or abs(FPS / step - fps) > 1e-6:
        raise ValueError(f"the image rate must divide {FPS:g} fps, got {fps:g}")
    return demo.hands[0].t_ns[::step]


def render_demonstration(
    demo, fps: float = 3.0, camera: CameraSpec = OVERHEAD_CAMERA, supersample: int = 2, colours: Mapping[str, tuple[float, ...]] | None = None
) -> list[Frame]:
    """RGB-D frames of a demonstration's objects (boxes, marker labels) at `fps`, each in
    its class's colour, or in `colours[object id]` (RGBA, 0..1) where given."""
    scenario = demo.scenario
    colours = colours or {}
    frames = []
    with Renderer(camera, supersample) as renderer:
        items: dict[str, SceneItem] = {}
        for obj in scenario.objects:
            item = SceneItem(renderer.box(obj.size, colours.get(obj.id, CLASS_RGBA.get(obj.owl_class, DEFAULT_RGBA))))
            if obj.marker is not None:
                item.marker_body = renderer.marker(scenario.marker_dictionary, obj.marker.id, obj.marker.size)
                item.marker_pose = obj.marker.pose
            items[obj.id] = item
        for event in demo.object_events:  # sorted by time
            items[event.object_id].t_ns.append(event.t_ns)
            items[event.object_id].poses.append(event.pose)
        for t_ns in image_times(demo, fps):
            for item in items.values():
                pose = item.pose_at(int(t_ns))
                renderer.place(item.body, pose)
                if item.marker_body is not None:
                    renderer.place(item.marker_body, pose.compose(item.marker_pose))
            rgb, depth = renderer.render()
            frames.append(Frame(int(t_ns), rgb, depth))
    return frames


# ------------------------------------------------------------------ calibration board


def charuco_board():
    """The board of the rendered calibration recording (examples/*/board.yaml describe it)."""
    from demo2prog.calibration import BoardSpec

    return BoardSpec(
        path="board.yaml",
        dictionary="DICT_5X5_50",
        squares=(7, 5),
        square_length=0.06,
        marker_length=0.045,
        world_frame="world",
        world_pose=Pose.from_arrays(np.array([0.62, -0.20, 0.003]), quat_from_rpy(0.0, 0.0, np.radians(90.0))).rounded(9),
        reference=None,
    )


BOARD_VIEWS = 18  # held in the air for the intrinsics
BOARD_REFERENCE_FRAMES = 4  # then lying still at its world pose
BOARD_FPS = 2.0


def board_poses(board, camera: CameraSpec, rng: np.random.Generator, views: int = BOARD_VIEWS) -> list[Pose]:
    """Board poses in the world: `views` tilted views spread over the image, near and far,
    then the board lying at its world pose for the reference frames."""
    width, height = board.squares[0] * board.square_length, board.squares[1] * board.square_length
    corners = np.array([[0, 0, 0], [width, 0, 0], [width, height, 0], [0, height, 0]], dtype=float)
    world_camera = camera.pose.matrix()
    facing = np.diag([1.0, -1.0, -1.0])  # board x along image x, board y up the image, face to the camera
    poses: list[Pose] = []
    while len(poses) < views:
        distance = rng.uniform(0.45, 0.85)
        u, v = rng.uniform(0.3, 0.7) * camera.width, rng.uniform(0.3, 0.7) * camera.height
        centre = distance * np.array([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0])
        axis = rng.normal(size=2)
        tilt = Pose.from_arrays(np.zeros(3), _axis_angle([axis[0], axis[1], 0.0], np.radians(rng.uniform(10.0, 40.0)))).matrix()[:3, :3]
        spin = Pose.from_arrays(np.zeros(3), _axis_angle([0.0, 0.0, 1.0], np.radians(rng.uniform(-35.0, 35.0)))).matrix()[:3, :3]
        rotation = facing @ tilt @ spin
        camera_board = np.eye(4)
        camera_board[:3, :3] = rotation
        camera_board[:3, 3] = centre - rotation @ np.array([width / 2, height / 2, 0.0])
        points = corners @ camera_board[:3, :3].T + camera_board[:3, 3]
        pixels = points[:, :2] / points[:, 2:] * [camera.fx, camera.fy] + [camera.cx, camera.cy]
        inside = np.all((pixels > 10) & (pixels < [camera.width - 10, camera.height - 10]))
        world = (world_camera @ camera_board)
        above_table = np.all((corners @ world[:3, :3].T + world[:3, 3])[:, 2] > 0.02)
        if inside and above_table:
            poses.append(Pose.from_matrix(world))
    return poses + [board.world_pose] * BOARD_REFERENCE_FRAMES


def _axis_angle(axis, angle: float) -> np.ndarray:
    from demo2prog.ir.geometry import quat_from_axis_angle

    return quat_from_axis_angle(np.asarray(axis, dtype=float), angle)


def render_board(board, seed: int, camera: CameraSpec = OVERHEAD_CAMERA, supersample: int = 4, start_ns: int | None = None) -> list[Frame]:
    """Frames of the ChArUco board moved in front of the fixed camera, then lying at its world pose."""
    import cv2

    from demo2prog.synth.generator import START_NS

    start_ns = START_NS if start_ns is None else start_ns
    rng = np.random.default_rng(seed)
    width, height = board.squares[0] * board.square_length, board.squares[1] * board.square_length
    margin = board.square_length / 2
    per_square = 300
    image = board.opencv_board().generateImage(
        (board.squares[0] * per_square + per_square, board.squares[1] * per_square + per_square), marginSize=per_square // 2
    )
    # Quad and backing plate centred on the board; the board frame's origin is its bottom-left corner.
    centre = Pose((width / 2, height / 2, 0.0))
    backing = Pose((width / 2, height / 2, -0.0017))
    frames = []
    with Renderer(camera, supersample) as renderer:
        quad = renderer.quad(cv2.cvtColor(image, cv2.COLOR_GRAY2RGB), width + 2 * margin, height + 2 * margin)
        plate = renderer.box((width + 2 * margin, height + 2 * margin, 0.003), (0.9, 0.9, 0.9, 1.0))
        for k, pose in enumerate(board_poses(board, camera, rng)):
            renderer.place(quad, pose.compose(centre))
            renderer.place(plate, pose.compose(backing))
            rgb, depth = renderer.render()
            frames.append(Frame(start_ns + round(k / BOARD_FPS * 1e9), rgb, depth))
    return frames
