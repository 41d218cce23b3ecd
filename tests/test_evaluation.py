"""Edit score and F1@k on hand-computed cases (definitions of Lea et al.)."""

from __future__ import annotations

import pytest

from demo2prog.evaluation import Segment as S
from demo2prog.evaluation import edit_score, f1_at, overlap_counts, score_level


def test_identical_sequences_score_perfectly():
    truth = [S("a", 0, 10), S("b", 12, 20)]
    assert edit_score(truth, truth) == 100.0
    assert all(f1_at(truth, truth, k) == 1.0 for k in (10, 25, 50))


def test_edit_counts_insertions_deletions_substitutions():
    truth = [S("a", 0, 1), S("b", 2, 3), S("c", 4, 5)]
    # one substitution (b -> x): 1 - 1/3
    assert edit_score([S("a", 0, 1), S("x", 2, 3), S("c", 4, 5)], truth) == pytest.approx(100 * (1 - 1 / 3))
    # one insertion: distance 1 over max(4, 3)
    assert edit_score([S("a", 0, 1), S("a", 1.5, 1.8), S("b", 2, 3), S("c", 4, 5)], truth) == pytest.approx(75.0)
    # one deletion: distance 1 over 3
    assert edit_score([S("a", 0, 1), S("c", 4, 5)], truth) == pytest.approx(100 * (2 / 3))
    # order matters, timing does not
    assert edit_score([S("a", 0, 9), S("b", 9, 9.5), S("c", 9.5, 10)], truth) == 100.0


def test_f1_thresholds_on_a_shifted_segment():
    truth = [S("a", 0, 10)]
    shifted = [S("a", 6, 16)]  # intersection 4, union 16: IoU 0.25
    assert f1_at(shifted, truth, 10) == 1.0
    assert f1_at(shifted, truth, 25) == 1.0
    assert f1_at(shifted, truth, 50) == 0.0  # then 1 FP and 1 FN: F1 = 0


def test_f1_duplicate_detections_and_wrong_labels():
    truth = [S("a", 0, 10), S("b", 20, 30)]
    predicted = [S("a", 0, 4), S("a", 5, 10), S("c", 20, 30)]
    counts = overlap_counts(predicted, truth, 10)
    # first "a" (IoU 0.4) matches; second "a" (IoU 0.5) finds its best match taken: FP; "c": FP
    assert (counts.true_positives, counts.false_positives, counts.false_negatives) == (1, 2, 1)
    precision, recall = 1 / 3, 1 / 2
    assert counts.f1 == pytest.approx(2 * precision * recall / (precision + recall))  # 0.4


def test_levels_sum_counts_over_hands_and_average_edit():
    truth = {"left": [S("a", 0, 10)], "right": [S("b", 0, 10), S("c", 10, 20)]}
    predicted = {"left": [S("a", 0, 10)], "right": [S("b", 0, 10)]}
    scores = score_level("action", predicted, truth)
    assert scores.edit == pytest.approx((100 + 50) / 2)
    # TP 2, FP 0, FN 1 -> P 1, R 2/3, F1 0.8
    assert scores.f1[50] == pytest.approx(0.8)
    assert scores.per_hand["right"]["truth"] == 2


def test_bundled_example_meets_the_action_level_targets(compiled):
    from demo2prog.evaluation import evaluate

    action, primitive = evaluate(compiled)
    assert action.edit >= 98 and action.f1[50] >= 0.90
    assert primitive.truth > action.truth


def test_a_level_without_labels_has_no_scores_not_a_perfect_one():
    scores = score_level("primitive", {"right": [S("Grasp", 0, 1), S("Move", 1, 2)]}, {})
    assert (scores.edit, scores.f1, scores.labelled) == (None, {10: None, 25: None, 50: None}, False)
    assert (scores.predicted, scores.truth) == (2, 0)
    nothing = score_level("action", {}, {})
    assert nothing.edit is None and not nothing.labelled


def test_the_bundled_example_with_action_labels_only(compiled):
    from dataclasses import replace

    from demo2prog.evaluation import evaluate

    actions_only = [label for label in compiled.recording.labels if label.level == "action"]
    action, primitive = evaluate(replace(compiled, recording=replace(compiled.recording, labels=actions_only)))
    full_action, _ = evaluate(compiled)
    assert (action.edit, action.f1) == (full_action.edit, full_action.f1)
    assert primitive.edit is None and primitive.f1[50] is None and primitive.truth == 0


def _kitchen_labelled_at(level: str, path) -> tuple[str, int]:
    """The kitchen demonstration with its labels at one level only; how many it has."""
    from dataclasses import replace

    from demo2prog.synth import SCENARIOS, generate, write_demonstration

    demo = generate(SCENARIOS["kitchen"](), 1)
    labels = [label for label in demo.labels if label.level == level]
    write_demonstration(replace(demo, labels=labels), path)
    return str(path), len(labels)


def _eval(*args: str):
    import subprocess
    import sys

    from conftest import ROOT

    cell = ROOT / "examples" / "kitchen" / "cell.yaml"
    return subprocess.run([sys.executable, "-m", "demo2prog.cli", "eval", *args, "--cell", str(cell)], cwd=ROOT, capture_output=True, text=True)


def test_eval_says_no_labels_for_a_level_without_them(tmp_path):
    import json

    demo, labels = _kitchen_labelled_at("action", tmp_path / "actions.mcap")
    text = _eval(demo, "--min-edit", "50")
    assert text.returncode == 0, text.stderr
    action, primitive = text.stdout.splitlines()[1:]
    assert float(action.split()[1]) >= 98 and int(action.split()[-1]) == labels
    assert primitive.split()[:3] == ["primitive", "no", "labels"] and int(primitive.split()[-1]) == 0
    scores = {s["level"]: s for s in json.loads(_eval(demo, "--json").stdout)}
    assert scores["action"]["f1@50"] >= 0.9 and scores["action"]["truth"] == labels
    assert [scores["primitive"][k] for k in ("edit", "f1@10", "f1@25", "f1@50", "truth")] == [None, None, None, None, 0]


def test_thresholds_on_a_level_without_labels_fail(tmp_path):
    demo, _ = _kitchen_labelled_at("primitive", tmp_path / "primitives.mcap")
    done = _eval(demo, "--min-edit", "50")
    assert done.returncode == 1
    assert "the action level has no labels: --min-edit/--min-f1 cannot be met" in done.stderr
    assert done.stdout.splitlines()[1].split()[:3] == ["action", "no", "labels"]


def test_recognition_alone_scores_as_the_whole_compile(compiled):
    """`eval` stops after classifying the actions (pipeline.recognise): the same actions
    and scores as the full compile, which goes on to tasks and programs."""
    from demo2prog.evaluation import evaluate
    from demo2prog.pipeline import recognise

    from conftest import CELL, DEMO

    recognised = recognise(str(DEMO), str(CELL))
    assert [(a.owl_class, a.action.start_ns, a.action.end_ns) for a in recognised.actions.actions] == [
        (a.owl_class, a.action.start_ns, a.action.end_ns) for a in compiled.actions.actions
    ]
    assert [(s.level, s.edit, s.f1) for s in evaluate(recognised)] == [(s.level, s.edit, s.f1) for s in evaluate(compiled)]
