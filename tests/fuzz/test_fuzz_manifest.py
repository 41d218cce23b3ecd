"""Family (d): mutated build manifests. `load_manifest` runs on every mutant, in a project
folder holding the examples; a few one-job manifests it accepts, whose outputs and cache
stay inside the sandbox, go through a whole `demo2prog build`."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from hypothesis import given

from demo2prog.build.manifest import load_manifest

from profiles import cli_settings, loader_settings
from harness import EXAMPLES, Sandbox, cli_case, loader_case, sandbox_in
from toml_mutants import TomlMutant, encode, render, toml_mutants

MANIFEST = "project/manifest.toml"


@pytest.fixture(scope="session")
def project(tmp_path_factory) -> Path:
    """The examples' files as a manifest's folder sees them (copied once a session)."""
    folder = tmp_path_factory.mktemp("project")
    for example in sorted(p for p in EXAMPLES.iterdir() if p.is_dir()):
        shutil.copytree(example, folder / example.name)
    return folder


def _setup(sandbox: Sandbox, mutant: TomlMutant, project: Path) -> bytes:
    shutil.copytree(project, sandbox.path("project"))
    if mutant.link is not None:
        os.symlink(mutant.link, sandbox.path("project/escape"))
    data = encode(render(mutant))
    sandbox.write(MANIFEST, data)
    return data


@loader_settings(scale=2)
@given(mutant=toml_mutants())
def test_manifest_loader_refuses_or_reads_every_mutant(mutant, sandbox_base, project):
    with sandbox_in(sandbox_base) as sandbox:
        data = _setup(sandbox, mutant, project)
        loader_case("manifest", sandbox, lambda: load_manifest(MANIFEST), (MANIFEST, data), text_inputs=(MANIFEST,))


def _writes(sandbox: Sandbox) -> tuple[str, ...] | None:
    """The job outputs and the cache of the sandbox's manifest, relative to the sandbox;
    None if one of them is outside it (the harness does not run such a build)."""
    manifest = load_manifest(str(sandbox.path(MANIFEST)))
    root = os.path.realpath(sandbox.root)
    places = [os.path.realpath(p) for p in [job.output for job in manifest.jobs] + [manifest.cache]]
    if len(manifest.jobs) > 2 or any(not p.startswith(root + os.sep) for p in places):
        return None
    return tuple(os.path.relpath(p, root) for p in places)


@cli_settings()
@given(mutant=toml_mutants(seeds=("one-job",), max_ops=1, text=False))
def test_build_of_a_read_manifest_keeps_the_properties(mutant, sandbox_base, project):
    with sandbox_in(sandbox_base) as sandbox:
        data = _setup(sandbox, mutant, project)
        outcome = loader_case("manifest", sandbox, lambda: load_manifest(MANIFEST), (MANIFEST, data), text_inputs=(MANIFEST,))
        writes = _writes(sandbox) if outcome.kind == "ok" else None
        if writes is not None:
            sandbox.allowed = writes
            cli_case("manifest", sandbox, ["build", "--manifest", MANIFEST], writes[:-1], (MANIFEST, data), (MANIFEST,))
