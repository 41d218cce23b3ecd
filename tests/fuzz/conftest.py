"""The fuzzing harness's fixtures; importing `profiles` selects the hypothesis profile
(HYPOTHESIS_PROFILE: ci, the default, or fuzz; docs/reliability.md)."""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import profiles  # noqa: E402,F401 - registers and loads the profile


@pytest.fixture(scope="session")
def sandbox_base():
    """The folder the cases' sandboxes are made in (each removed after its case)."""
    base = Path(tempfile.mkdtemp(prefix="demo2prog-fuzz-"))
    yield base
    shutil.rmtree(base, ignore_errors=True)
