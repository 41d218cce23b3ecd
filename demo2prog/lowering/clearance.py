"""Free space around a grasp, asked of the cell's collision model (collision/world.py):
how wide the fingers may open to take or let go of a part among its neighbours, and how
high a stand-off must be to clear a container's rim.

The fingers are the gripper's own (collision.tools: the cell's `fingers` or the
defaults), at the opening the program will command — a gripper driven by digital I/O
opens fully whatever the width. The checks are those the validator makes, within the
compile's clearance (collision.world.COMPILED): opening at the stand-off touches
nothing, the fingers going down onto the part touch only the part; the fingers closed
on the part come down onto the place touching only it and the destination, opening
there touches nothing (the part let go of included), and backing off touches only the
destination.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2prog.collision.tools import opening_steps
from demo2prog.ir.geometry import Pose
from demo2prog.paths import step_count

MIN_CLEARANCE = 0.002  # m an open finger keeps from the part on each side
NEIGHBOUR_MARGIN = 0.002  # m an open finger keeps from anything else, where some opening can
MODEL_SLACK = 0.0001  # m lowering keeps beyond the compile's clearance: parts a program put down settle a little
WANTED_CLEARANCE = 0.02  # m the fingers open beyond the part's width when there is room
OPENING_STEP = 0.001  # m between the openings tried
SWEEP_STEP = 0.005  # m between the TCP poses checked along an approach (the validator's linear step)
RIM_MARGIN = 0.025  # m the part and the fingers stay above a rim on a stand-off (a joint move from there dips)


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
class Grip:
    """One grasp or release to find an opening for: the TCP there (world), the stand-off
    the fingers come from or go to, and what they may touch on the way."""

    device: str
    tcp: Pose
    stand_off: float  # m back along the TCP z axis
    part: str
    part_width: float  # m across the fingers
    releasing: bool  # letting go (at the place) rather than taking
    destination: str | None = None  # what the part is put on (the fingers may touch it backing off)
    recorded: bool = True  # False: a pass moved the task (mirror-tasks): the recorded neighbours are not there


@dataclass(frozen=True)
class NoOpening:
    """Why no opening fits: the first opening tried and what it hits there; or that the
    fingers holding the part already hit something on the way to the place (`holding`)."""

    needed: float  # m, the part's width and the clearance on either side
    largest: float  # m, the opening tried
    contact: str  # what the fingers hit
    holding: bool = False

    def describe(self) -> str:
        if self.holding:
            return f"the fingers holding it come down onto the place through something: {self.contact}"
        return f"no opening of the fingers clears the neighbours (the part needs {self.needed * 1000:.1f} mm: its width across the fingers and {MIN_CLEARANCE * 1000:g} mm on either side); at {self.largest * 1000:.1f} mm {self.contact}"


def openings(least: float, wanted: float, most: float, commands_width: bool) -> list[float]:
    """The openings to try, best first: the wanted one, narrower down to the least, then
    wider up to the most. An I/O gripper can only open fully."""
    if not commands_width:
        return [most]
    wanted = min(max(wanted, least), most)
    narrower = np.arange(wanted, least - 1e-9, -OPENING_STEP)
    wider = np.arange(wanted + OPENING_STEP, most + 1e-9, OPENING_STEP)
    return [round(float(o), 4) for o in [*narrower, *wider]]


def finger_opening(world, grip: Grip, max_width: float, commands_width: bool, margin: float, thickness: float) -> float | NoOpening:
    """The opening (m) for a grasp or release that the collision world lets the fingers
    open to and move through, keeping NEIGHBOUR_MARGIN from everything when some opening
    can, else within `margin` (the tool's clearance of a compiled motion); or why none fits."""
    least = grip.part_width + 2 * MIN_CLEARANCE
    if grip.releasing:  # first the fingers closed on the part, coming down onto the place
        holding = _sweep(world, grip, grip.part_width, {grip.part, grip.destination} - {None}, margin + MODEL_SLACK)
        if holding is not None:
            return NoOpening(least, grip.part_width, str(holding), holding=True)
    candidates = [o for o in openings(least, grip.part_width + WANTED_CLEARANCE, max_width, commands_width) if o >= least - 1e-9]
    first_contact = None
    for keep in (max(NEIGHBOUR_MARGIN, margin), margin + MODEL_SLACK):
        for opening in candidates:
            contact = _grip_contact(world, grip, opening, keep, thickness)
            if contact is None:
                return opening
            if keep < NEIGHBOUR_MARGIN:
                first_contact = first_contact or (opening, contact)
    largest, contact = first_contact if first_contact else (max_width, "the gripper opens too little")
    return NoOpening(least, largest, str(contact))


def _grip_contact(world, grip: Grip, opening: float, margin: float, thickness: float):
    """The first contact of the fingers at `opening` along the grasp's way, or None."""
    above = grip.tcp.compose(Pose((0.0, 0.0, -grip.stand_off)))
    if grip.releasing:
        hit = _opening(world, grip, grip.tcp, opening, margin, thickness)  # opening at the place
        if hit is not None:
            return hit
        return _sweep(world, grip, opening, {grip.destination} - {None}, margin)
    hit = _opening(world, grip, above, opening, margin, thickness)  # opening at the stand-off
    if hit is not None:
        return hit
    return _sweep(world, grip, opening, {grip.part}, margin)


def _opening(world, grip: Grip, tcp: Pose, opening: float, margin: float, thickness: float):
    """The fingers opening out from the part's width to `opening` with the TCP at `tcp`,
    in the steps the validator checks them (collision.tools.opening_steps)."""
    for width in opening_steps(grip.part_width, opening, thickness):
        hit = world.probe(grip.device, tcp, width, set(), margin)
        if hit is not None:
            return hit
    return None


def _sweep(world, grip: Grip, opening: float, allowed: set[str], margin: float):
    """The TCP from the grasp back to the stand-off along its z axis."""
    steps = step_count(grip.stand_off, SWEEP_STEP)
    for k in range(steps + 1):
        pose = grip.tcp.compose(Pose((0.0, 0.0, -grip.stand_off * k / steps)))
        hit = world.probe(grip.device, pose, opening, allowed, margin)
        if hit is not None:
            return hit
    return None


def finger_footprint(tcp: Pose, half_opening: float, thickness: float, depth: float) -> np.ndarray:
    """World points of the outer corners of the open fingers at the tips (x-y-z)."""
    outer = half_opening + thickness
    local = np.array([[x, y, 0.0] for x in (-outer, outer) for y in (-depth / 2, depth / 2)])
    m = tcp.matrix()
    return local @ m[:3, :3].T + m[:3, 3]


def stand_off(tcp: Pose, part: Box | None, footprint: np.ndarray, boxes: list[Box], approach: float) -> float:
    """The stand-off along -TCP z that lifts the finger tips (`footprint`) and the part
    `RIM_MARGIN` above every object under them (a container's rim), at least `approach`."""
    down = tcp.matrix()[:3, 2]
    if down[2] > -0.7:  # not a grasp from above: the cell's stand-off as it is
        return approach
    points = footprint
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
