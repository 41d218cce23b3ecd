"""Free space around a grasp, from the boxes of the other objects (cell sizes at their
recorded or production poses): how wide the fingers may open, how high a stand-off must
be to clear a container's rim, and how high a transfer must go to pass over what stands
between two stand-offs.

The fingers are those of a parallel gripper as docs/validation.md models them: two
plates FINGER_THICKNESS thick and FINGER_DEPTH deep whose tips reach the TCP, closing
along the TCP x axis; the TCP z axis points into the part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2prog.ir.geometry import Pose

FINGER_THICKNESS = 0.008  # m, along the closing axis
FINGER_DEPTH = 0.020  # m, along the TCP y axis
FINGER_LENGTH = 0.040  # m, from the tips (at the TCP) towards the flange
MIN_CLEARANCE = 0.002  # m an open finger must keep from the part on each side
NEIGHBOUR_MARGIN = 0.002  # m an open finger keeps from a neighbouring object
CONTAINER_WALL = 0.005  # m of a container's box taken by its wall
RIM_MARGIN = 0.025  # m the part and the fingers stay above a rim on a stand-off (a joint move from there dips)
TRANSFER_MARGIN = 0.03  # m above what a transfer passes over (joint paths are not straight)
TRANSFER_STEP = 0.01  # m between the points of a transfer that are checked


@dataclass(frozen=True)
class Box:
    """An object's bounding box where it is."""

    id: str
    pose: Pose
    size: tuple[float, float, float]

    def corners(self) -> np.ndarray:
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        local = signs * np.asarray(self.size) / 2
        m = self.pose.matrix()
        return local @ m[:3, :3].T + m[:3, 3]

    def top(self) -> float:
        return float(self.corners()[:, 2].max())

    def bottom(self) -> float:
        return float(self.corners()[:, 2].min())

    def holds(self, point: np.ndarray) -> bool:
        """Whether the world point is over or under the box (inside its x-y bounds)."""
        low, high = self.footprint()
        return bool(np.all(low < point[:2]) and np.all(point[:2] < high))

    def footprint(self) -> tuple[np.ndarray, np.ndarray]:
        """World x-y bounds (low, high) of the box."""
        xy = self.corners()[:, :2]
        return xy.min(axis=0), xy.max(axis=0)


@dataclass(frozen=True)
class Opening:
    """How far the fingers may open at a grasp: the half-widths (m from the TCP) the part
    and the neighbours allow; `low > high` when no opening fits."""

    low: float
    high: float
    blocking: str | None  # the object that limits `high`


def opening_limits(tcp: Pose, part_width: float, boxes: list[Box], sweep: float) -> Opening:
    """The half-opening range at the grasp `tcp` (world) for fingers that also sweep `sweep`
    m back along the TCP z axis (the stand-off). Objects beside the finger column bound it
    from above (an object around the TCP is a container: up to its inner wall); an object
    across the column that does not hold the TCP (a neighbour as long as the part) bounds
    it from below, as the fingers have to pass outside it."""
    rotation = tcp.matrix()[:3, :3]
    low = part_width / 2 + MIN_CLEARANCE
    high, blocking = np.inf, None
    for box in boxes:
        local = (box.corners() - tcp.p) @ rotation
        lo, hi = local.min(axis=0), local.max(axis=0)
        if hi[1] <= -FINGER_DEPTH / 2 or lo[1] >= FINGER_DEPTH / 2:
            continue  # beside the fingers, not in their way
        if lo[2] >= -0.001 or hi[2] <= -(FINGER_LENGTH + sweep):
            continue  # below the finger tips (the support) or above their sweep
        if lo[0] < 0 < hi[0] and lo[1] < 0 < hi[1]:
            side = min(hi[0], -lo[0]) - CONTAINER_WALL  # the part is inside it
        elif lo[0] < 0 < hi[0]:
            low = max(low, max(hi[0], -lo[0]) + NEIGHBOUR_MARGIN)
            continue
        else:
            side = lo[0] if lo[0] > 0 else -hi[0]
        limit = side - FINGER_THICKNESS - NEIGHBOUR_MARGIN
        if limit < high:
            high, blocking = limit, box.id
    return Opening(low, float(high), blocking)


def finger_footprint(tcp: Pose, half_opening: float) -> np.ndarray:
    """World points of the outer corners of the open fingers at the tips (x-y-z)."""
    outer = half_opening + FINGER_THICKNESS
    local = np.array([[x, y, 0.0] for x in (-outer, outer) for y in (-FINGER_DEPTH / 2, FINGER_DEPTH / 2)])
    m = tcp.matrix()
    return local @ m[:3, :3].T + m[:3, 3]


def stand_off(tcp: Pose, part: Box | None, half_opening: float, boxes: list[Box], approach: float) -> float:
    """The stand-off along -TCP z that lifts the finger tips and the part `RIM_MARGIN`
    above every object under them (a container's rim), at least `approach`."""
    down = tcp.matrix()[:3, 2]
    if down[2] > -0.7:  # not a grasp from above: the cell's stand-off as it is
        return approach
    points = finger_footprint(tcp, half_opening)
    if part is not None:
        points = np.vstack([points, part.corners()])
    lowest = float(points[:, 2].min())
    low, high = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
    needed = approach
    for box in boxes:
        b_low, b_high = box.footprint()
        if np.all(b_low < high) and np.all(b_high > low):
            needed = max(needed, (box.top() + RIM_MARGIN - lowest) / -down[2])
    return float(needed)


def transfer_height(start: np.ndarray, goal: np.ndarray, hang: float, reach: float, boxes: list[Box]) -> float | None:
    """The height a transfer of the TCP from `start` to `goal` (world) must rise to, if the
    straight line between them passes less than TRANSFER_MARGIN over an object (within
    `reach` m sideways, the part or the fingers hanging `hang` m below the TCP); None if
    it passes clear. Objects under either end are the stand-offs' concern (stand_off)."""
    steps = max(2, int(np.linalg.norm(goal - start) / TRANSFER_STEP) + 1)
    path = np.linspace(start, goal, steps)
    height = None
    for box in boxes:
        low, high = box.footprint()
        inside = np.all((path[:, :2] > low - reach) & (path[:, :2] < high + reach), axis=1)
        if inside[0] or inside[-1]:
            continue
        clear = box.top() + TRANSFER_MARGIN + hang
        if np.any(inside & (path[:, 2] < clear)):
            height = max(height or 0.0, clear)
    return height
