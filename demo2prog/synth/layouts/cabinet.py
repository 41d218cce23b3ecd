"""A random control-cabinet layout, as a new user's cell might have it.

The parts are the example's (ids, classes, sizes, grasps); what is drawn: where the
mounting plate lies and how it is turned (the product sits in a fixture between the two
robots: up to PLATE_SHIFT off the example's place and PLATE_YAW_DEG turned), where on it the two DIN rails and the wire
duct run (parallel, in any order across the plate, room for wiring between them), the
trays and the tool holder on the table, where each part lies in its tray; how many
terminal blocks (4-8 of the example's eight), which rail each goes on, the screws to
tighten (2-4 of the four at the rail ends), which accessories are fitted; the order of
the steps (each rail's row filled from one end, the end bracket closing it, the marker
strip once its row is complete, the rest in any order) and which hand does each. Parts
lie in their trays with room at the faces a gripper takes them by (FINGER_ROOM).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from demo2prog.ir.geometry import Pose
from demo2prog.synth.layouts.operator import Operator, RandomLayout, randomised, with_hands, work_table
from demo2prog.synth.layouts.placement import FINGER_ROOM, FINGER_SIDE_ROOM, GAP, TRIES, Crowded, Footprint, Surface, interleave, upright
from demo2prog.synth.scenarios import BLOCK_PITCH, RAIL_SCREW_OFFSET, RAIL_SCREWS, SCREW, Scenario, SceneObject, Step, control_cabinet

FIXTURE_YAW_DEG = 20.0  # trays, holder: turned up to this from the table's axes
PLATE_SHIFT = 0.05  # m the mounting plate (the product, in its fixture) lies off the example's place, along x and y
PLATE_YAW_DEG = 10.0  # and turned
PART_YAW_DEG = 20.0  # parts in a tray: turned up to this from the tray's axes
LANE_GAP = 0.02  # m of wiring room between a rail's row of blocks and the next rail or the duct
LANE_WIDTH = 0.045  # m across a lane: a terminal block on its rail, the cover on the duct
PLATE_MARGIN = 0.01  # m: rails and duct stay this far inside the plate
TRAY_RIM = 0.005  # m
ACCESSORY_SHARE = 0.6  # each accessory is fitted in this share of the layouts
ACCESSORIES = ("cv1", "mk1", "eb1")  # the largest first, for the tray
ACCESSORY_YAWS_DEG = {"cv1": (-10.0, 10.0), "mk1": (90.0 - PART_YAW_DEG, 90.0 + PART_YAW_DEG), "eb1": (-PART_YAW_DEG, PART_YAW_DEG)}
LANES = ("rail1", "rail2", "duct1")


def random_control_cabinet(rng: np.random.Generator) -> RandomLayout:
    return randomised(rng, control_cabinet(), _draw)


def _draw(rng: np.random.Generator, example: Scenario, operator: Operator) -> Scenario:
    parts = {o.id: o for o in example.objects}
    labels = {s.obj: s.label for s in example.steps}
    heights = {s.obj: s.place.p[2] for s in example.steps}  # of each part where it is put
    table = work_table(example)
    fixture_yaw = (-FIXTURE_YAW_DEG, FIXTURE_YAW_DEG)
    blocks = [o.id for o in example.objects if o.owl_class.endswith("TerminalBlock")]
    tallest = max(parts[b].size[2] for b in blocks)
    on_plate = max(heights[b] + parts[b].size[2] / 2 for b in blocks) + parts["mk1"].size[2]  # a marker strip on a block
    plate = parts["plate1"]  # the product: in its fixture between the two robots, give or take
    footprints = {"plate1": table.place_near(rng, plate.size, plate.pose.p, PLATE_SHIFT, (-PLATE_YAW_DEG, PLATE_YAW_DEG), height=on_plate)}
    for tray in ("tray_blocks", "tray_parts"):
        footprints[tray] = table.place(rng, parts[tray].size, fixture_yaw, height=parts[tray].size[2] + tallest)
    footprints["holder1"] = table.place(rng, parts["holder1"].size, fixture_yaw, height=parts["sd1"].pose.p[2] + parts["sd1"].size[2] / 2)
    footprints |= _lanes(rng, footprints["plate1"], parts)
    poses = {name: footprint.pose(parts[name].pose.p[2]) for name, footprint in footprints.items()}
    poses["sd1"] = footprints["holder1"].pose(parts["sd1"].pose.p[2])
    screws = sorted(str(s) for s in rng.choice(sorted(RAIL_SCREWS), size=int(rng.integers(2, 5)), replace=False))
    for screw in screws:
        rail, end = RAIL_SCREWS[screw]
        poses[screw] = _along(footprints[rail], end * RAIL_SCREW_OFFSET, parts[screw].pose.p[2])

    chosen = [str(b) for b in rng.choice(blocks, size=int(rng.integers(4, 9)), replace=False)]
    fitted = [a for a in ACCESSORIES if rng.random() < ACCESSORY_SHARE]
    rows: dict[str, list[str]] = {"rail1": [], "rail2": []}
    for block in chosen:
        rows[_either(rng, "rail1", "rail2")].append(block)
    if "eb1" in fitted:
        rows[_either(rng, "rail1", "rail2")].append("eb1")  # last: it closes the row
    places = {item: place for rail, items in rows.items() for item, place in _row(rng, footprints[rail], items, parts, heights).items()}

    blocks_tray = Surface(footprints["tray_blocks"], inset=TRAY_RIM)
    for block in chosen:  # room at the block's ends, where the fingers take it (across its length), and beside them
        poses[block] = blocks_tray.place(rng, parts[block].size, (-PART_YAW_DEG, PART_YAW_DEG), room=(FINGER_ROOM, FINGER_SIDE_ROOM)).pose(parts[block].pose.p[2])
    parts_tray = Surface(footprints["tray_parts"], inset=TRAY_RIM)
    for accessory in fitted:
        poses[accessory] = parts_tray.place(rng, parts[accessory].size, ACCESSORY_YAWS_DEG[accessory], room=(FINGER_ROOM, FINGER_SIDE_ROOM)).pose(parts[accessory].pose.p[2])

    queues = [[Step(item, places[item], labels[item]) for item in rows[rail]] for rail in rows]
    queues += [[Step("sd1", poses["sd1"], labels["sd1"], tool_target=screw)] for screw in screws]
    if "cv1" in fitted:
        reach = footprints["duct1"].half_y - parts["cv1"].size[1] / 2 - PLATE_MARGIN
        queues.append([Step("cv1", _along(footprints["duct1"], float(rng.uniform(-reach, reach)), heights["cv1"]), labels["cv1"])])
    steps = interleave(rng, queues)
    if "mk1" in fitted:
        steps = _with_marker(rng, steps, rows, places, parts, labels["mk1"])
    objects = [dataclasses.replace(o, pose=poses[o.id]) for o in example.objects if o.id in poses]
    return dataclasses.replace(example, objects=objects, steps=with_hands(rng, operator, steps), one_hand_at_a_time=True)


def _either(rng: np.random.Generator, a: str, b: str) -> str:
    return a if rng.random() < 0.5 else b


def _lanes(rng: np.random.Generator, plate: Footprint, parts: dict[str, SceneObject]) -> dict[str, Footprint]:
    """The rails and the duct on the plate: along its long side, in any order across it,
    LANE_GAP apart (a rail's lane is as wide as the blocks on it)."""
    across = plate.half_x - PLATE_MARGIN - LANE_WIDTH / 2
    for _ in range(TRIES):
        u = rng.uniform(-across, across, len(LANES))
        if np.min(np.abs(u[:, None] - u[None, :]) + np.eye(len(LANES))) >= LANE_WIDTH + LANE_GAP:
            break
    else:
        raise Crowded("no room for the rails and the duct on the plate")
    lanes = {}
    for lane, offset in zip(LANES, u):
        along = plate.half_y - PLATE_MARGIN - parts[lane].size[1] / 2
        centre = plate.point(float(offset), float(rng.uniform(-along, along)))
        lanes[lane] = Footprint(float(centre[0]), float(centre[1]), parts[lane].size[0] / 2, parts[lane].size[1] / 2, plate.yaw)
    return lanes


def _along(lane: Footprint, offset: float, z: float) -> Pose:
    """A pose on the middle line of a rail or the duct, `offset` m along it."""
    x, y = lane.point(0.0, offset)
    return upright(float(x), float(y), z, lane.yaw)


def _row(rng: np.random.Generator, rail: Footprint, items: list[str], parts: dict[str, SceneObject], heights: dict[str, float]) -> dict[str, Pose]:
    """Where the items go on the rail, side by side in the order they are put on, from one
    end of the row: each takes as many of the rail's slots (BLOCK_PITCH) as its width
    needs; the row stays GAP clear of the screw holes near the rail's ends."""
    slots = [math.ceil(parts[item].size[1] / BLOCK_PITCH - 1e-9) for item in items]
    length = sum(slots) * BLOCK_PITCH
    free = RAIL_SCREW_OFFSET - SCREW[1] / 2 - GAP
    start = rng.uniform(-free, free - length)
    first = np.concatenate([[0], np.cumsum(slots)[:-1]]) if items else np.zeros(0)
    centres = start + BLOCK_PITCH * (first + np.array(slots) / 2)
    if rng.random() < 0.5:  # filled from the other end
        centres = 2 * start + length - centres
    return {item: _along(rail, float(v), heights[item]) for item, v in zip(items, centres)}


def _with_marker(rng: np.random.Generator, steps: list[Step], rows: dict[str, list[str]], places: dict[str, Pose], parts: dict[str, SceneObject], label: str) -> list[Step]:
    """The marker strip onto the top of one of the blocks, lengthwise, once that block's
    row is complete (a strip is labelled on a mounted row: a block pushed in beside it
    afterwards would have to pass it)."""
    row = [item for item in rows[_either(rng, "rail1", "rail2")] if item != "eb1"] or [item for r in rows.values() for item in r if item != "eb1"]
    block = str(rng.choice(row))
    place = places[block]
    on_top = place.p[2] + parts[block].size[2] / 2 + parts["mk1"].size[2] / 2
    rail_yaw = Footprint.of(place, parts[block].size).yaw
    step = Step("mk1", upright(float(place.p[0]), float(place.p[1]), float(on_top), rail_yaw + np.pi / 2), label)
    rail = next(r for r, items in rows.items() if block in items)
    after = max(k for k, s in enumerate(steps) if s.obj in rows[rail]) + 1
    at = int(rng.integers(after, len(steps) + 1))
    return steps[:at] + [step] + steps[at:]
