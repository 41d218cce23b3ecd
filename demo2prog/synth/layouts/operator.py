"""The person demonstrating a random layout: hand size, handedness, the tracker's noise."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from demo2prog import handmodel
from demo2prog.synth.generator import NoiseModel, _landmarks_world, _resting_wrist
from demo2prog.synth.layouts.placement import Footprint, Surface, example_work_area, retry
from demo2prog.synth.scenarios import Scenario, Step

DOMINANT_HAND_SHARE = 0.75  # of the single-hand steps
LARGEST_HAND = 0.105  # m, wrist to middle-finger MCP: the room a resting hand takes is drawn for this one
REST_CLEARANCE = 0.01  # m around and below a resting hand


@dataclass
class Operator:
    hand_length: float  # m, wrist to middle-finger MCP
    dominant: str  # "right" or "left"
    noise: NoiseModel

    def hands(self, rng: np.random.Generator, count: int) -> list[str]:
        """The hand of each of `count` single-hand steps: mostly the dominant one."""
        other = "left" if self.dominant == "right" else "right"
        return [self.dominant if rng.random() < DOMINANT_HAND_SHARE else other for _ in range(count)]


@dataclass
class RandomLayout:
    """A scenario with a drawn layout, and who demonstrates it."""

    scenario: Scenario
    operator: Operator


def draw_operator(rng: np.random.Generator) -> Operator:
    """Hands from small to large, either handedness, a tracker from good to poor
    (landmark noise 2-6 mm, up to a tenth of the frames dropped)."""
    sigma = float(rng.uniform(0.002, 0.006))
    noise = NoiseModel(
        landmark_sigma=sigma,
        depth_sigma=1.6 * sigma,  # the depth axis is the noisier one, as in the default model
        low_confidence_rate=float(rng.uniform(0.04, 0.10)),
        drop_rate=float(rng.uniform(0.03, 0.10)),
        object_sigma=float(rng.uniform(0.0003, 0.0008)),
    )
    return Operator(float(rng.uniform(0.075, LARGEST_HAND)), "right" if rng.random() < 0.5 else "left", noise)


def hand_over(steps: list[Step]) -> list[Step]:
    """A hand that gives way to the other goes back to its rest pose first."""
    out = list(steps)
    for k in range(len(out) - 1):
        if out[k].hand != out[k + 1].hand:
            out[k] = dataclasses.replace(out[k], rest_after=True)
    return out


def with_hands(rng: np.random.Generator, operator: Operator, steps: list[Step], rest_share: float = 0.2) -> list[Step]:
    """Single-hand steps done by the operator's hands, some ending at the rest pose."""
    hands = operator.hands(rng, len(steps))
    rests = rng.random(len(steps)) < rest_share
    return hand_over([dataclasses.replace(s, hand=h, rest_after=bool(r)) for s, h, r in zip(steps, hands, rests)])


def keep_rest_poses_free(table: Surface, scenario: Scenario) -> None:
    """Reserve the room of each hand's rest pose on the table: under a hand lying there
    nothing may stand; under a hovering hand nothing as tall as its fingers are low."""
    open_hand = handmodel.GRASP_SHAPES[handmodel.NO_GRASP].angles()
    for side, wrist in (("right", scenario.right_rest), ("left", _resting_wrist(scenario.left_rest))):
        points = _landmarks_world(wrist.p[None], wrist.q[None], open_hand[None], LARGEST_HAND, side)[0]
        low, high = points[:, :2].min(axis=0) - REST_CLEARANCE, points[:, :2].max(axis=0) + REST_CLEARANCE
        centre, half = (low + high) / 2, (high - low) / 2
        table.reserve(Footprint(float(centre[0]), float(centre[1]), float(half[0]), float(half[1])), above=float(points[:, 2].min()) - REST_CLEARANCE)


def randomised(rng: np.random.Generator, example: Scenario, draw: Callable[[np.random.Generator, Scenario, Operator], Scenario]) -> RandomLayout:
    """An operator, and a layout drawn (again, until everything has room) from the example."""
    operator = draw_operator(rng)
    return RandomLayout(retry(rng, lambda r: draw(r, example, operator), example.name), operator)


def work_table(example: Scenario) -> Surface:
    """The table as far as the operator works on it in the example, the hands' rest poses kept free."""
    table = Surface(example_work_area(example.objects, [(s.obj, s.place) for s in example.steps]))
    keep_rest_poses_free(table, example)
    return table
