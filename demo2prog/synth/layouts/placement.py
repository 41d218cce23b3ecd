"""Putting things on supports without overlap: footprints, the work area, a sampler.

A footprint is the rectangle an upright box covers on its support (centre, half sizes,
yaw). A `Surface` is a support (the table, a tray, a plate, the inside of a box) with the
footprints already on it; `Surface.place` draws a pose for a new thing that lies inside
the surface and keeps a gap to everything there. A layout that runs out of room raises
`Crowded` and is drawn again from where the random stream is (`retry`), so the result
stays a function of the seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterable, TypeVar

import numpy as np

from demo2prog.ir.geometry import Pose, quat_from_rpy, yaw_of
from demo2prog.synth.scenarios import SceneObject

LAYOUT_STREAM = 7021  # the layout's own random stream beside the demonstration's: default_rng([seed, LAYOUT_STREAM])
GAP = 0.005  # m between the footprints of things on one support
FINGER_ROOM = 0.02  # m a part in a tray keeps free beside the faces a gripper takes it by: a finger (8 mm) and the clearance the fingers open by
FINGER_SIDE_ROOM = 0.01  # m beside a thin part along those faces: the fingers are as deep as a finger is wide (20 mm)
WORK_AREA_MARGIN = 0.04  # m the operator's work area reaches beyond the example layout's bounding box
TRIES = 300  # draws of one thing's pose before its surface counts as full
LAYOUT_TRIES = 200  # draws of a whole layout before giving up

T = TypeVar("T")


class Crowded(Exception):
    """A thing found no room on its surface: draw the layout again."""


def layout_rng(seed: int) -> np.random.Generator:
    return np.random.default_rng([seed, LAYOUT_STREAM])


def upright(x: float, y: float, z: float, yaw: float = 0.0) -> Pose:
    """A pose standing upright on a horizontal support, turned by `yaw` (rad)."""
    return Pose.from_arrays(np.array([x, y, z]), quat_from_rpy(0.0, 0.0, yaw))


@dataclass(frozen=True)
class Footprint:
    x: float
    y: float
    half_x: float
    half_y: float
    yaw: float = 0.0  # rad

    @staticmethod
    def of(pose: Pose, size: tuple[float, ...]) -> "Footprint":
        return Footprint(float(pose.p[0]), float(pose.p[1]), size[0] / 2, size[1] / 2, yaw_of(pose.q))

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.x, self.y])

    def axes(self) -> np.ndarray:
        """The footprint's own x and y axes, as rows."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, s], [-s, c]])

    def point(self, u: float, v: float) -> np.ndarray:
        """World (x, y) of the point (u, v) in the footprint's frame."""
        return self.centre + np.array([u, v]) @ self.axes()

    def local(self, xy: np.ndarray) -> np.ndarray:
        """(u, v) of world points (..., 2) in the footprint's frame."""
        return (np.asarray(xy, dtype=float) - self.centre) @ self.axes().T

    def corners(self) -> np.ndarray:
        signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)
        return self.centre + (signs * [self.half_x, self.half_y]) @ self.axes()

    def grown(self, margin: float) -> "Footprint":
        return Footprint(self.x, self.y, self.half_x + margin, self.half_y + margin, self.yaw)

    def overlaps(self, other: "Footprint", gap: float = 0.0) -> bool:
        """The two rectangles come closer than `gap` (separating axes of the grown one)."""
        grown = self.grown(gap)
        for axes in (grown.axes(), other.axes()):
            for axis in axes:
                a, b = grown.corners() @ axis, other.corners() @ axis
                if a.max() <= b.min() or b.max() <= a.min():
                    return False
        return True

    def contains(self, other: "Footprint", margin: float = 0.0) -> bool:
        """`other` lies inside this rectangle, `margin` in from its edges."""
        u, v = self.local(other.corners()).T
        return bool(np.all(np.abs(u) <= self.half_x - margin + 1e-9) and np.all(np.abs(v) <= self.half_y - margin + 1e-9))

    def pose(self, z: float) -> Pose:
        return upright(self.x, self.y, z, self.yaw)


@dataclass(frozen=True)
class Keepout:
    """Room on a surface that things at least `above` m tall may not take (a hand lying or
    hovering there); 0: nothing may."""

    footprint: Footprint
    above: float = 0.0


