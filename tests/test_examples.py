"""Every bundled example: current, recognised as labelled, and equal to its golden files."""

from __future__ import annotations

import subprocess
import sys

import pytest

from demo2prog.evaluation import evaluate
from demo2prog.pipeline import CompileOptions, compile_demo
from demo2prog.synth import SCENARIOS, generate, write_demonstration
from demo2prog.synth.kinesthetic import KINESTHETIC_SCENARIOS, generate_kinesthetic, write_kinesthetic

from conftest import EXAMPLES, GOLDEN_EXAMPLES, ROOT


@pytest.fixture(scope="module", params=EXAMPLES, ids=[e[0] for e in EXAMPLES])
def example(request):
    name, scenario, seed = request.param
    folder = ROOT / "examples" / name
    result = compile_demo(str(folder / "demo.mcap"), str(folder / "cell.yaml"), CompileOptions(emit_ir=True, crcl_xml=True))
    return name, scenario, seed, folder, result


def test_recording_is_current(example, tmp_path):
    name, scenario, seed, folder, _ = example
    fresh = tmp_path / "demo.mcap"
    if scenario in KINESTHETIC_SCENARIOS:
        write_kinesthetic(generate_kinesthetic(KINESTHETIC_SCENARIOS[scenario](), seed), fresh)
    else:
        write_demonstration(generate(SCENARIOS[scenario](), seed), fresh)
    assert fresh.read_bytes() == (folder / "demo.mcap").read_bytes(), f"examples/{name} is stale: run `make examples`"


def test_actions_classified_as_labelled(example):
    *_, result = example
    labels = [l for l in result.recording.labels if l.level == "action"]
    for hand in ("left", "right"):  # an action of both hands is each hand's
        predicted = [a.owl_class for a in result.actions.actions if a.action.hand in (hand, "both")]
        assert predicted == [l.label for l in labels if l.hand == hand]
    assert not result.warnings


def test_segmentation_targets(example):
    *_, result = example
    action, _ = evaluate(result)
    assert action.edit >= 98.0 and action.f1[50] >= 0.90


@pytest.mark.parametrize("name", GOLDEN_EXAMPLES)
def test_golden_files(name):
    folder = ROOT / "examples" / name
    done = subprocess.run(
        [sys.executable, "-m", "demo2prog.cli", "check", str(folder / "demo.mcap"), "--cell", str(folder / "cell.yaml"), "--golden", str(ROOT / "golden" / name)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr
