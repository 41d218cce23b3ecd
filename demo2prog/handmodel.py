"""A kinematic model of the human hand that produces the 21 MediaPipe landmarks.

The model is shared by the demonstration generator (which poses it) and by perception
(which reads joint angles back from landmarks). Geometry is in units of the palm
length L (wrist to middle-finger MCP); the palm frame has its origin at the wrist,
+y towards the middle-finger MCP, +z out of the palm (the side fingers curl to) and, for
a right hand, +x towards the thumb. A left hand is the mirror image (x -> -x).

A grasp type is a set of joint angles: per finger (MCP flexion, PIP, DIP, abduction)
and for the thumb (abduction in the palm plane, opposition out of it, MCP and IP
flexion), kept in data/grasp_shapes.yaml. The values follow the shapes of the Feix
taxonomy grasps used in the kb-PbD paper (IndexFingerExtension, SmallDiameter, Tripod,
TipPinch), AdductedThumb, and the open hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

NO_GRASP = "NoGrasp"
SHAPES_FILE = Path(__file__).resolve().parent / "data" / "grasp_shapes.yaml"

# MediaPipe landmark indices.
WRIST = 0
THUMB = (1, 2, 3, 4)
FINGERS = {"index": (5, 6, 7, 8), "middle": (9, 10, 11, 12), "ring": (13, 14, 15, 16), "pinky": (17, 18, 19, 20)}
THUMB_TIP, INDEX_TIP, MIDDLE_TIP = 4, 8, 12
MIDDLE_MCP, INDEX_MCP, PINKY_MCP = 9, 5, 17

FINGER_BASES = np.array([[0.24, 0.95, 0.0], [0.0, 1.0, 0.0], [-0.21, 0.93, 0.0], [-0.40, 0.82, 0.0]])
FINGER_BONES = np.array([[0.43, 0.25, 0.21], [0.47, 0.29, 0.22], [0.44, 0.27, 0.21], [0.34, 0.20, 0.18]])
THUMB_BASE = np.array([0.22, 0.20, 0.03])
THUMB_BONES = np.array([0.40, 0.32, 0.26])
# The thumb curls towards the space in front of the palm where grasped parts are.
THUMB_CURL_TOWARDS = np.array([0.0, 0.62, 0.45])


@dataclass(frozen=True)
class GraspShape:
    """Joint angles in degrees: fingers index..pinky as (mcp, pip, dip, abduction)."""

    name: str
    fingers: tuple[tuple[float, float, float, float], ...]
    thumb: tuple[float, float, float, float]  # abduction, opposition, mcp, ip
    contacts: tuple[int, ...]  # landmarks around the held part; their centroid is the grasp point
    prehensile: bool = True  # False for shapes that hold nothing (open hand, pointing)

    def angles(self) -> np.ndarray:
        """(20,) radians: 16 finger angles then 4 thumb angles."""
        return np.radians(np.concatenate([np.ravel(self.fingers), self.thumb]))


def load_grasp_shapes(path: Path = SHAPES_FILE) -> dict[str, GraspShape]:
    """The grasp types of the model, from the data file (NoGrasp first)."""
    raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    shapes = {
        name: GraspShape(
            name,
            tuple(tuple(f) for f in entry["fingers"]),
            tuple(entry["thumb"]),
            tuple(entry["contacts"]),
            bool(entry.get("prehensile", True)),
        )
        for name, entry in raw.items()
    }
    if next(iter(shapes)) != NO_GRASP:
        raise ValueError(f"{path}: the first grasp type must be {NO_GRASP}")
    return shapes


GRASP_SHAPES: dict[str, GraspShape] = load_grasp_shapes()
GRASP_NAMES: list[str] = list(GRASP_SHAPES)  # index 0 is NoGrasp


def landmarks_local(angles: np.ndarray, side: str = "right") -> np.ndarray:
    """Landmarks (N, 21, 3) in the palm frame, units of palm length, from angles (N, 20) rad."""
    angles = np.atleast_2d(angles)
    n = angles.shape[0]
    points = np.zeros((n, 21, 3))
    finger_angles = angles[:, :16].reshape(n, 4, 4)
    for f, (mcp, *_rest) in enumerate(FINGERS.values()):
        flex = np.cumsum(finger_angles[:, f, :3], axis=1)  # (N, 3) cumulative flexion
        abduction = finger_angles[:, f, 3]
        # Bone directions: flexion curls the finger from +y towards +z; abduction turns
        # the finger's plane about z, positive towards the thumb (+x).
        reach, lift = np.cos(flex), np.sin(flex)  # (N, 3) each
        spread = abduction[:, None]
        directions = np.stack([np.sin(spread) * reach, np.cos(spread) * reach, lift], axis=-1)
        offsets = np.cumsum(directions * FINGER_BONES[f][None, :, None], axis=1)
        points[:, mcp] = FINGER_BASES[f]
        points[:, mcp + 1 : mcp + 4] = FINGER_BASES[f] + offsets
    points[:, THUMB] = _thumb(angles[:, 16:])
    if side == "left":
        points[..., 0] *= -1.0
    return points


def _thumb(thumb_angles: np.ndarray) -> np.ndarray:
    """Thumb CMC, MCP, IP, tip (N, 4, 3)."""
    abduction, opposition, mcp, ip = thumb_angles.T
    base_dir = np.stack(
        [np.sin(abduction) * np.cos(opposition), np.cos(abduction) * np.cos(opposition), np.sin(opposition)], axis=-1
    )
    towards = THUMB_CURL_TOWARDS - THUMB_BASE
    curl = towards - (base_dir @ towards)[:, None] * base_dir
    curl /= np.linalg.norm(curl, axis=1, keepdims=True)
    cumulative = np.stack([np.zeros_like(mcp), mcp, mcp + ip], axis=1)  # (N, 3)
    directions = np.cos(cumulative)[..., None] * base_dir[:, None] + np.sin(cumulative)[..., None] * curl[:, None]
    offsets = np.cumsum(directions * THUMB_BONES[None, :, None], axis=1)
    n = len(abduction)
    out = np.empty((n, 4, 3))
    out[:, 0] = THUMB_BASE
    out[:, 1:] = THUMB_BASE + offsets
    return out


def grasp_point_local(shape: GraspShape, side: str = "right") -> np.ndarray:
    """Where a part held with `shape` sits, in the palm frame, units of palm length (3,)."""
    points = landmarks_local(shape.angles()[None], side)[0]
    return points[list(shape.contacts)].mean(axis=0)


# ----------------------------------------------------------------- reading angles back


def palm_frames(landmarks: np.ndarray, side: str) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of the palm frame (columns x, y, z) from landmarks (N, 21, 3)."""
    wrist = landmarks[:, WRIST]
    y = landmarks[:, MIDDLE_MCP] - wrist
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    across = landmarks[:, INDEX_MCP] - landmarks[:, PINKY_MCP]  # points towards the thumb side
    if side == "left":
        across = -across
    z = np.cross(across, y)  # for a right hand: out of the palm
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def palm_length(landmarks: np.ndarray) -> np.ndarray:
    return np.linalg.norm(landmarks[:, MIDDLE_MCP] - landmarks[:, WRIST], axis=-1)


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.einsum("...i,...i->...", a, b) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1) + 1e-12)
    return np.arccos(np.clip(cos, -1.0, 1.0))


CHAINS = [(WRIST, *THUMB)] + [(WRIST, *chain) for chain in FINGERS.values()]
PAIRS = [(THUMB_TIP, INDEX_TIP), (THUMB_TIP, MIDDLE_TIP), (INDEX_TIP, MIDDLE_TIP), (WRIST, INDEX_TIP), (WRIST, MIDDLE_TIP), (WRIST, 16), (WRIST, 20), (THUMB_TIP, 6)]


def shape_features(landmarks: np.ndarray) -> np.ndarray:
    """Rotation-, scale- and mirror-invariant hand-shape features (N, F).

    Bend angles along each finger chain (radians) and fingertip distances in palm
    lengths. The same numbers come out for a left and a right hand of any size.
    """
    bones = [landmarks[:, chain[1:]] - landmarks[:, chain[:-1]] for chain in CHAINS]
    bends = [_angle_between(b[:, 1:], b[:, :-1]) for b in bones]  # each (N, 3)
    scale = palm_length(landmarks)[:, None]
    distances = np.stack([np.linalg.norm(landmarks[:, a] - landmarks[:, b], axis=-1) for a, b in PAIRS], axis=1) / scale
    return np.concatenate(bends + [distances], axis=1)
