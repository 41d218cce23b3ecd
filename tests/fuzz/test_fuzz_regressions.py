"""Each input the fuzzing harness once failed on, kept as a minimal file under
tests/fuzz/cases/FAMILY/, read again by its family's reading stage under the same property
(docs/reliability.md says how a finding becomes one of these)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from demo2prog.build.manifest import load_manifest
from demo2prog.cell import load_cell
from demo2prog.frontend import read_recording
from demo2prog.kb import KnowledgeBase, OntologySource

from harness import loader_case, sandbox_in
from test_fuzz_manifest import MANIFEST, project  # noqa: F401 - the project fixture

CASES = Path(__file__).resolve().parent / "cases"
# family: (the name the case is read as, the reading stage, whether it is a text input)
READERS = {
    "mcap": ("demo.mcap", lambda sandbox: lambda: read_recording("demo.mcap"), False),
    "cell": ("cell.yaml", lambda sandbox: lambda: load_cell("cell.yaml"), True),
    "owl": ("case.owl", lambda sandbox: lambda: KnowledgeBase([OntologySource(sandbox.path("case.owl"), "cell.yaml")]).close(), False),
    "manifest": (MANIFEST, lambda sandbox: lambda: load_manifest(MANIFEST), True),
}


def _cases() -> list[Path]:
    return sorted(p for p in CASES.glob("*/*") if p.parent.name in READERS and p.is_file())


@pytest.mark.parametrize("case", _cases(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_a_kept_finding_is_refused_or_read(case, sandbox_base, project):  # noqa: F811
    family = case.parent.name
    name, reader, text = READERS[family]
    with sandbox_in(sandbox_base) as sandbox:
        if family == "manifest":
            shutil.copytree(project, sandbox.path("project"))
        data = case.read_bytes()
        sandbox.write(name, data)
        loader_case(family, sandbox, reader(sandbox), (name, data), text_inputs=(name,) if text else ())


def test_every_family_has_its_folder():
    assert {p.name for p in CASES.iterdir() if p.is_dir()} >= set(READERS)
