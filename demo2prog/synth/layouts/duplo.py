"""A random Duplo-tower layout for lead-through teaching.

Drawn: where the brick tray and the base plate stand and how they are turned, how many
bricks are stacked (3-6) and of which kind (2x2 or 2x4), where each lies in the tray and
how it is turned, where on the plate the tower stands, and how each brick sits on the one
below it: along or across the plate's studs, shifted by whole studs, always on at least
one stud of the brick below. The bricks are stacked in an order of their own, not the
order of their names.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from demo2prog.ir.geometry import Pose
from demo2prog.synth.kinesthetic import BRICK_HEIGHT, OPEN_WIDTH, KinestheticScenario, duplo_tower
from demo2prog.synth.layouts.placement import FINGER_ROOM, TRIES, Crowded, Footprint, Surface, example_work_area, retry
from demo2prog.synth.scenarios import SceneObject

STUD_PITCH = 0.016  # m between Duplo studs
FIXTURE_YAW_DEG = 20.0
TRAY_RIM = 0.005  # m
KIND_SHARE_2X4 = 0.4
MOST_BRICKS = 6  # stacked, on the one that stands on the plate from the start


def random_duplo_tower(rng: np.random.Generator) -> KinestheticScenario:
    return retry(rng, lambda r: _draw(r, duplo_tower()), "duplo-tower")


def _draw(rng: np.random.Generator, example: KinestheticScenario) -> KinestheticScenario:
    parts = {o.id: o for o in example.objects}
    kinds = {o.owl_class: o for o in example.objects if o.id.startswith("b")}
    label = example.stacks[0][2]
    table = Surface(example_work_area(example.objects, [(brick, place) for brick, place, _ in example.stacks]))
    plate_top = parts["plate1"].size[2]
    plate = table.place(rng, parts["plate1"].size, (-FIXTURE_YAW_DEG, FIXTURE_YAW_DEG), height=plate_top + (MOST_BRICKS + 1) * BRICK_HEIGHT)
    tray = table.place(rng, parts["tray1"].size, (-FIXTURE_YAW_DEG, FIXTURE_YAW_DEG), height=parts["tray1"].size[2] + BRICK_HEIGHT)
    count = int(rng.integers(3, MOST_BRICKS + 1))
    bricks = [_brick(rng, kinds, f"b{k}") for k in range(count + 1)]  # b0 stands on the plate from the start
    stacked = [bricks[0]] + [bricks[int(k)] for k in rng.permutation(np.arange(1, count + 1))]  # bottom to top
    tower = _tower(rng, plate, stacked, plate_top)
    in_tray = Surface(tray, inset=TRAY_RIM)
    poses = {"tray1": tray.pose(parts["tray1"].pose.p[2]), "plate1": plate.pose(parts["plate1"].pose.p[2]), "b0": tower[0]}
    for brick in bricks[1:]:
        poses[brick.id] = _half_turned(in_tray.place(rng, brick.size, (-90.0, 90.0), room=(0.0, _open_fingers(brick)))).pose(parts["b1"].pose.p[2])
    objects = [dataclasses.replace(o, pose=poses[o.id]) for o in (parts["tray1"], parts["plate1"], *bricks)]
    stacks = [(brick.id, pose, label) for brick, pose in zip(stacked[1:], tower[1:])]
    return dataclasses.replace(example, objects=objects, stacks=stacks)


def _open_fingers(brick: SceneObject) -> float:
    """Room (m) beside a brick's long sides for the gripper led onto it open: it closes
    across the brick (along its y), from OPEN_WIDTH."""
    return (OPEN_WIDTH - brick.size[1]) / 2 + FINGER_ROOM


def _brick(rng: np.random.Generator, kinds: dict[str, SceneObject], brick_id: str) -> SceneObject:
    kind = "Duplo2x4" if rng.random() < KIND_SHARE_2X4 else "Duplo2x2"
    return dataclasses.replace(kinds[kind], id=brick_id)


def _half_turned(footprint: Footprint) -> Footprint:
    """The same rectangle with its yaw in [90, 270) degrees. A brick looks the same turned
    by half a turn; told this way, the gripper that takes it across (kinesthetic.py,
    brick yaw + 90 degrees) stays within a quarter turn of its yaw at home (-90 degrees),
    as a person leading the arm keeps its wrist, instead of winding it up brick by brick."""
    turned = float(footprint.yaw % np.pi)
    return dataclasses.replace(footprint, yaw=turned if turned >= np.pi / 2 else turned + np.pi)


def _tower(rng: np.random.Generator, plate: Footprint, stacked: list[SceneObject], plate_top: float) -> list[Pose]:
    """Each level's brick on the plate's stud grid, along or across it, inside the plate,
    and (above the first) on at least one stud of the brick below."""
    below: tuple[float, float, float, float] | None = None  # u, v, half u, half v in the plate frame
    poses = []
    for level, brick in enumerate(stacked):
        below = _on_studs(rng, plate, brick.size, below)
        u, v, half_u, _ = below
        x, y = plate.point(u, v)
        across = half_u != brick.size[0] / 2
        footprint = _half_turned(Footprint(float(x), float(y), brick.size[0] / 2, brick.size[1] / 2, plate.yaw + (np.pi / 2 if across else 0.0)))
        poses.append(footprint.pose(plate_top + BRICK_HEIGHT / 2 + level * BRICK_HEIGHT))
    return poses


def _on_studs(rng: np.random.Generator, plate: Footprint, size: tuple[float, ...], below: tuple[float, float, float, float] | None) -> tuple[float, float, float, float]:
    for _ in range(TRIES):
        half_u, half_v = (size[0] / 2, size[1] / 2) if rng.random() < 0.5 else (size[1] / 2, size[0] / 2)
        if below is None:
            u, v = (STUD_PITCH * rng.integers(-6, 7, 2)).tolist()
        else:
            u, v = (np.array(below[:2]) + STUD_PITCH * rng.integers(-3, 4, 2)).tolist()
        inside = abs(u) + half_u <= plate.half_x + 1e-9 and abs(v) + half_v <= plate.half_y + 1e-9
        if inside and (below is None or _engaged((u, v, half_u, half_v), below)):
            return u, v, half_u, half_v
    raise Crowded("no place on the studs for the next brick")


def _engaged(upper: tuple[float, float, float, float], lower: tuple[float, float, float, float]) -> bool:
    """The upper brick covers at least one stud of the lower one."""
    for axis in (0, 1):
        studs = round(2 * lower[2 + axis] / STUD_PITCH)
        positions = lower[axis] + STUD_PITCH * (np.arange(studs) - (studs - 1) / 2)
        if not np.any(np.abs(positions - upper[axis]) < upper[2 + axis]):
            return False
    return True
