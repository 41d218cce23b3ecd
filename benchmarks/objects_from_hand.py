"""Parts found by the hand (docs/perception.md, "Objects found by the hand") against the
generator's truth, and the tasks compiled from them against those compiled from tracks.

Per seed, a random layout (`demo2prog synth SCENARIO --layout random --seed N`) is written
with its object poses and without those of the parts, and a variant of the example's cell
declares the fixtures at their layout poses and the parts without a pose, in the order the
operator first takes them (tests/untracked_parts.py):

- kitchen: nothing tracked (`--objects-on none`); the four parts (teabag, milk lid,
  sponge, spoon) compile with `--assume-order` (without it the first grasp could be any
  of three parts no grasp type tells apart: a located error);
- control-cabinet: the terminal blocks, end bracket and marker strip untracked (the
  screwdriver stays tracked: the cell says nothing of how a hand holds it); alike blocks
  are ambiguous to the hand alone (a located error, counted), so they compile with
  sightings, as perception/appearance.py gives them, here made from the generator's truth
  at 3 images a second with 3 mm of noise;
- lid-box: the toy blocks and cups untracked (the lid, carried by both hands, stays
  tracked), in RGB-D images rendered at 3 a second (synth --render), each part in a
  colour of its own that the cell gives as its appearance: the sightings are the
  compile's own (the appearance stage, perception/appearance.py). To the hand alone the
  first grasp could be any of them (no grasp type tells a block from a cup: a located
  error, counted).

Per part: the position error (mm) of its inferred start pose (before its first grasp) and
end pose (after its last release) against where the generator put it, horizontal and
vertical, and the yaw error (degrees, modulo the turn that holds the part's box alike).
Per seed: whether the untracked compile gives the same tasks (action classes, objects,
order) as the tracked one and how far apart their pick and place positions lie; with
`--lower`, whether the inferred tasks also lower into programs. Prints the tables.

    .venv/bin/python benchmarks/objects_from_hand.py [--seeds 20] [--first-seed 1] [--scenario kitchen ...] [--lower] [--keep DIR]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from synthetic_objects import GREEN, GREEN_HSV, MAGENTA, MAGENTA_HSV, RED, RED_HSV, YELLOW, YELLOW_HSV  # noqa: E402
from untracked_parts import UntrackedCase, planned, sightings_from_truth, untracked_case, with_appearances  # noqa: E402

from demo2prog.diagnostics import DemoError  # noqa: E402
from demo2prog.ir.geometry import Pose, yaw_of  # noqa: E402
from demo2prog.perception.objects_from_hand import INFERRED_FROM_HAND  # noqa: E402
from demo2prog.pipeline import CompileOptions, compile_demo  # noqa: E402
from demo2prog.synth.layouts import draw_layout  # noqa: E402

RIGHT_PART_MM = 20.0  # lid-box: a part found within this of its own start is nearer it than any other (their footprints, 4 cm or more across, do not overlap)
SCENARIOS = ("kitchen", "control-cabinet", "lid-box")
TRACKED_TOOLS = {"sd1"}  # control-cabinet: the screwdriver keeps its track
TRACKED_TOGETHER = {"lid1"}  # lid-box: two hands carrying one part together is not found (docs/perception.md)
COLOURS = [(RED, RED_HSV), (GREEN, GREEN_HSV), (YELLOW, YELLOW_HSV), (MAGENTA, MAGENTA_HSV)]  # lid-box: a part's, in the order taken


@dataclass
class PartError:
    part: str
    horizontal: tuple[float, float]  # mm, start and end
    vertical: tuple[float, float]
    yaw: tuple[float, float]  # degrees


@dataclass
class SeedResult:
    seed: int
    parts: list[PartError] = field(default_factory=list)
    same_tasks: bool | None = None
    task_offsets: list[float] = field(default_factory=list)  # mm between the two compiles' pick and place positions
    refused: str = ""  # the untracked compile refused before the tasks
    hand_alone: str = ""  # control-cabinet: what the hand alone made of it (the located error)
    lowered: str | None = None  # with --lower: "" if the inferred tasks lowered into programs, else why not


def pose_error(found: Pose, truth: Pose, size: tuple[float, float, float]) -> tuple[float, float, float]:
    """Horizontal and vertical distance (mm) and yaw difference (degrees) modulo the turn
    that holds the part's box alike (a half turn; a quarter for a square footprint)."""
    d = (found.p - truth.p) * 1000
    alike = 90.0 if abs(size[0] - size[1]) < 1e-3 else 180.0
    turn = np.degrees(yaw_of(found.q) - yaw_of(truth.q))
    return float(np.hypot(d[0], d[1])), float(abs(d[2])), float(abs((turn + alike / 2) % alike - alike / 2))


