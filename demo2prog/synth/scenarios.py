"""Scenarios the generator can demonstrate: a layout of objects and a script of steps.

Positions are in metres in the world frame of the example cells (the UR5e base of the
control-cabinet cell is the world origin, z up, the table top at z = 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demo2prog.ir.geometry import Pose, quat_from_rpy


@dataclass
class SceneMarker:
    """An ArUco marker label stuck on an object (rendered scenarios only)."""

    id: int
    size: float  # m, edge of the black square
    pose: Pose  # marker centre in the object frame, z out of the face


@dataclass
class SceneObject:
    id: str
    owl_class: str
    pose: Pose  # initial pose, frame at the centre of the bounding box
    size: tuple[float, float, float]
    grasp_shape: str = "NoGrasp"  # how the operator holds it (movable objects only)
    grasp_style: str = "top"  # "top": palm down; "side": thumb up around a vertical handle
    grasp_point: tuple[float, float, float] = (0.0, 0.0, 0.0)  # in the object frame
    tip: tuple[float, float, float] | None = None  # working point of a hand tool, object frame
    contact: tuple[float, float, float] | None = None  # where a finger pushes a switch or button, object frame
    marker: SceneMarker | None = None

    @property
    def movable(self) -> bool:
        return self.grasp_shape != "NoGrasp"


@dataclass
class Step:
    """One action of the script.

    kind "pick_place": pick `obj`, optionally use it on `tool_target`, put it down at
    `place`; "slide": grasp `obj` and move it along its support to `place` without lifting
    it; "flip" / "push": move a finger onto the object's contact point and flip the lever
    along `stroke` / press it by `stroke`; "turn": grasp the crank knob and circle the
    object's z axis by `turn_deg`.
    """

    obj: str
    place: Pose | None  # final pose of the object, world frame (pick_place, slide)
    label: str  # ground-truth action class
    tool_target: str | None = None  # for tools: the object worked on (a screw)
    rest_after: bool = False  # return the hand to its rest pose afterwards
    grasp_shape: str | None = None  # how the operator holds the object this time (default: the object's)
    scrub: tuple[float, float, float] | None = None  # scrub over the place object first (direction x amplitude, m)
    kind: str = "pick_place"
    stroke: tuple[float, float, float] = (0.0, 0.0, 0.0)  # finger travel of flip / push, world frame (m)
    turn_deg: float = 0.0


@dataclass
class Scenario:
    name: str
    task: str
    objects: list[SceneObject]
    steps: list[Step]
    right_rest: Pose
    left_rest: Pose
    notes: list[str] = field(default_factory=list)
    marker_dictionary: str = "DICT_4X4_50"

    def object(self, object_id: str) -> SceneObject:
        return next(o for o in self.objects if o.id == object_id)


def _pose(x: float, y: float, z: float, yaw_deg: float = 0.0) -> Pose:
    return Pose.from_arrays(np.array([x, y, z]), quat_from_rpy(0.0, 0.0, np.radians(yaw_deg)))


# Control-cabinet geometry (metres).
PLATE_TOP = 0.01
RAIL_HEIGHT = 0.0075
RAIL_TOP = PLATE_TOP + RAIL_HEIGHT
BLOCK = (0.045, 0.0062, 0.040)  # across the rail, along the rail, height
GROUND_BLOCK = (0.045, 0.0082, 0.040)
BLOCK_PITCH = 0.0085
SCREW = (0.008, 0.008, 0.004)
SCREWDRIVER = (0.026, 0.026, 0.20)
HOLDER_TOP = 0.09
TRAY_TOP = 0.02
DUCT = (0.04, 0.40, 0.04)
COVER = (0.045, 0.18, 0.006)


def control_cabinet() -> Scenario:
    """The kb-PbD use case: terminal blocks onto DIN rails, screws, accessories; 15 actions."""
    rails = {"rail1": 0.50, "rail2": 0.62}
    objects = [
        SceneObject("plate1", "MountingPlate", _pose(0.56, 0.0, PLATE_TOP / 2), (0.30, 0.50, PLATE_TOP)),
        SceneObject("duct1", "WireDuct", _pose(0.74, 0.0, PLATE_TOP + DUCT[2] / 2), DUCT),
        SceneObject("tray_blocks", "Tray", _pose(0.30, -0.30, TRAY_TOP / 2), (0.14, 0.16, TRAY_TOP)),
        SceneObject("tray_parts", "Tray", _pose(0.32, 0.30, TRAY_TOP / 2), (0.16, 0.22, TRAY_TOP)),
        SceneObject("holder1", "ToolHolder", _pose(0.18, 0.14, HOLDER_TOP / 2), (0.05, 0.05, HOLDER_TOP)),
    ]
    for rail, x in rails.items():
        objects.append(SceneObject(rail, "DinRail", _pose(x, 0.0, PLATE_TOP + RAIL_HEIGHT / 2), (0.035, 0.40, RAIL_HEIGHT)))
    screws = {"s1": ("rail1", -0.18), "s2": ("rail1", 0.18), "s3": ("rail2", -0.18), "s4": ("rail2", 0.18)}
    for screw, (rail, y) in screws.items():
        objects.append(SceneObject(screw, "Screw", _pose(rails[rail], y, RAIL_TOP + SCREW[2] / 2), SCREW))

    block_ids = [f"tb{i}" for i in range(1, 9)]
    for i, block in enumerate(block_ids):
        ground = block in ("tb6", "tb8")
        size = GROUND_BLOCK if ground else BLOCK
        x, y = 0.27 + 0.06 * (i // 4), -0.36 + 0.04 * (i % 4)
        objects.append(
            SceneObject(
                block,
                "GroundTerminalBlock" if ground else "FeedThroughTerminalBlock",
                _pose(x, y, TRAY_TOP + size[2] / 2),
                size,
                grasp_shape="Tripod",
                grasp_point=(0.0, 0.0, size[2] / 2 - 0.008),
            )
        )
    objects += [
        SceneObject(
            "sd1",
            "Screwdriver",
            _pose(0.18, 0.14, HOLDER_TOP - 0.03 + SCREWDRIVER[2] / 2),
            SCREWDRIVER,
            grasp_shape="SmallDiameter",
            grasp_style="side",
            grasp_point=(0.0, 0.0, 0.06),
            tip=(0.0, 0.0, -SCREWDRIVER[2] / 2),
        ),
        SceneObject(
            "eb1", "EndBracket", _pose(0.28, 0.24, TRAY_TOP + 0.0175), (0.045, 0.009, 0.035),
            grasp_shape="TipPinch", grasp_point=(0.0, 0.0, 0.012),
        ),
        SceneObject(
            "mk1", "MarkerStrip", _pose(0.28, 0.34, TRAY_TOP + 0.002, 90.0), (0.006, 0.05, 0.004),
            grasp_shape="TipPinch", grasp_point=(0.0, 0.0, 0.0),
        ),
        SceneObject(
            "cv1", "DuctCover", _pose(0.36, 0.30, TRAY_TOP + COVER[2] / 2), COVER,
            grasp_shape="IndexFingerExtension", grasp_point=(0.0, 0.0, 0.01),
        ),
    ]

    def on_rail(rail: str, slot: int, size: tuple[float, float, float]) -> Pose:
        return _pose(rails[rail], -0.10 + BLOCK_PITCH * slot, RAIL_TOP + size[2] / 2)

    def screw_step(screw: str, rest_after: bool = False) -> Step:
        return Step("sd1", _pose(0.18, 0.14, HOLDER_TOP - 0.03 + SCREWDRIVER[2] / 2), "ScrewTighten", screw, rest_after)

    steps = [screw_step("s1"), screw_step("s2", rest_after=True)]
    for slot, block in enumerate(block_ids[:6]):
        size = GROUND_BLOCK if block == "tb6" else BLOCK
        steps.append(Step(block, on_rail("rail1", slot, size), "InsertTerminalBlock", rest_after=slot == 2))
    steps += [
        Step("eb1", on_rail("rail1", 6, (0.045, 0.009, 0.035)), "PickAndPlace"),
        Step("mk1", _pose(0.50, -0.10 + BLOCK_PITCH * 2, RAIL_TOP + BLOCK[2] + 0.002, 90.0), "PickAndPlace"),
        Step("cv1", _pose(0.74, -0.08, PLATE_TOP + DUCT[2] + COVER[2] / 2), "PickAndPlace", rest_after=True),
        screw_step("s3"),
        screw_step("s4"),
    ]
    for slot, block in enumerate(block_ids[6:]):
        steps.append(Step(block, on_rail("rail2", slot, GROUND_BLOCK if block == "tb8" else BLOCK), "InsertTerminalBlock"))
    return Scenario(
        name="control-cabinet",
        task="Control cabinet assembly: mount terminal blocks on DIN rails, tighten rail screws, fit accessories",
        objects=objects,
        steps=steps,
        right_rest=_pose(0.36, 0.02, 0.22, 0.0),
        left_rest=_pose(0.30, 0.52, 0.06, -20.0),
    )


LABEL_THICKNESS = 0.0002  # m: a marker label stands this far off the face it is stuck on


def _on_top(size: tuple[float, float, float], x: float = 0.0, y: float = 0.0, yaw_deg: float = 0.0) -> Pose:
    """A marker pose on the top face of a box of `size`, at (x, y) from its centre."""
    return _pose(x, y, size[2] / 2 + LABEL_THICKNESS, yaw_deg)


def cabinet_markers() -> Scenario:
    """A short demonstration on parts that carry ArUco markers, for the rendered example:
    the duct cover onto the duct, a terminal block onto its rail, the tool holder onto the plate.
    The plate, the parts tray, the cover and the holder are found in the images; the
    rail, the duct, the blocks tray and the block come from /demo/objects."""
    plate = (0.30, 0.50, PLATE_TOP)
    tray = (0.16, 0.22, TRAY_TOP)
    holder = (0.05, 0.05, HOLDER_TOP)
    objects = [
        SceneObject("plate1", "MountingPlate", _pose(0.56, 0.0, PLATE_TOP / 2), plate, marker=SceneMarker(1, 0.05, _on_top(plate, -0.115, 0.205))),
        SceneObject("rail1", "DinRail", _pose(0.50, 0.0, PLATE_TOP + RAIL_HEIGHT / 2), (0.035, 0.40, RAIL_HEIGHT)),
        SceneObject("duct1", "WireDuct", _pose(0.74, 0.0, PLATE_TOP + DUCT[2] / 2), DUCT),
        SceneObject("tray_blocks", "Tray", _pose(0.30, -0.30, TRAY_TOP / 2), (0.14, 0.16, TRAY_TOP)),
        SceneObject("tray_parts", "Tray", _pose(0.32, 0.30, TRAY_TOP / 2), tray, marker=SceneMarker(2, 0.04, _on_top(tray, -0.04, -0.06))),
        SceneObject(
            "cv1", "DuctCover", _pose(0.36, 0.30, TRAY_TOP + COVER[2] / 2), COVER,
            grasp_shape="IndexFingerExtension", grasp_point=(0.0, 0.0, 0.01),
            marker=SceneMarker(3, 0.033, _on_top(COVER, 0.0, 0.05, 90.0)),
        ),
        SceneObject(
            "holder1", "ToolHolder", _pose(0.20, 0.14, HOLDER_TOP / 2), holder,
            grasp_shape="SmallDiameter", grasp_style="side", grasp_point=(0.0, 0.0, 0.0),
            marker=SceneMarker(4, 0.036, _on_top(holder)),
        ),
        SceneObject(
            "tb1", "FeedThroughTerminalBlock", _pose(0.27, -0.36, TRAY_TOP + BLOCK[2] / 2), BLOCK,
            grasp_shape="Tripod", grasp_point=(0.0, 0.0, BLOCK[2] / 2 - 0.008),
        ),
    ]
    steps = [
        Step("cv1", _pose(0.74, -0.08, PLATE_TOP + DUCT[2] + COVER[2] / 2), "PickAndPlace", rest_after=True),
        Step("tb1", _pose(0.50, -0.10, RAIL_TOP + BLOCK[2] / 2), "InsertTerminalBlock", rest_after=True),
        Step("holder1", _pose(0.66, 0.15, PLATE_TOP + HOLDER_TOP / 2, 30.0), "PickAndPlace"),
    ]
    return Scenario(
        name="cabinet-markers",
        task="Control cabinet, marked parts: fit the duct cover, mount a terminal block, move the tool holder onto the plate",
        objects=objects,
        steps=steps,
        right_rest=_pose(0.36, 0.02, 0.22, 0.0),
        left_rest=_pose(0.30, 0.52, 0.06, -20.0),
    )
