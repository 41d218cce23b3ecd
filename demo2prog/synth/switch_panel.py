"""The switch-panel scenario: the non-prehensile and continuous actions of seed 001.

Flip a switch, push a button, turn a handle, and move while grasping an object (a stage
along a rail), with reaching and pauses in between ("other"). The action classes come
from ontology/switch_panel.owl.
"""

from __future__ import annotations

import numpy as np

from demo2prog.ir.geometry import Pose, quat_from_rpy
from demo2prog.synth.scenarios import Scenario, SceneObject, Step

PANEL_TOP = 0.10


def _pose(x: float, y: float, z: float, yaw_deg: float = 0.0) -> Pose:
    return Pose.from_arrays(np.array([x, y, z]), quat_from_rpy(0.0, 0.0, np.radians(yaw_deg)))


def _objects(rng: np.random.Generator | None = None) -> list[SceneObject]:
    shift = (lambda: float(rng.uniform(-0.02, 0.02))) if rng is not None else (lambda: 0.0)
    objects = [
        SceneObject("panel1", "ControlPanel", _pose(0.52, 0.0, PANEL_TOP / 2), (0.40, 0.50, PANEL_TOP)),
        SceneObject("rail1", "Rail", _pose(0.66 + shift(), 0.0, PANEL_TOP + 0.01), (0.03, 0.40, 0.02)),
        SceneObject(
            "crank1", "Crank", _pose(0.50 + shift(), 0.14 + shift(), PANEL_TOP + 0.01), (0.12, 0.12, 0.02),
            grasp_shape="SmallDiameter", grasp_point=(0.05, 0.0, 0.045),
        ),
    ]
    for i, y in enumerate((-0.16, -0.06), 1):
        objects.append(
            SceneObject(f"switch{i}", "ToggleSwitch", _pose(0.40 + shift(), y + shift(), PANEL_TOP + 0.015), (0.012, 0.012, 0.03), contact=(0.0, 0.0, 0.015))
        )
        objects.append(
            SceneObject(f"button{i}", "Button", _pose(0.52 + shift(), y + shift(), PANEL_TOP + 0.005), (0.03, 0.03, 0.01), contact=(0.0, 0.0, 0.005))
        )
    rail = objects[1]
    objects.append(
        SceneObject(
            "stage1", "LinearStage", _pose(rail.pose.position[0], -0.12, PANEL_TOP + 0.035), (0.06, 0.06, 0.03),
            grasp_shape="Tripod", grasp_point=(0.0, 0.0, 0.012),
        )
    )
    return objects


FLIP = (0.0, 0.022, 0.004)
PUSH = (0.0, 0.0, -0.004)


def _slide_to(objects: list[SceneObject], y: float) -> Pose:
    stage = next(o for o in objects if o.id == "stage1")
    return _pose(stage.pose.position[0], y, stage.pose.position[2])


def switch_panel() -> Scenario:
    objects = _objects()
    steps = [
        Step("switch1", None, "FlipSwitch", kind="flip", stroke=FLIP),
        Step("button1", None, "PushButton", kind="push", stroke=PUSH),
        Step("crank1", None, "TurnHandle", kind="turn", turn_deg=360.0, rest_after=True),
        Step("stage1", _slide_to(objects, 0.10), "MoveWhileGrasping", kind="slide"),
        Step("switch2", None, "FlipSwitch", kind="flip", stroke=FLIP),
        Step("button2", None, "PushButton", kind="push", stroke=PUSH, rest_after=True),
        Step("stage1", _slide_to(objects, -0.05), "MoveWhileGrasping", kind="slide"),
        Step("crank1", None, "TurnHandle", kind="turn", turn_deg=-270.0),
        Step("button1", None, "PushButton", kind="push", stroke=PUSH),
        Step("switch1", None, "FlipSwitch", kind="flip", stroke=(0.0, -0.022, 0.004)),
    ]
    return Scenario(
        name="switch-panel",
        task="Operate a machine panel: flip switches, push buttons, turn the crank, move the stage along its rail",
        objects=objects,
        steps=steps,
        right_rest=_pose(0.36, 0.0, 0.28),
        left_rest=_pose(0.22, 0.45, 0.06, -20.0),
    )


def random_switch_panel(rng: np.random.Generator) -> Scenario:
    """A shuffled panel session with a jittered layout: training data for the segmenter."""
    objects = _objects(rng)
    stage_y = -0.12
    steps: list[Step] = []
    for _ in range(int(rng.integers(8, 14))):
        kind = str(rng.choice(["flip", "push", "turn", "slide"]))
        if kind == "flip":
            steps.append(Step(f"switch{rng.integers(1, 3)}", None, "FlipSwitch", kind="flip", stroke=(0.0, float(rng.choice([-1, 1])) * 0.022, 0.004)))
        elif kind == "push":
            steps.append(Step(f"button{rng.integers(1, 3)}", None, "PushButton", kind="push", stroke=PUSH))
        elif kind == "turn":
            steps.append(Step("crank1", None, "TurnHandle", kind="turn", turn_deg=float(rng.choice([-1, 1]) * rng.uniform(180, 400))))
        else:
            target = float(rng.uniform(-0.15, 0.15))
            if abs(target - stage_y) < 0.06:
                target = stage_y + (0.1 if stage_y < 0 else -0.1)
            stage_y = target
            steps.append(Step("stage1", _slide_to(objects, target), "MoveWhileGrasping", kind="slide"))
        steps[-1].rest_after = bool(rng.random() < 0.3)
    return Scenario("switch-panel-random", "generated training session", objects, steps, _pose(0.36, 0.0, 0.28), _pose(0.22, 0.45, 0.06, -20.0))
