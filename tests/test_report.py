"""The HTML report: timeline, recognition against the labels, actions, tasks, programs, validation."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from demo2prog.build.manifest import load_manifest
from demo2prog.build.runner import BuildOptions, run_build
from demo2prog.report import ReportData, render

from conftest import ROOT

DUPLO = ROOT / "examples" / "duplo_tower"


def _png(path: Path) -> bytes:
    import cv2

    image = np.zeros((8, 12, 3), dtype=np.uint8)
    image[:, :6] = (0, 160, 0)
    cv2.imwrite(str(path), image)
    return path.read_bytes()


def test_report_of_a_hand_demonstration(compiled, tmp_path):
    data = ReportData.from_result("examples/control_cabinet/demo.mcap", "control-cabinet", compiled)
    html = render(data)
    assert html == render(data)  # deterministic
    assert "<svg" in html and "</svg>" in html
    assert html.count("<svg") == 1
    for action in compiled.actions.actions:
        assert f"<td>{action.action.id}</td>" in html and action.owl_class in html
    for task in compiled.tasks.tasks:
        assert f"<td>{task.id}</td>" in html
    for program in compiled.programs.programs:
        assert program.name in html
    assert "Recognition against the ground truth" in html and "F1@50" in html
    # Edit and F1 in the table are those of demo2prog eval.
    from demo2prog.evaluation import evaluate

    action_scores = evaluate(compiled)[0]
    assert f"{action_scores.edit:.2f}" in html
    assert "Not validated" in html
    assert str(ROOT) not in html and str(tmp_path) not in html


def test_report_shows_each_hands_grasp_probability_band(compiled):
    html = render(ReportData.from_result("examples/control_cabinet/demo.mcap", "control-cabinet", compiled))
    assert "p(grasp)" in html
    for hand in compiled.features.hands:
        for band in (f"grasp-probability-{hand.side}", f"grasp-shown-probability-{hand.side}"):
            drawn = re.search(rf'<g id="{band}">(.*?)</g>', html, re.S)
            assert drawn is not None and "<path" in drawn.group(1), band
        # the band's outline has a point per frame (step-wise: two), from 0 up to the top class's probability
        assert len(hand.top_probability()) == len(hand.t_ns) and hand.top_probability().min() > 0


def test_report_shows_a_validation_result(compiled, tmp_path):
    folder = tmp_path / "validation"
    folder.mkdir()
    tasks = [{"id": "t01", "ok": True}, {"id": "t02", "ok": False}]
    (folder / "report.json").write_text(json.dumps({"ok": False, "cycle_time": 12.5, "tasks": tasks, "limits": {"joint": "3"}}))
    (folder / "report.txt").write_text("t02: joint 3 beyond its limit\n")
    png = _png(folder / "keyframes.png")
    html = render(ReportData.from_result("demo.mcap", "cell", compiled), folder)
    assert "Not validated" not in html
    assert "12.5" in html and "2 entries, 1 not ok" in html and "t02: joint 3 beyond its limit" in html
    assert base64.b64encode(png).decode() in html
    assert re.search(r'class="bad">False<', html)


def test_report_command_on_a_taught_demonstration(tmp_path):
    out = tmp_path / "report.html"
    done = subprocess.run(
        [sys.executable, "-m", "demo2prog.cli", "report", str(DUPLO / "demo.mcap"), "--cell", str(DUPLO / "cell.yaml"), "-o", str(out)],
        capture_output=True, text=True,
    )
    assert done.returncode == 0, done.stderr
    html = out.read_text()
    assert "robot ur5e: speed" in html  # the TCP's speed stands in for a hand's
    assert "StackDuplo" in html


def test_report_command_bad_cell_is_one_line(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "demo2prog.cli", "report", str(DUPLO / "demo.mcap"), "--cell", str(tmp_path / "none.yaml"), "-o", str(tmp_path / "r.html")],
        capture_output=True, text=True,
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r.html").exists()


def test_build_report_keeps_a_current_validation(tmp_path):
    shutil.copy(DUPLO / "demo.mcap", tmp_path / "tower.mcap")
    shutil.copy(DUPLO / "cell.yaml", tmp_path / "cell.yaml")
    manifest = tmp_path / "demo2prog.toml"
    manifest.write_text('[build]\noutput = "out/{demo}"\n\n[[demo]]\nfile = "tower.mcap"\ncell = "cell.yaml"\n')
    first = run_build(load_manifest(str(manifest)), BuildOptions(report=True)).results[0]
    assert first.status == "built" and "report" in first.built
    out = Path(first.output)
    assert "Not validated" in (out / "report.html").read_text()
    # `demo2prog validate` writes its report into OUT/validation; the next build shows it.
    (out / "validation").mkdir()
    (out / "validation" / "report.json").write_text(json.dumps({"ok": True}))
    again = run_build(load_manifest(str(manifest)), BuildOptions(report=True)).results[0]
    assert again.built == ["report"]
    assert (out / "validation" / "report.json").is_file()
    assert "Not validated" not in (out / "report.html").read_text()
    # A changed program makes the validation stale: it is dropped.
    cell = tmp_path / "cell.yaml"
    cell.write_text(cell.read_text().replace("transfer: 0.25", "transfer: 0.3"))
    changed = run_build(load_manifest(str(manifest)), BuildOptions(report=True)).results[0]
    assert changed.status == "built"
    assert not (out / "validation").exists()
    assert "Not validated" in (out / "report.html").read_text()
