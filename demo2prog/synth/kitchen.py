"""The kitchen scenario: everyday actions of the kb-PbD paper's Table III.

PutTeabag and CloseMilk are told apart by their objects, SqueezeSponge and
ScratchSponge only by the grasp type; a spoon put on a tray stays a general
PickAndPlace. The classes come from examples/kitchen/kitchen.owl, not from code.
"""

from __future__ import annotations

import numpy as np

from demo2prog.ir.geometry import Pose, quat_from_rpy
from demo2prog.synth.scenarios import Scenario, SceneObject, Step


def _pose(x: float, y: float, z: float, yaw_deg: float = 0.0) -> Pose:
    return Pose.from_arrays(np.array([x, y, z]), quat_from_rpy(0.0, 0.0, np.radians(yaw_deg)))


def kitchen() -> Scenario:
    objects = [
        SceneObject("tray1", "Tray", _pose(0.30, -0.25, 0.01), (0.20, 0.15, 0.02)),
        SceneObject("mug1", "Mug", _pose(0.50, 0.05, 0.05), (0.08, 0.08, 0.10)),
        SceneObject("bottle1", "MilkBottle", _pose(0.56, -0.20, 0.11), (0.08, 0.08, 0.22)),
        SceneObject("basin1", "Basin", _pose(0.34, 0.30, 0.05), (0.25, 0.20, 0.10)),
        SceneObject("pan1", "Pan", _pose(0.60, 0.26, 0.025), (0.22, 0.22, 0.05)),
        SceneObject("teabag1", "Teabag", _pose(0.26, -0.28, 0.025), (0.05, 0.04, 0.01), grasp_shape="TipPinch", grasp_point=(0.0, 0.0, 0.004)),
        SceneObject("lid1", "MilkLid", _pose(0.35, -0.21, 0.03), (0.04, 0.04, 0.02), grasp_shape="Tripod", grasp_point=(0.0, 0.0, 0.006)),
        SceneObject("sponge1", "Sponge", _pose(0.32, 0.28, 0.02), (0.09, 0.06, 0.03), grasp_shape="SmallDiameter", grasp_point=(0.0, 0.0, 0.005)),
        SceneObject("spoon1", "Spoon", _pose(0.42, -0.06, 0.005, 20.0), (0.14, 0.025, 0.01), grasp_shape="TipPinch", grasp_point=(0.0, 0.0, 0.0)),
    ]
    steps = [
        Step("teabag1", _pose(0.50, 0.05, 0.010), "PutTeabag"),
        Step("lid1", _pose(0.56, -0.20, 0.23), "CloseMilk", rest_after=True),
        Step("sponge1", _pose(0.36, 0.31, 0.02), "SqueezeSponge", grasp_shape="SmallDiameter"),
        Step("sponge1", _pose(0.60, 0.26, 0.02), "ScratchSponge", grasp_shape="AdductedThumb", scrub=(0.03, 0.0, 0.0), rest_after=True),
        Step("spoon1", _pose(0.30, -0.24, 0.025, 20.0), "PickAndPlace"),
    ]
    return Scenario(
        name="kitchen",
        task="Kitchen: a teabag into the mug, the lid on the milk, squeeze and scratch with the sponge, the spoon on the tray",
        objects=objects,
        steps=steps,
        right_rest=_pose(0.36, 0.0, 0.22),
        left_rest=_pose(0.20, 0.45, 0.06, -20.0),
    )
