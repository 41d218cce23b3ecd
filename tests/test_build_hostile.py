"""Hostile manifests (issue 15): whatever a manifest says, `demo2prog build` (and
`build --prune`) writes only inside the build's root and deletes only what it wrote.

Each test builds in an arena: arena/project/ holds the manifest, arena/outside/ and
arena/parent.txt are someone else's files. Every file there is a sentinel: after the
build its content and mtime are as before, and the build failed with exit status 2 and
one located line on stderr.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from demo2prog.build.limits import MAX_NESTING
from demo2prog.build.manifest import load_manifest
from demo2prog.cli import main
from demo2prog.diagnostics import DemoError

from conftest import ROOT

DUPLO = ROOT / "examples" / "duplo_tower"
MANIFEST = '[build]\noutput = "{output}"\ncache = "{cache}"\n\n[[demo]]\n{demo}\ncell = "cell.yaml"\n'
LOCATED = re.compile(r"^demo2prog: error: \S+?:\d+(:\d+)?: \S")


def _arena(folder: Path) -> Path:
    """arena/project/ (a manifest's folder with the Duplo example) beside arena/outside/."""
    project, outside = folder / "project", folder / "outside"
    project.mkdir(parents=True)
    (outside / "tower0" / "pddl").mkdir(parents=True)
    shutil.copy(DUPLO / "cell.yaml", project / "cell.yaml")
    shutil.copy(DUPLO / "demo.mcap", project / "tower0.mcap")
    shutil.copy(DUPLO / "demo.mcap", outside / "stolen.mcap")
    (folder / "parent.txt").write_text("the parent's file\n")
    (project / "notes.txt").write_text("next to the manifest\n")
    (outside / "keep.txt").write_text("someone else's\n")
    (outside / "tower0" / "pddl" / "domain.pddl").write_text("(not the build's)\n")
    for index, path in enumerate(sorted(p for p in folder.rglob("*") if p.is_file())):
        os.utime(path, ns=(10**18 + index, 10**18 + index))  # an mtime that no rewrite would keep
    return project


def _write_manifest(project: Path, output: str = "out/{demo}", cache: str = "cache", demo: str = 'file = "tower0.mcap"') -> Path:
    manifest = project / "demo2prog.toml"
    manifest.write_text(MANIFEST.format(output=output, cache=cache, demo=demo), encoding="utf-8")
    return manifest


def _snapshot(folder: Path) -> dict[str, tuple]:
    """Every entry under `folder`, links not followed: a file's bytes and mtime, a link's target."""
    found = {}
    for top, folders, files in os.walk(folder):
        for name in folders + files:
            path = Path(top) / name
            if path.is_symlink():
                found[str(path)] = ("link", os.readlink(path), path.lstat().st_mtime_ns)
            elif path.is_file():
                found[str(path)] = ("file", path.read_bytes(), path.stat().st_mtime_ns)
    return found


def _refused(manifest: Path, *extra: str) -> str:
    """Run build, build --prune and a dry run: each refuses with the same one line; that line."""
    lines = []
    for flags in ((), ("--prune",), ("--dry-run", "--prune")):
        done = CliRunner().invoke(main, ["build", "--manifest", str(manifest), *flags, *extra])
        assert done.exit_code == 2, done.output
        assert "Traceback" not in done.output
        (line,) = done.stderr.strip().splitlines()
        lines.append(line)
    assert lines[0] == lines[1] == lines[2]
    return lines[0]


def _unchanged(before: dict[str, tuple], arena: Path) -> None:
    """Every entry is as it was (the cache's own files excepted), and nothing new is outside the project."""
    after = _snapshot(arena)
    cache = str(arena / "project" / "cache") + os.sep
    assert {path: after.get(path) for path in before if not path.startswith(cache)} == {p: e for p, e in before.items() if not p.startswith(cache)}
    project = str(arena / "project") + os.sep
    assert sorted(p for p in after if not p.startswith(project)) == sorted(p for p in before if not p.startswith(project))


def _link(link: Path, target: Path) -> None:
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(target, target_is_directory=target.is_dir())


HOSTILE = {
    "output above the project": (dict(output="../outside/{demo}"), lambda arena: None, r"demo2prog\.toml:2: job 'tower0' would write its output to \S+, outside "),
    "absolute output": (dict(output="OUTSIDE/{demo}"), lambda arena: None, r"demo2prog\.toml:2: job 'tower0' would write its output to \S+, outside "),
    "output folder linked outside": (dict(), lambda arena: _link(arena / "project" / "out", arena / "outside"), r"demo2prog\.toml:2: .*outside "),
    "job output linked outside": (dict(), lambda arena: _link(arena / "project" / "out" / "tower0", arena / "outside" / "tower0"), r"demo2prog\.toml:2: .*a symbolic link"),
    "glob with ..": (dict(demo='glob = "../outside/*.mcap"'), lambda arena: None, r"demo2prog\.toml:6: 'glob' must be .* without '\.\.'"),
    "glob through a link": (dict(demo='glob = "in/*.mcap"'), lambda arena: _link(arena / "project" / "in" / "x.mcap", arena / "outside" / "stolen.mcap"),
                            r"demo2prog\.toml:6: 'glob' = 'in/\*\.mcap' matches in/x\.mcap, a link to outside"),
    "cache above the project": (dict(cache="../outside"), lambda arena: None, r"demo2prog\.toml:3: the cache \S+ is outside "),
    "cache linked outside": (dict(), lambda arena: _link(arena / "project" / "cache", arena / "outside"), r"demo2prog\.toml:3: the cache \S+ is outside "),
    "NUL in the output": (dict(output="out/\\u0000/{demo}"), lambda arena: None, r"demo2prog\.toml:2: 'output' holds a NUL character"),
    "NUL in the cache": (dict(cache="ca\\u0000che"), lambda arena: None, r"demo2prog\.toml:3: 'cache' holds a NUL character"),
    "NUL in a demonstration": (dict(demo='file = "tower0.mcap\\u0000"'), lambda arena: None, r"demo2prog\.toml:6: demonstration: the path holds a NUL character"),
    "NUL in a glob": (dict(demo='glob = "*\\u0000"'), lambda arena: None, r"demo2prog\.toml:6: 'glob' must be .* or NUL"),
    "output holding someone's files": (dict(), lambda arena: shutil.copytree(arena / "outside", arena / "project" / "out" / "tower0"),
                                       r"demo2prog\.toml:5: job 'tower0': its output \S+ holds keep\.txt, which no build writes"),
    "output holding a link outside": (dict(), lambda arena: _link(arena / "project" / "out" / "tower0" / "pddl", arena / "outside" / "tower0" / "pddl"),
                                      r"demo2prog\.toml:5: job 'tower0': its output \S+ holds pddl, which no build writes"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_a_hostile_manifest_deletes_nothing_and_fails_at_its_line(tmp_path, case):
    fields, prepare, message = HOSTILE[case]
    project = _arena(tmp_path)
    fields = {key: value.replace("OUTSIDE", str(tmp_path / "outside")) for key, value in fields.items()}
    manifest = _write_manifest(project, **fields)
    prepare(tmp_path)
    before = _snapshot(tmp_path)
    line = _refused(manifest)
    assert LOCATED.match(line) and re.search(message, line), line
    _unchanged(before, tmp_path)


def test_the_build_root_is_the_current_directory_when_it_holds_the_manifest(tmp_path, monkeypatch):
    """As examples/manifest.toml writes ../build/ when built from the repository."""
    project = _arena(tmp_path)
    (project / "sub").mkdir()
    shutil.move(project / "tower0.mcap", project / "sub" / "tower0.mcap")
    shutil.move(project / "cell.yaml", project / "sub" / "cell.yaml")
    manifest = _write_manifest(project / "sub", output="../out/{demo}", cache="../cache")
    monkeypatch.chdir(project)
    loaded = load_manifest(str(manifest))
    assert (loaded.root, loaded.jobs[0].output, loaded.cache) == (str(project), str(project / "out" / "tower0"), str(project / "cache"))
    monkeypatch.chdir(project / "sub")
    with pytest.raises(DemoError) as caught:
        load_manifest(str(manifest))
    assert caught.value.where.line == 3 and f"is outside {project / 'sub'}, the folder the build may write in" in caught.value.message  # the cache
    assert load_manifest(str(manifest), root=str(project)).root == str(project)  # a root given by the caller


def test_a_cache_dir_that_is_someone_elses_folder_is_refused(tmp_path):
    """--cache-dir is the user's own choice, not confined; but the build only uses (and
    prunes) a folder that is a cache: here one with other files in it."""
    project = _arena(tmp_path)
    manifest = _write_manifest(project)
    before = _snapshot(tmp_path)
    line = _refused(manifest, "--cache-dir", str(tmp_path / "outside"))
    assert re.fullmatch(r"demo2prog: error: \S+/outside/keep\.txt: cannot use \S+ as the build cache: it holds keep\.txt, not a cache file .*", line), line
    _unchanged(before, tmp_path)
    assert not (project / "out").exists()


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A project built once (with its output and cache), to copy."""
    arena = tmp_path_factory.mktemp("built")
    manifest = _write_manifest(_arena(arena))
    done = CliRunner().invoke(main, ["build", "--manifest", str(manifest)])
    assert done.exit_code == 0, done.output
    return arena


def _copy(built: Path, folder: Path) -> Path:
    shutil.copytree(built, folder, symlinks=True, dirs_exist_ok=True)
    return folder / "project" / "demo2prog.toml"


def test_a_rebuild_does_not_replace_an_output_holding_a_file_it_did_not_write(built, tmp_path):
    """Inside a folder a build writes (pddl/) a link to outside, then a file of someone
    else's: the output needs writing again (an edited program), and the build refuses,
    before building for the link, when the job would replace the folder for the file."""
    manifest = _copy(built, tmp_path)
    pddl = tmp_path / "project" / "out" / "tower0" / "pddl"
    (pddl / "domain.pddl").write_text("edited by hand\n")
    (pddl / "mine.txt").write_text("not the build's\n")
    _link(pddl / "elsewhere", tmp_path / "outside" / "tower0")
    before = _snapshot(tmp_path)
    line = _refused(manifest)
    assert re.fullmatch(r"demo2prog: error: \S+/demo2prog\.toml:5: job 'tower0': its output \S+ holds pddl/elsewhere, which no build writes: .*", line), line
    _unchanged(before, tmp_path)
    (pddl / "elsewhere").unlink()
    del before[str(pddl / "elsewhere")]
    done = CliRunner().invoke(main, ["build", "--manifest", str(manifest)])
    assert done.exit_code == 2, done.output
    (line,) = done.stderr.strip().splitlines()
    assert re.fullmatch(r"demo2prog: error: tower0: \S+/out/tower0/pddl/mine\.txt: not replacing the output folder: the build did not write this .*", line), line
    _unchanged(before, tmp_path)


def test_a_rebuild_replaces_what_it_wrote(built, tmp_path):
    manifest = _copy(built, tmp_path)
    domain = tmp_path / "project" / "out" / "tower0" / "pddl" / "domain.pddl"
    written = domain.read_bytes()
    domain.write_text("edited by hand\n")
    done = CliRunner().invoke(main, ["build", "--manifest", str(manifest)])
    assert done.exit_code == 0, done.output
    assert domain.read_bytes() == written


def test_prune_neither_follows_nor_removes_links_in_the_cache(built, tmp_path):
    manifest = _copy(built, tmp_path)
    objects = tmp_path / "project" / "cache" / "objects"
    _link(objects / "zz", tmp_path / "outside")  # a folder of the cache that is a link
    _link(objects / "ab" / "link", tmp_path / "outside" / "keep.txt")
    (objects / "ab" / "unused").write_bytes(b"an entry no job reads")
    before = _snapshot(tmp_path)
    done = CliRunner().invoke(main, ["build", "--manifest", str(manifest), "--prune", "--json"])
    assert done.exit_code == 0, done.output
    assert not (objects / "ab" / "unused").exists()
    assert (objects / "zz").is_symlink() and (objects / "ab" / "link").is_symlink()
    _unchanged(before, tmp_path)


def test_a_cache_folder_that_is_a_link_is_refused(built, tmp_path):
    manifest = _copy(built, tmp_path)
    objects = tmp_path / "project" / "cache" / "objects"
    shutil.rmtree(objects)
    _link(objects, tmp_path / "outside")
    before = _snapshot(tmp_path)
    line = _refused(manifest)
    assert re.fullmatch(r"demo2prog: error: \S+/cache/objects: cannot use \S+ as the build cache: it holds objects, a symbolic link .*", line), line
    _unchanged(before, tmp_path)


@pytest.mark.parametrize("opening", ["{ a = ", "[", "[{ a = "])
def test_deeply_nested_values_are_a_located_error_not_a_recursion_error(tmp_path, opening):
    project = _arena(tmp_path)
    manifest = project / "demo2prog.toml"
    closing = {"{ a = ": "}", "[": "]", "[{ a = ": "}]"}[opening]
    manifest.write_text('[options]\ntopics = ' + opening * 5000 + "1" + closing * 5000 + "\n")
    with pytest.raises(DemoError) as caught:
        load_manifest(str(manifest))
    brackets = [index for index, char in enumerate(manifest.read_text().splitlines()[1]) if char in "[{"]
    assert (caught.value.where.line, caught.value.where.column) == (2, brackets[MAX_NESTING - 1] + 1)  # the top level is one
    assert f"nested more than {MAX_NESTING} deep" in caught.value.message
    assert LOCATED.match(_refused(manifest))


def test_deep_dotted_keys_are_a_located_error(tmp_path):
    manifest = _arena(tmp_path) / "demo2prog.toml"
    manifest.write_text('[build]\noutput = "out/{demo}"\n\n[options]\npass_options.' + ".".join(["deep"] * 3000) + " = 1\n")
    with pytest.raises(DemoError) as caught:
        load_manifest(str(manifest))
    assert caught.value.where.line == 5 and f"nested more than {MAX_NESTING} deep" in caught.value.message


def test_a_manifest_over_the_size_limit_is_refused_before_it_is_parsed(tmp_path):
    from demo2prog.build.limits import MAX_MANIFEST_BYTES

    manifest = _arena(tmp_path) / "demo2prog.toml"
    manifest.write_text("# padding\n" * (MAX_MANIFEST_BYTES // 10 + 1))
    with pytest.raises(DemoError) as caught:
        load_manifest(str(manifest))
    assert f"over {MAX_MANIFEST_BYTES // 2**20} MB" in caught.value.message


def test_brackets_in_strings_and_comments_do_not_count(tmp_path):
    project = _arena(tmp_path)
    manifest = project / "demo2prog.toml"
    deep = "[" * 40
    manifest.write_text(f'# {deep}\n[options]\ntopics = {{ hands = "{deep}", arm = \'{deep}\' }}\npasses = ["""\n{deep}"""]\n\n[[demo]]\nfile = "tower0.mcap"\ncell = "cell.yaml"\n')
    assert load_manifest(str(manifest)).options["topics"]["hands"] == deep
