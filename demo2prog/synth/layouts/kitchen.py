"""A random kitchen layout: the example's things and actions, elsewhere and in another order.

Drawn: where the tray, the mug, the milk bottle, the basin, the pan and the spoon stand
on the counter and how they are turned, where the teabag and the milk lid lie on the
tray, where the sponge lies in the basin and where it is squeezed and scratched, where on
the tray the spoon goes; the order of the five actions and which hand does each.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from demo2prog.ir.geometry import Pose
from demo2prog.synth.kitchen import kitchen
from demo2prog.synth.layouts.operator import Operator, RandomLayout, randomised, with_hands, work_table
from demo2prog.synth.layouts.placement import FINGER_ROOM, Footprint, Surface, upright
from demo2prog.synth.scenarios import Scenario, Step

FIXTURE_YAW_DEG = 20.0
PART_YAW_DEG = 25.0
TRAY_RIM = 0.005  # m
CONTAINER_WALL = 0.01  # m: the sponge stays this far inside the basin's and the pan's outline
ON_COUNTER = ("basin1", "pan1", "tray1", "bottle1", "mug1", "spoon1")  # the largest first
ON_TRAY = ("teabag1", "lid1", "spoon1")  # at the start, or put there


def random_kitchen(rng: np.random.Generator) -> RandomLayout:
    return randomised(rng, kitchen(), _draw)


def _draw(rng: np.random.Generator, example: Scenario, operator: Operator) -> Scenario:
    parts = {o.id: o for o in example.objects}
    actions = {s.label: s for s in example.steps}
    counter = work_table(example)
    tray_top = parts["tray1"].size[2] + max(parts[t].size[2] for t in ON_TRAY)
    heights = {"bottle1": parts["bottle1"].size[2] + parts["lid1"].size[2], "tray1": tray_top}  # with what goes on them
    footprints = {}
    for thing in ON_COUNTER:
        movable = parts[thing].movable
        yaw = (-PART_YAW_DEG, PART_YAW_DEG) if movable else (-FIXTURE_YAW_DEG, FIXTURE_YAW_DEG)
        room = (FINGER_ROOM, FINGER_ROOM) if movable else (0.0, 0.0)  # a part taken from the counter: room for the fingers
        footprints[thing] = counter.place(rng, parts[thing].size, yaw, height=heights.get(thing), room=room)
    poses = {thing: footprint.pose(parts[thing].pose.p[2]) for thing, footprint in footprints.items()}

    tray = Surface(footprints["tray1"], inset=TRAY_RIM)
    room = (FINGER_ROOM, FINGER_ROOM)  # for the fingers that take a part, whichever way they close on it
    spoon_place = tray.place(rng, parts["spoon1"].size, (-PART_YAW_DEG, PART_YAW_DEG), room=room)  # kept free for the spoon
    for thing in ("teabag1", "lid1"):
        poses[thing] = tray.place(rng, parts[thing].size, (-PART_YAW_DEG, PART_YAW_DEG), room=room).pose(parts[thing].pose.p[2])
    poses["sponge1"] = _inside(rng, footprints["basin1"], parts["sponge1"].size, parts["sponge1"].pose.p[2])

    def redo(label: str, place: Pose) -> Step:
        return dataclasses.replace(actions[label], place=place)

    steps = [
        redo("PutTeabag", _onto(poses["mug1"], poses["teabag1"], actions["PutTeabag"].place.p[2])),
        redo("CloseMilk", _onto(poses["bottle1"], poses["lid1"], actions["CloseMilk"].place.p[2])),
        redo("SqueezeSponge", _inside(rng, footprints["basin1"], parts["sponge1"].size, actions["SqueezeSponge"].place.p[2])),
        redo("ScratchSponge", _inside(rng, footprints["pan1"], parts["sponge1"].size, actions["ScratchSponge"].place.p[2], actions["ScratchSponge"].scrub)),
        redo("PickAndPlace", spoon_place.pose(actions["PickAndPlace"].place.p[2])),
    ]
    steps = [steps[k] for k in rng.permutation(len(steps))]
    objects = [dataclasses.replace(o, pose=poses[o.id]) for o in example.objects]
    return dataclasses.replace(example, objects=objects, steps=with_hands(rng, operator, steps), one_hand_at_a_time=True)


def _onto(target: Pose, thing: Pose, z: float) -> Pose:
    """`thing` put on the middle of `target` at height `z`, turned as it was."""
    return upright(float(target.p[0]), float(target.p[1]), z, Footprint.of(thing, (0.0, 0.0)).yaw)


def _inside(rng: np.random.Generator, container: Footprint, size: tuple[float, ...], z: float, scrub: tuple[float, ...] | None = None) -> Pose:
    """Somewhere inside an open container, clear of its walls also while it is scrubbed back
    and forth, with room inside for the fingers beside its faces along its y (where the
    example's grasp takes the sponge)."""
    reach = float(np.max(np.abs(scrub))) if scrub is not None else 0.0
    inside = Surface(container, inset=CONTAINER_WALL + reach)
    return inside.place(rng, size, (-PART_YAW_DEG, PART_YAW_DEG), room=(0.0, FINGER_ROOM), room_inside=True).pose(z)
