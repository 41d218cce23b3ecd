"""Segmentation IR: primitive hand actions and the composite actions built from them."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from demo2prog.ir.geometry import Pose


class PrimitiveKind(str, Enum):
    IDLE = "Idle"
    GRASP = "Grasp"
    MOVE = "Move"
    HOLD = "Hold"
    RELEASE = "Release"


@dataclass
class Primitive:
    id: str
    kind: PrimitiveKind
    hand: str
    start_ns: int
    end_ns: int
    grasp_type: str
    performs_on: str | None  # interacted object
    hand_pose: Pose  # palm pose at the end of the primitive


@dataclass
class CompositeAction:
    """A PickAndPlace: from a Grasp to the next Release of the same hand."""

    id: str
    hand: str
    start_ns: int
    end_ns: int
    primitives: list[str]
    grasp_type: str  # the grasp held for most of the action
    pick_object: str
    pick_support: str | None  # what the object stood on when it was picked
    place_object: str | None  # what the object was put on, None if nothing was under it
    acts_on: list[str]  # objects the held object touched while the hand held still
    pick_pose: Pose  # picked object's pose at the grasp, world frame
    place_pose: Pose  # picked object's pose after the release, world frame
    release_hand_pose: Pose


@dataclass
class Segments:
    source: str
    start_ns: int
    velocity_threshold: float
    primitives: list[Primitive] = field(default_factory=list)
    actions: list[CompositeAction] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
