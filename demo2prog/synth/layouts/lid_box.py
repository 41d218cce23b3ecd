"""A random lid-box layout for the two-handed scenario.

Drawn: where the open box and its lid stand on the table and how they are turned (both
between the hands, as a cell for two arms has them, within a few cm of the example's
places; the lid lengthwise, so each hand takes its own short edge), how many toys
lie on each side of the box (1-3 drawn, as many as find room in its half: one or two)
and of which kind (block or cup), where each lies and how it is turned, where in its
hand's half of the box each goes (with room inside the box for the fingers opening
beside it); the order in which each hand puts its toys in, and how long the left hand
waits before it starts. The hand on a toy's side puts it in; both hands then put the
lid on the box.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from demo2prog.synth.layouts.operator import RandomLayout, randomised, work_table
from demo2prog.synth.layouts.placement import FINGER_ROOM, GAP, Footprint, Surface
from demo2prog.synth.scenarios import BOX_FLOOR, Scenario, SceneObject, Step, lid_box

FIXTURE_YAW_DEG = 20.0
BOX_SHIFT = 0.04  # m from the example's place, each way: the box stands between the arms, both reaching into it
LID_SHIFT = (0.08, 0.04)  # m (x, y): the lid lies in front of the box, between the hands
TOY_YAW_DEG = 45.0
BOX_WALL = 0.005  # m
OPEN_WIDTH = 0.085  # m the grippers open to when they let go of a toy
FINGER_AND_MARGIN = 0.011  # m a finger (8 mm) and the room beyond it
IN_BOX_YAW_DEG = 5.0  # a toy stands square in the box, give or take
SIDES = {"left": 1.0, "right": -1.0}  # which way along the box's y axis each hand's side lies


def random_lid_box(rng: np.random.Generator) -> RandomLayout:
    return randomised(rng, lid_box(), lambda r, example, _: _draw(r, example))  # the hand on a toy's side takes it


def _draw(rng: np.random.Generator, example: Scenario) -> Scenario:
    parts = {o.id: o for o in example.objects}
    kinds = {o.owl_class: o for o in example.objects if o.id.startswith(("block_", "cup_"))}
    steps = {s.obj: s for s in example.steps}
    table = work_table(example)
    with_lid = tuple(np.maximum(parts["box1"].size, parts["lid1"].size[:2] + (0.0,)))  # the lid overhangs the box once on it
    box = _shrunk(table.place_near(rng, with_lid, parts["box1"].pose.p, BOX_SHIFT, (-FIXTURE_YAW_DEG, FIXTURE_YAW_DEG)), parts["box1"].size)
    lid = table.place_near(rng, parts["lid1"].size, parts["lid1"].pose.p, LID_SHIFT, (-FIXTURE_YAW_DEG, FIXTURE_YAW_DEG))
    poses = {"box1": box.pose(parts["box1"].pose.p[2]), "lid1": lid.pose(parts["lid1"].pose.p[2])}
    inside = Footprint(box.x, box.y, box.half_x - BOX_WALL, box.half_y - BOX_WALL, box.yaw)
    toys: list[SceneObject] = []
    sequences: dict[str, list[Step]] = {}
    for side, sign in SIDES.items():
        own, half = _side_of(table, box, sign), _half_of(inside, sign)
        sequences[side] = []
        for _ in range(int(rng.integers(1, 4))):
            kind = kinds["ToyBlock" if rng.random() < 0.5 else "ToyCup"]
            toy = dataclasses.replace(kind, id=_toy_id(kind, side, toys))
            toys.append(toy)
            poses[toy.id] = own.place(rng, toy.size, (-TOY_YAW_DEG, TOY_YAW_DEG), room=(FINGER_ROOM, _open_fingers(toy))).pose(kind.pose.p[2])
            spot = half.place(rng, toy.size, (-IN_BOX_YAW_DEG, IN_BOX_YAW_DEG), room=(0.0, _open_fingers(toy)), room_inside=True)
            sequences[side].append(Step(toy.id, spot.pose(BOX_FLOOR + toy.size[2] / 2), steps[kind.id].label, hand=side))
        order = rng.permutation(len(sequences[side]))
        sequences[side] = [sequences[side][int(k)] for k in order]
        sequences[side][-1] = dataclasses.replace(sequences[side][-1], rest_after=True)
    sequences["left"][0] = dataclasses.replace(sequences["left"][0], delay=float(rng.uniform(0.3, 1.5)))
    lid_step = dataclasses.replace(steps["lid1"], place=box.pose(parts["box1"].size[2] + parts["lid1"].size[2] / 2))
    objects = [dataclasses.replace(parts[name], pose=poses[name]) for name in ("box1", "lid1")] + [dataclasses.replace(t, pose=poses[t.id]) for t in toys]
    return dataclasses.replace(example, objects=objects, steps=_alternate(sequences["right"], sequences["left"]) + [lid_step])


def _shrunk(footprint: Footprint, size: tuple[float, ...]) -> Footprint:
    """The footprint of a thing of `size` centred where `footprint` is."""
    return Footprint(footprint.x, footprint.y, size[0] / 2, size[1] / 2, footprint.yaw)


def _open_fingers(toy: SceneObject) -> float:
    """Room (m) beside a toy's faces along its y, where the example's fingers take it (in
    the box, along the box's length): they come down onto it and let go of it opened to
    OPEN_WIDTH (the example cell's grippers are switched by digital outputs, so they open
    fully), and a finger's thickness and a margin lie beyond."""
    return (OPEN_WIDTH - toy.size[1]) / 2 + FINGER_AND_MARGIN


def _toy_id(kind: SceneObject, side: str, toys: list[SceneObject]) -> str:
    """block_left, block_left_2, cup_left, ...: the example's names, numbered from the second."""
    name = f"{kind.id.split('_')[0]}_{side}"
    same = sum(1 for t in toys if t.owl_class == kind.owl_class and t.id.startswith(name))
    return name + (f"_{same + 1}" if same else "")


def _side_of(table: Surface, box: Footprint, sign: float) -> Surface:
    """The part of the table on one side of the box (world y beyond the box's middle),
    sharing the table's keep-outs."""
    area = table.area
    edge = box.y
    low, high = (edge, area.y + area.half_y) if sign > 0 else (area.y - area.half_y, edge)
    return Surface(Footprint(area.x, (low + high) / 2, area.half_x, (high - low) / 2), taken=table.taken)


def _half_of(inside: Footprint, sign: float) -> Surface:
    """One hand's half of the inside of the box, GAP short of the middle (the other hand's
    toys stand across it)."""
    half = inside.half_y / 2 - GAP / 2
    centre = inside.point(0.0, sign * (inside.half_y - half))
    return Surface(Footprint(float(centre[0]), float(centre[1]), inside.half_x, half, inside.yaw))


def _alternate(first: list[Step], second: list[Step]) -> list[Step]:
    """The two hands' steps listed turn about (each hand keeps its own order)."""
    out = []
    for k in range(max(len(first), len(second))):
        out += first[k : k + 1] + second[k : k + 1]
    return out