def case_for(scenario: str, seed: int, folder: Path) -> tuple[UntrackedCase, Path]:
    """The case, and the cell its parts are found with (lid-box: with their appearances)."""
    if scenario == "kitchen":
        case = untracked_case(scenario, seed, folder)
        return case, case.cell
    moved = list(dict.fromkeys(step.obj for step in draw_layout(scenario, seed).scenario.steps))
    if scenario == "lid-box":
        moved = [part for part in moved if part not in TRACKED_TOGETHER]
        if len(moved) > len(COLOURS):
            raise SystemExit(f"lid-box seed {seed}: {len(moved)} parts to colour, colours for {len(COLOURS)}")
        colours = dict(zip(moved, COLOURS))
        case = untracked_case(scenario, seed, folder, only=set(moved), colours={part: rgba for part, (rgba, _) in colours.items()})
        return case, with_appearances(case, {part: hsv for part, (_, hsv) in colours.items()})
    case = untracked_case(scenario, seed, folder, only=set(moved) - TRACKED_TOOLS)
    return case, case.cell


def run_seed(scenario: str, case: UntrackedCase, cell: Path, lower: bool) -> SeedResult:
    result = SeedResult(case.seed)
    options, sightings = CompileOptions(assume_order=True), None
    if scenario != "kitchen":
        options = CompileOptions()
        sightings = sightings_from_truth(case.tracked, case.parts, case.seed) if scenario == "control-cabinet" else None
        try:
            planned(case.untracked, case.cell)
        except DemoError as error:
            result.hand_alone = error.message
    try:
        found = planned(case.untracked, cell, options, sightings)
    except DemoError as error:
        result.refused = str(error)
        return result
    tracked = planned(case.tracked, case.example_cell)
    tracks = {o.id: o for o in found.recording.objects if o.source == INFERRED_FROM_HAND}
    for part in case.parts:
        track = tracks[part]
        start = pose_error(Pose.from_arrays(track.position[0], track.orientation[0]), case.start[part], case.sizes[part])
        end = pose_error(Pose.from_arrays(track.position[-1], track.orientation[-1]), case.end[part], case.sizes[part])
        result.parts.append(PartError(part, (start[0], end[0]), (start[1], end[1]), (start[2], end[2])))
    result.same_tasks = _signature(found.tasks) == _signature(tracked.tasks)
    if result.same_tasks:
        for a, b in zip(found.tasks, tracked.tasks):
            result.task_offsets += [float(np.linalg.norm(a.pick_pose.p - b.pick_pose.p) * 1000), float(np.linalg.norm(a.place_pose.p - b.place_pose.p) * 1000)]
    if lower and sightings is None:  # compile_demo takes the images' sightings, not the generator's
        try:
            target = "rapid" if scenario == "lid-box" else "urscript"  # the lid-box cell's arms are ABB's
            compile_demo(str(case.untracked), str(cell), CompileOptions(targets=(target,), assume_order=scenario == "kitchen"))
            result.lowered = ""
        except DemoError as error:
            result.lowered = str(error)
    return result


