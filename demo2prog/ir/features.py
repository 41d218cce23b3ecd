"""Perception IR: per-frame hand features in the world frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demo2prog.ir.recording import ObjectTrack

NO_OBJECT = -1


@dataclass
class HandFeatures:
    """Features of the frames of one hand that passed the confidence threshold."""

    side: str
    t_ns: np.ndarray  # (N,) int64
    position: np.ndarray  # (N, 3) smoothed palm centre, world frame
    orientation: np.ndarray  # (N, 4) palm frame, world frame
    speed: np.ndarray  # (N,) m/s of the smoothed palm centre
    grasp_point: np.ndarray  # (N, 3) between thumb and index tips
    grasp: np.ndarray  # (N,) index into Features.grasp_classes
    nearest_object: np.ndarray  # (N,) index into Features.object_ids, NO_OBJECT if none near
    object_distance: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (N,) m to that object's box
    frames_total: int = 0  # frames this hand was reported in
    frames_dropped: int = 0  # of those, under the confidence threshold
    # The normalised skeleton (wrist origin, palm frame, palm length 1, left hands mirrored),
    # (N, 60), for the learned segmenter. Kept in memory: features.json would be MBs.
    skeleton: np.ndarray = field(default_factory=lambda: np.zeros((0, 60)), metadata={"ir": "skip"})
    # Where a part held in the frame's grasp shape sits: the centroid of the shape's contact
    # landmarks (data/grasp_shapes.yaml), (N, 3) world frame, for the objects found by the
    # hand (perception/objects_from_hand.py); the grasp point where not given. In memory only.
    held_point: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), metadata={"ir": "skip"})
    # The grasp classifier's own class probabilities per frame, (N, len(Features.grasp_classes)),
    # rows summing to 1; `grasp` is the best path through them over time
    # (perception/grasp_decoding.py), so a frame's grasp need not be its most probable
    # class. In memory only (features.json would grow by N x C numbers); empty if not given.
    grasp_probabilities: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.float32), metadata={"ir": "skip"})

    def __post_init__(self) -> None:
        self.t_ns = np.asarray(self.t_ns, dtype=np.int64).reshape(-1)
        n = len(self.t_ns)
        self.position = np.asarray(self.position, dtype=np.float64).reshape(n, 3)
        self.orientation = np.asarray(self.orientation, dtype=np.float64).reshape(n, 4)
        self.speed = np.asarray(self.speed, dtype=np.float64).reshape(n)
        self.grasp_point = np.asarray(self.grasp_point, dtype=np.float64).reshape(n, 3)
        self.grasp = np.asarray(self.grasp, dtype=np.int64).reshape(n)
        self.nearest_object = np.asarray(self.nearest_object, dtype=np.int64).reshape(n)
        if len(self.object_distance) != n:
            self.object_distance = np.full(n, np.inf)
        if len(self.skeleton) != n:
            self.skeleton = np.zeros((n, 60), dtype=np.float32)
        if len(self.held_point) != n:
            self.held_point = self.grasp_point.copy()
        self.grasp_probabilities = np.asarray(self.grasp_probabilities, dtype=np.float32)
        if len(self.grasp_probabilities) != n:
            self.grasp_probabilities = np.zeros((0, 0), dtype=np.float32)

    def top_probability(self) -> np.ndarray:
        """(N,) the probability of each frame's most probable grasp class (empty if not given)."""
        return self.grasp_probabilities.max(axis=1) if self.grasp_probabilities.size else np.zeros(0, dtype=np.float32)

    def grasp_probability(self) -> np.ndarray:
        """(N,) the probability the classifier gave each frame's grasp (empty if not given)."""
        if not self.grasp_probabilities.size:
            return np.zeros(0, dtype=np.float32)
        return self.grasp_probabilities[np.arange(len(self.grasp)), self.grasp]


@dataclass
class TcpTrack:
    """A robot led by hand (kinesthetic teaching): its joints and TCP over time."""

    robot: str
    t_ns: np.ndarray  # (N,) int64
    joints: np.ndarray  # (N, J) rad
    position: np.ndarray  # (N, 3) TCP, world frame
    orientation: np.ndarray  # (N, 4)
    speed: np.ndarray  # (N,) m/s of the TCP, smoothed
    closed: np.ndarray  # (N,) bool: gripper closed

    def __post_init__(self) -> None:
        self.t_ns = np.asarray(self.t_ns, dtype=np.int64).reshape(-1)
        n = len(self.t_ns)
        self.joints = np.asarray(self.joints, dtype=np.float64).reshape(n, -1)
        self.position = np.asarray(self.position, dtype=np.float64).reshape(n, 3)
        self.orientation = np.asarray(self.orientation, dtype=np.float64).reshape(n, 4)
        self.speed = np.asarray(self.speed, dtype=np.float64).reshape(n)
        self.closed = np.asarray(self.closed, dtype=bool).reshape(n)


@dataclass
class Features:
    source: str
    start_ns: int
    end_ns: int
    grasp_classes: list[str]  # index 0 is NoGrasp
    prehensile: list[bool]  # per grasp class: does the hand hold something in this shape
    object_ids: list[str]
    hands: list[HandFeatures] = field(default_factory=list)
    objects: list[ObjectTrack] = field(default_factory=list)
    classifier: str = ""  # which grasp classifier produced `grasp`
    tcp: TcpTrack | None = None  # kinesthetic teaching: the robot's own motion
    warnings: list[str] = field(default_factory=list, metadata={"ir": "skip"})  # e.g. a hand whose side label its landmarks contradict

    def holding(self, hand: HandFeatures):
        """(N,) bool: frames in which the hand's shape is a grasp."""
        import numpy as np

        return np.asarray(self.prehensile, dtype=bool)[hand.grasp]

    def hand(self, side: str) -> HandFeatures | None:
        return next((h for h in self.hands if h.side == side), None)

    def object(self, object_id: str) -> ObjectTrack | None:
        return next((o for o in self.objects if o.id == object_id), None)
