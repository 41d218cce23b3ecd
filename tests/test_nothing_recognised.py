"""A compile that recognises no action fails (exit 1) with one line saying what was seen,
and writes nothing: hands that move but never grasp, a taught robot whose gripper never
closes, and the same recording as a job of a build."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT

DEMO2PROG = [sys.executable, "-m", "demo2prog.cli"]
KITCHEN_CELL = ROOT / "examples" / "kitchen" / "cell.yaml"
DUPLO_CELL = ROOT / "examples" / "duplo_tower" / "cell.yaml"


def run(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([*DEMO2PROG, *args], cwd=cwd, capture_output=True, text=True)


def never_grasping(path: Path) -> Path:
    """The kitchen demonstration with the right hand open all along its path (it reaches
    for every object and grasps none) and every object left where it stood."""
    from demo2prog import handmodel
    from demo2prog.ir.geometry import quat_to_matrix
    from demo2prog.synth import SCENARIOS, generate, write_demonstration

    demo = generate(SCENARIOS["kitchen"](), 1)
    wrist = demo.paths["right"]
    open_hand = np.broadcast_to(handmodel.GRASP_SHAPES["NoGrasp"].angles(), wrist.angles.shape)
    local = handmodel.landmarks_local(open_hand, "right") * demo.hand_length
    landmarks = wrist.wrist_position[:, None] + np.einsum("nij,nkj->nki", quat_to_matrix(wrist.wrist_orientation), local)
    hands = [replace(h, landmarks=landmarks) if h.side == "right" else h for h in demo.hands]
    first = int(demo.hands[0].t_ns[0])
    write_demonstration(replace(demo, hands=hands, object_events=[e for e in demo.object_events if e.t_ns == first], labels=[]), path)
    return path


def _failure_line(done: subprocess.CompletedProcess) -> str:
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    return lines[0]


@pytest.fixture(scope="module")
def open_hands(tmp_path_factory) -> Path:
    return never_grasping(tmp_path_factory.mktemp("open") / "open.mcap")


def test_hands_that_move_but_never_grasp_fail_the_compile_saying_what_was_seen(open_hands, tmp_path):
    from demo2prog.frontend import read_recording

    out = tmp_path / "out"
    line = _failure_line(run("compile", str(open_hands), "--cell", str(KITCHEN_CELL), "-o", str(out)))
    recording = read_recording(str(open_hands))
    length = (recording.end_ns - recording.start_ns) / 1e9
    assert line.startswith(f"demo2prog: error: {open_hands}: no action recognised in the {length:.1f} s recording: ")
    for track in recording.hands:
        seen = re.search(rf"{track.side} hand in (\d+) of (\d+) frames \(NoGrasp (\d+)%[^)]*\), never closed", line)
        assert seen, line
        kept, total, open_share = map(int, seen.groups())
        assert (kept, total) == (int(np.count_nonzero(track.score >= 0.5)), len(track.t_ns))
        assert open_share >= 95
    tracked = [o for o in recording.objects if o.source != "cell"]
    assert f"{len(tracked)} objects tracked, none moved" in line
    assert not out.exists() and not list(tmp_path.glob(".out*"))


def test_eval_and_report_still_show_such_a_recording(open_hands, tmp_path):
    scored = run("eval", str(open_hands), "--cell", str(KITCHEN_CELL))
    assert scored.returncode == 0, scored.stderr
    assert [line.split()[:3] for line in scored.stdout.splitlines()[1:]] == [["action", "no", "labels"], ["primitive", "no", "labels"]]
    report = tmp_path / "report.html"
    assert run("report", str(open_hands), "--cell", str(KITCHEN_CELL), "-o", str(report)).returncode == 0
    assert "0 actions" in report.read_text()


def test_a_build_job_that_recognises_nothing_fails_the_same_way(open_hands, tmp_path):
    compiled = _failure_line(run("compile", str(open_hands), "--cell", str(KITCHEN_CELL), "-o", str(tmp_path / "direct")))
    (tmp_path / "demo2prog.toml").write_text(
        f'[build]\noutput = "out/{{demo}}"\ncache = "cache"\n\n[cells]\nkitchen = "{KITCHEN_CELL}"\n\n'
        f'[[demo]]\nfile = "{open_hands}"\ncell = "kitchen"\n',
        encoding="utf-8",
    )
    built = run("build", "--manifest", str(tmp_path / "demo2prog.toml"), "--json")
    assert built.returncode == 1, built.stderr
    error = compiled.removeprefix("demo2prog: error: ")
    assert f"demo2prog: error: open: {error}" in built.stderr.splitlines()
    assert not (tmp_path / "out" / "open").exists()
    again = run("build", "--manifest", str(tmp_path / "demo2prog.toml"))  # nothing cached makes it pass
    assert again.returncode == 1 and error in again.stderr


def test_a_taught_robot_whose_gripper_never_closes_fails_saying_what_it_did(tmp_path):
    from demo2prog.frontend import read_recording
    from demo2prog.synth.kinesthetic import KINESTHETIC_SCENARIOS, generate_kinesthetic, write_kinesthetic

    demo = generate_kinesthetic(KINESTHETIC_SCENARIOS["duplo-tower"](), 1)
    path = tmp_path / "taught.mcap"
    write_kinesthetic(replace(demo, gripper=[(t, "open", width) for t, _, width in demo.gripper]), path)
    out = tmp_path / "out"
    line = _failure_line(run("compile", str(path), "--cell", str(DUPLO_CELL), "-o", str(out)))
    recording = read_recording(str(path))
    length = (recording.end_ns - recording.start_ns) / 1e9
    assert f"{path}: no action recognised in the {length:.1f} s recording: robot 'ur5e' in {len(demo.t_ns)} joint-state frames" in line
    travelled = float(re.search(r"its TCP travelled ([\d.]+) m", line).group(1))
    assert travelled > 1.0  # it went to every brick and back
    assert "the gripper never closed" in line and f"{len(demo.scenario.objects)} objects tracked, none moved" in line
    assert not out.exists()


def test_what_was_seen_names_closings_on_nothing_and_objects_that_moved_by_themselves():
    from demo2prog.ir.features import Features, HandFeatures
    from demo2prog.ir.recording import ObjectTrack
    from demo2prog.segmentation import ObjectGeometry, SegmentationOptions, segment
    from demo2prog.segmentation.observed import observed

    n = 90  # 3 s at 30 fps: the hand closes twice in the air, 30 cm from the only object
    t = (np.arange(n) * 1e9 / 30).astype(np.int64)
    grasp = np.zeros(n, dtype=np.int64)
    grasp[20:50] = grasp[60:75] = 1
    palm = np.tile([0.3, 0.0, 0.2], (n, 1))
    hand = HandFeatures("right", t, palm, np.tile([0, 0, 0, 1.0], (n, 1)), np.zeros(n), palm, grasp, np.full(n, -1), frames_total=100)
    rolling = ObjectTrack("ball", "Part", t, np.stack([np.linspace(0, 0.1, n), np.zeros(n), np.zeros(n)], axis=1), np.tile([0, 0, 0, 1.0], (n, 1)))
    fixture = ObjectTrack("rail", "Rail", t[:1], [[0.5, 0, 0]], [[0, 0, 0, 1.0]], source="cell")
    features = Features("x", 0, int(t[-1]), ["NoGrasp", "Tripod"], [False, True], ["ball", "rail"], [hand], [rolling, fixture])
    segments = segment(features, {"ball": ObjectGeometry((0.04, 0.04, 0.04), None)})
    assert not segments.actions
    seen = observed(features, segments, SegmentationOptions().moved_distance)
    shares = f"NoGrasp {np.mean(grasp == 0):.0%}, Tripod {np.mean(grasp == 1):.0%}"
    assert seen.startswith(f"right hand in {n} of 100 frames ({shares}), closed 2 times; 1 object tracked, 1 moved (ball); ")
    assert seen.endswith(f"{segments.warnings[0]} (and {len(segments.warnings) - 1} more)") and len(segments.warnings) == 2