def _signature(tasks) -> list[tuple]:
    return [(t.action_class, tuple((p.name, p.value) for p in t.parameters)) for t in tasks]


def _class_of(part: str) -> str:
    """tb3 -> tb: the rows of alike parts go together."""
    return part.rstrip("0123456789")


def report(scenario: str, results: list[SeedResult]) -> None:
    compiled = [r for r in results if not r.refused]
    print(f"\n{scenario}, {len(results)} seeds; tasks from the inferred poses: {len(compiled)}")
    if scenario != "kitchen":
        refused = sum(1 for r in results if r.hand_alone)
        print(f"the hand alone (no sightings): a located error in {refused} of {len(results)} (parts nothing else tells apart)")
    if scenario == "lid-box":
        right = [r for r in compiled if all(p.horizontal[0] <= RIGHT_PART_MM for p in r.parts)]
        print(f"every part the right one (each start within {RIGHT_PART_MM:.0f} mm of its own): {len(right)} of {len(results)}")
    print(f"{'part':10s} {'n':>4s} | {'start xy mm':>18s} | {'end xy mm':>18s} | {'start z':>8s} {'end z':>8s} | {'yaw deg (start, end)':>22s}")
    print(f"{'':10s} {'':>4s} | {'median':>8s} {'max':>9s} | {'median':>8s} {'max':>9s} | {'max':>8s} {'max':>8s} | {'median':>10s} {'max':>11s}")
    for group in sorted({_class_of(p.part) for r in compiled for p in r.parts}):
        rows = [p for r in compiled for p in r.parts if _class_of(p.part) == group]
        label = f"{group}*" if len({p.part for p in rows}) > 1 else rows[0].part
        start_xy, end_xy = np.array([p.horizontal[0] for p in rows]), np.array([p.horizontal[1] for p in rows])
        start_z, end_z = max(p.vertical[0] for p in rows), max(p.vertical[1] for p in rows)
        yaw = np.array([p.yaw for p in rows]).ravel()
        print(
            f"{label:10s} {len(rows):4d} | {np.median(start_xy):8.1f} {start_xy.max():9.1f} | {np.median(end_xy):8.1f} {end_xy.max():9.1f} |"
            f" {start_z:8.1f} {end_z:8.1f} | {np.median(yaw):10.1f} {yaw.max():11.1f}"
        )
    same = [r for r in compiled if r.same_tasks]
    offsets = np.array([o for r in same for o in r.task_offsets])
    print(f"same tasks (classes, objects, order) as from the tracks: {len(same)} of {len(compiled)}")
    if len(offsets):
        print(f"pick and place positions apart: median {np.median(offsets):.1f} mm, 95 % {np.percentile(offsets, 95):.1f} mm, max {offsets.max():.1f} mm")
    for r in results:
        if r.refused:
            print(f"  seed {r.seed} refused: {r.refused}")
        elif not r.same_tasks:
            print(f"  seed {r.seed}: the tasks differ")
    lowered = [r for r in compiled if r.lowered is not None]
    if lowered:
        print(f"lowered into programs from the inferred poses: {sum(1 for r in lowered if not r.lowered)} of {len(lowered)}")
        for r in lowered:
            if r.lowered:
                print(f"  seed {r.seed}: {r.lowered}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--scenario", action="append", choices=SCENARIOS)
    parser.add_argument("--lower", action="store_true", help="kitchen, lid-box: also compile the inferred tasks into programs (lowering's checks)")
    parser.add_argument("--keep", help="keep the recordings and cells in this folder")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="demo2prog-objects-from-hand-") as scratch:
        folder = Path(args.keep or scratch)
        for scenario in args.scenario or SCENARIOS:
            results = []
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                results.append(run_seed(scenario, *case_for(scenario, seed, folder / scenario / str(seed)), args.lower))
                print(f"{scenario} seed {seed} done", file=sys.stderr)
            report(scenario, results)


if __name__ == "__main__":
    main()
