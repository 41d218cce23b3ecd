"""The real clip's ground truth and cell (benchmarks/real_video/, issue 17): they load, agree
with each other and fit the clip (read from ../shared/real-video/ when it is there)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demo2prog.cell import load_cell
from demo2prog.ir.recording import Recording
from demo2prog.labels import read_labels_file

from conftest import ROOT

BENCHMARK = ROOT / "benchmarks" / "real_video"
CELL = BENCHMARK / "primitive_actions.cell.yaml"
LABELS = BENCHMARK / "primitive_actions.labels.json"
CLIP = ROOT.parent / "shared" / "real-video" / "PrimitiveActions.mp4"
PRIMITIVES = {"Idle", "Grasp", "Move", "Hold", "Release"}  # segmentation.md's state machine


def _entries(level: str, hand: str):
    return sorted((e for e in read_labels_file(str(LABELS)).entries if e.level == level and e.hand == hand), key=lambda e: e.start_s)


def test_the_cell_loads_with_the_mat_as_its_table_and_the_objects_on_it():
    from demo2prog.kb import KnowledgeBase, OntologySource

    cell = load_cell(str(CELL))
    objects = {o.id: o for o in cell.objects}
    assert cell.table.id == "mat" and objects["mat"].owl_class == "Table"
    mat = cell.spec_for("mat", ["Table"]).size
    assert mat == pytest.approx((0.80, 0.40, 0.004))
    kb = KnowledgeBase([OntologySource(path, "cell.yaml") for path in cell.ontologies])
    for name, owl_class in (("mug", "Mug"), ("bowl", "Bowl")):
        assert objects[name].owl_class == owl_class and kb.is_subclass(owl_class, "PhysicalObject")
        size = np.array(cell.spec_for(name, [owl_class]).size)
        position = np.array(objects[name].pose.p)
        assert position[2] - size[2] / 2 == pytest.approx(cell.table.height)  # standing on the mat
        assert (np.abs(position[:2]) + size[:2] / 2 <= np.array(mat[:2]) / 2).all()  # inside its edges
    robot = cell.robots[0]
    low, high = np.array(robot.limits.workspace_min), np.array(robot.limits.workspace_max)
    assert all((low <= objects[n].pose.p).all() and (objects[n].pose.p <= high).all() for n in ("mug", "bowl"))


def test_the_robot_reaches_the_mug_where_it_stands_and_over_the_bowl():
    from demo2prog.ir.geometry import Pose
    from demo2prog.robots import load_robot
    from demo2prog.robots.ik import unreachable_reason

    cell = load_cell(str(CELL))
    robot, gripper = cell.robots[0], cell.end_effectors[0]
    objects = {o.id: o for o in cell.objects}
    grasp = cell.spec_for("mug", ["Mug"]).grasp
    assert grasp.width <= gripper.max_width
    model = load_robot(str(robot.urdf))
    bowl = objects["bowl"].pose
    over_bowl = Pose((bowl.p[0], bowl.p[1], bowl.p[2] + 0.15), objects["mug"].pose.orientation)
    for mug in (objects["mug"].pose, over_bowl):
        tcp = mug.compose(grasp.offset)
        for stand_off in (0.0, grasp.approach):
            target = tcp.compose(Pose((0.0, 0.0, -stand_off)))
            flange = robot.base.inverse().compose(target).compose(gripper.tcp.inverse())
            assert unreachable_reason(model, flange) is None


def test_the_labels_tile_the_clip_per_hand_and_the_action_spans_the_grasp_episode():
    fps = 30.0
    for hand in ("left", "right"):
        primitives = _entries("primitive", hand)
        assert {e.label for e in primitives} <= PRIMITIVES
        assert primitives[0].start_s == 0.0
        for before, after in zip(primitives, primitives[1:]):  # each label begins the frame after the last one ends
            assert after.start_s == pytest.approx(before.end_s + 1 / fps, abs=1e-3)
        assert primitives[-1].end_s == pytest.approx(389 / fps, abs=1e-3)
    assert {e.label for e in _entries("primitive", "left")} == {"Idle"} and not _entries("action", "left")
    (action,) = _entries("action", "right")
    held = [e for e in _entries("primitive", "right") if e.label != "Idle"]
    assert (held[0].label, held[-1].label) == ("Grasp", "Release")
    assert (action.start_s, action.end_s) == (held[0].start_s, held[-1].end_s)


@pytest.mark.skipif(not CLIP.is_file(), reason="the real clips are not in ../shared/real-video/")
def test_the_labels_fit_the_clip():
    import cv2

    capture = cv2.VideoCapture(str(CLIP))
    frames, fps = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), capture.get(cv2.CAP_PROP_FPS)
    stamps = []
    while True:
        ok = capture.grab()
        if not ok:
            break
        stamps.append(capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0)
    capture.release()
    assert len(stamps) == frames and fps == pytest.approx(30.0)
    last = (frames - 1) / fps
    clip = Recording(Path(CLIP).name, "world", "", 0, int(round(last * 1e9)))
    labels = read_labels_file(str(LABELS)).labels(clip)  # refuses a label past the clip's end
    assert max(label.end_ns for label in labels) == pytest.approx(last * 1e9, abs=1e6)
    for entry in read_labels_file(str(LABELS)).entries:  # every boundary falls on a frame
        for t in (entry.start_s, entry.end_s):
            assert abs(t * fps - round(t * fps)) < 0.05


def test_the_camera_file_is_what_calibrate_writes_from_the_mat_corners(tmp_path):
    """primitive_actions.camera.yaml is current: `demo2prog calibrate --points` on the clip with
    the points file writes it byte for byte; the camera it gives looks at the mat from the
    robot's side, above it, and reprojects the corners within 10 px."""
    import subprocess
    import sys

    from demo2prog.calibration import load_camera_calibration, load_points

    if not CLIP.is_file():
        pytest.skip(f"{CLIP} is not there")
    out = tmp_path / "camera.yaml"
    command = ["calibrate", str(CLIP), "--points", str(BENCHMARK / "primitive_actions.points.yaml"), "--max-rms", "10", "-o", str(out)]
    done = subprocess.run([sys.executable, "-m", "demo2prog.cli", *command], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == (BENCHMARK / "primitive_actions.camera.yaml").read_bytes()
    camera, points = load_camera_calibration(str(out)), load_points(str(BENCHMARK / "primitive_actions.points.yaml"))
    world_camera = camera.pose.matrix()
    in_camera = (points.world - world_camera[:3, 3]) @ world_camera[:3, :3]
    pixels = (camera.intrinsics @ in_camera.T).T
    assert np.linalg.norm(pixels[:, :2] / pixels[:, 2:] - points.pixels, axis=1).max() < 10.0
    x, y, z = camera.pose.position
    assert z > 0.3 and y < -0.2 and abs(x) < 0.2  # above the mat, on its near side
    axis = world_camera[:3, 2]
    hit = world_camera[:3, 3] + axis * (-z / axis[2])  # where the optical axis meets the mat's plane
    assert abs(hit[0]) < 0.4 and abs(hit[1]) < 0.2


# ------------------------------------------------------------------ the cell without the mug's pose

MARKERLESS = BENCHMARK / "primitive_actions.markerless.cell.yaml"
README_MUG = (-0.18, -0.07)  # README.md, "Cell": where the mug stands in the first frame


def test_the_markerless_cell_declares_the_mug_for_the_hand_and_the_bowl_as_an_everyday_container():
    from demo2prog.perception.appearance import appearance_targets
    from demo2prog.perception.objects_from_hand import declared_parts
    from demo2prog.pipeline import CompileOptions, _knowledge_base

    cell = load_cell(str(MARKERLESS))
    assert [path.name for path in cell.ontologies] == ["everyday.owl"]  # tableware.owl's Mug and Bowl would clash with everyday's
    kb = _knowledge_base(str(CLIP), cell, CompileOptions())
    try:
        assert [p.id for p in declared_parts(cell, set(), kb.ancestors, {})] == ["mug1"]
        assert kb.is_subclass("Bowl", "Container") and kb.is_subclass("Mug", "Container")
        assert "Pour" in cell.end_effectors[0].skills
        bowl = cell.object("bowl1")
        assert bowl.pose is not None and bowl.pose.p[2] - cell.spec_for("bowl1", ["Bowl"]).size[2] / 2 == pytest.approx(cell.table.height)
        assert [t.object_id for t in appearance_targets(cell, kb.ancestors)] == ["mug1", "bowl1"]
    finally:
        kb.close()


@pytest.mark.skipif(not CLIP.is_file(), reason="the real clips are not next to the repository (../shared/real-video/)")
def test_the_compile_finds_the_mug_in_the_clip_with_the_hands_stages_camera():
    """The appearance stage as a compile runs it on the clip (after the hands stage, with its
    camera): the blue mug is seen in most frames, where the README places it at the start,
    and at the end 0.5-3 cm to the left of there (the README: put down 1-2 cm left)."""
    from demo2prog import pipeline
    from demo2prog.perception.hands.models import missing_files

    if missing_files():
        pytest.skip("the hand models are not installed")
    cell = load_cell(str(MARKERLESS))
    options = pipeline.CompileOptions()
    kb = pipeline._knowledge_base(str(CLIP), cell, options)
    try:
        recording = pipeline.read_stage(str(CLIP), cell, options)
        estimated = pipeline.hands_stage(str(CLIP), recording, cell, options)
        pipeline.with_estimated_hands(recording, estimated)
        sighted = pipeline.appearance_stage(str(CLIP), recording, cell, pipeline.taxonomy_stage(str(CLIP), recording, cell, kb), estimated, options)
    finally:
        kb.close()
    (note,) = sighted.notes
    assert list(sighted.sightings) == ["mug1"] and not sighted.warnings, note
    mug = sighted.sightings["mug1"]
    assert len(mug) > 300 and note.startswith(f"mug1: found in {len(mug)} of 390 frames by its colour hsv [100, 45, 40, 120, 255, 255]")
    start, end = mug.median_between(0, 900_000_000), mug.median_between(12_000_000_000, 13_000_000_000)
    assert np.linalg.norm(start[:2] - README_MUG) < 0.03
    assert -0.03 < end[0] - start[0] < -0.005 and abs(end[1] - start[1]) < 0.01