@dataclass
class Surface:
    """A support and what already stands on it."""

    area: Footprint
    inset: float = 0.0  # m: things stay this far inside its edges (a tray's rim, a box's walls)
    gap: float = GAP
    taken: list[Keepout] = field(default_factory=list)
    rooms: list[Footprint] = field(default_factory=list)  # room around parts for the fingers that take them: nothing else stands there

    @property
    def yaw(self) -> float:
        return self.area.yaw

    def place(
        self, rng: np.random.Generator, size: tuple[float, ...], yaw_deg: tuple[float, float] = (0.0, 0.0), height: float | None = None,
        room: tuple[float, float] = (0.0, 0.0), room_inside: bool = False,
    ) -> Footprint:  # fmt: skip
        """A free footprint for a thing of `size` (x, y[, z]) turned by `yaw_deg` (a range, degrees,
        from the surface's own yaw), which stays there; `height` (default size z): how tall
        it stands, against keep-outs above the surface. `room` (m, along the thing's own x
        and y, each side): free space around it that nothing else may take, as a parts
        tray leaves room for the fingers that take a part (the room may overlap rooms);
        `room_inside`: the room too lies on the surface (walls stand at its edges)."""
        height = size[2] if height is None and len(size) > 2 else (height or 0.0)
        for _ in range(TRIES):
            u = rng.uniform(-self.area.half_x, self.area.half_x)
            v = rng.uniform(-self.area.half_y, self.area.half_y)
            yaw = self.yaw + np.radians(rng.uniform(*yaw_deg))
            centre = self.area.point(u, v)
            candidate = Footprint(float(centre[0]), float(centre[1]), size[0] / 2, size[1] / 2, float(yaw))
            around = Footprint(candidate.x, candidate.y, candidate.half_x + room[0], candidate.half_y + room[1], candidate.yaw)
            inside = not room_inside or self.area.contains(around, self.inset)
            if inside and self.fits(candidate, height) and not any(around.overlaps(k.footprint) for k in self.taken):
                self.taken.append(Keepout(candidate))
                if room != (0.0, 0.0):
                    self.rooms.append(around)
                return candidate
        raise Crowded(f"no room for a {size[0]:.3f} x {size[1]:.3f} m footprint")

    def place_near(
        self, rng: np.random.Generator, size: tuple[float, ...], centre: np.ndarray, shift: float | tuple[float, float], yaw_deg: tuple[float, float],
        height: float | None = None,
    ) -> Footprint:  # fmt: skip
        """A free footprint as `place` draws it, its centre within `shift` m of `centre`
        (x and y, world frame; one shift for both or one each) and its yaw `yaw_deg` from the surface's."""
        height = size[2] if height is None and len(size) > 2 else (height or 0.0)
        most = np.broadcast_to(np.asarray(shift, dtype=float), (2,))
        for _ in range(TRIES):
            x, y = np.asarray(centre, dtype=float)[:2] + rng.uniform(-most, most)
            candidate = Footprint(float(x), float(y), size[0] / 2, size[1] / 2, float(self.yaw + np.radians(rng.uniform(*yaw_deg))))
            if self.fits(candidate, height):
                self.taken.append(Keepout(candidate))
                return candidate
        raise Crowded(f"no room for a {size[0]:.3f} x {size[1]:.3f} m footprint near ({centre[0]:.3f}, {centre[1]:.3f})")

    def fits(self, candidate: Footprint, height: float = 0.0) -> bool:
        if not self.area.contains(candidate, self.inset):
            return False
        if any(candidate.overlaps(room) for room in self.rooms):
            return False
        return not any(height >= k.above and candidate.overlaps(k.footprint, self.gap) for k in self.taken)

    def reserve(self, footprint: Footprint, above: float = 0.0) -> None:
        self.taken.append(Keepout(footprint, above))


def work_area(poses: Iterable[tuple[Pose, tuple[float, ...]]], margin: float = WORK_AREA_MARGIN) -> Footprint:
    """The axis-aligned bounding box of the footprints of (pose, size), grown by `margin`."""
    corners = np.concatenate([Footprint.of(pose, size).corners() for pose, size in poses])
    low, high = corners.min(axis=0) - margin, corners.max(axis=0) + margin
    centre, half = (low + high) / 2, (high - low) / 2
    return Footprint(float(centre[0]), float(centre[1]), float(half[0]), float(half[1]))


def retry(rng: np.random.Generator, draw: Callable[[np.random.Generator], T], what: str) -> T:
    """`draw(rng)` until it finds room for everything."""
    for _ in range(LAYOUT_TRIES):
        try:
            return draw(rng)
        except Crowded:
            continue
    raise RuntimeError(f"{what}: no layout without overlaps in {LAYOUT_TRIES} draws")


def interleave(rng: np.random.Generator, queues: list[list[T]]) -> list[T]:
    """One order of all the items that keeps each queue's own order, each such order as likely."""
    queues = [list(q) for q in queues if q]
    out: list[T] = []
    while queues:
        remaining = np.array([len(q) for q in queues], dtype=float)
        k = int(rng.choice(len(queues), p=remaining / remaining.sum()))
        out.append(queues[k].pop(0))
        queues = [q for q in queues if q]
    return out


def example_work_area(objects: list[SceneObject], places: Iterable[tuple[str, Pose | None]]) -> Footprint:
    """The operator's work area: where the example's objects lie and are put, grown by the margin."""
    sizes = {o.id: o.size for o in objects}
    return work_area([(o.pose, o.size) for o in objects] + [(pose, sizes[object_id]) for object_id, pose in places if pose is not None])
