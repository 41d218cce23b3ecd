"""Two-handed carrying: one object path, and both wrists rigidly attached to it.

A "bimanual_carry" step is planned as phases on both hands' timelines (generator.py), with
the same durations from the moment both hands have closed on the object until it rests
at its place pose. The object follows its own minimum-jerk path through lifted, above
place and place; each wrist is that path composed with the hand's fixed object-to-wrist
transform, so the object pose seen from either hand is the same at every frame, also
while the object turns.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demo2prog.ir.geometry import Pose, quat_multiply, rotate
from demo2prog.synth.motion import HandPath, pose_path

_TOLERANCE = 1e-9  # s: phase boundaries summed on two timelines agree to rounding


@dataclass
class BimanualCarry:
    """An object carried by both hands, from `start_s` to `end_s` (s from the first frame)."""

    object_id: str
    action_index: int  # the step of the scenario
    start_s: float  # both hands hold the object from here ...
    start: Pose  # ... where it lies
    waypoints: list[tuple[float, Pose]]  # (duration s, object pose at its end), the last one the place pose
    wrist_to_object: dict[str, Pose]  # per hand: the object in the wrist frame, fixed while carried
    released_s: float = 0.0  # both hands have let go
    # Filled by `attach`: the frames of the carry and the noise-free object path on them.
    frames: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    orientation: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    @property
    def end_s(self) -> float:
        return self.start_s + sum(duration for duration, _ in self.waypoints)

    @property
    def place(self) -> Pose:
        return self.waypoints[-1][1]

    def wrist(self, side: str, object_pose: Pose) -> Pose:
        """The wrist pose of `side` that holds the object at `object_pose`."""
        return object_pose.compose(self.wrist_to_object[side].inverse())

    def attach(self, paths: dict[str, HandPath]) -> None:
        """Sample the object path on the frames of the carry and put both wrists on it."""
        t = next(iter(paths.values())).t
        inside = (t >= self.start_s - _TOLERANCE) & (t <= self.end_s + _TOLERANCE)
        self.frames = np.flatnonzero(inside)
        self.position, self.orientation = pose_path(self.start, self.waypoints, t[self.frames] - self.start_s)
        for side, wrist_to_object in self.wrist_to_object.items():
            object_to_wrist = wrist_to_object.inverse()
            offset = np.broadcast_to(object_to_wrist.p, self.position.shape)
            paths[side].wrist_position[self.frames] = self.position + rotate(self.orientation, offset)
            paths[side].wrist_orientation[self.frames] = quat_multiply(self.orientation, object_to_wrist.q)
