"""Shared fixtures: the bundled example, compiled once per test session."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "control_cabinet"
DEMO = EXAMPLE / "demo.mcap"
CELL = EXAMPLE / "cell.yaml"
GOLDEN = ROOT / "golden" / "control_cabinet"
# Every bundled example that has golden files: (name, scenario, seed).
EXAMPLES = [
    ("control_cabinet", "control-cabinet", 1), ("kitchen", "kitchen", 1), ("switch_panel", "switch-panel", 1),
    ("duplo_tower", "duplo-tower", 1), ("lid_box", "lid-box", 1),
]  # fmt: skip
# Examples with golden files: the above and the rendered RGB-D one, whose recording is
# checked against the generator by tests/test_markers.py (re-rendering takes a minute).
GOLDEN_EXAMPLES = [e[0] for e in EXAMPLES] + ["control_cabinet_rgbd"]


@pytest.fixture(scope="session")
def compiled():
    """The bundled example compiled with every target and the IR."""
    from demo2prog.pipeline import CompileOptions, compile_demo

    return compile_demo(str(DEMO), str(CELL), CompileOptions(emit_ir=True, crcl_xml=True))


@pytest.fixture(scope="session")
def recording():
    from demo2prog.frontend import read_recording

    return read_recording(str(DEMO))


@pytest.fixture(scope="session")
def scenario():
    from demo2prog.synth import SCENARIOS

    return SCENARIOS["control-cabinet"]()


@pytest.fixture(scope="session")
def sandbox_base():
    """The folder tests/fuzz makes its cases' sandboxes in (each removed after its case).
    Here, not in a tests/fuzz/conftest.py: a second module named conftest would hide this one
    from the tests that import its constants."""
    base = Path(tempfile.mkdtemp(prefix="demo2prog-fuzz-"))
    yield base
    shutil.rmtree(base, ignore_errors=True)
