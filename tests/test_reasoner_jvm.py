"""The warm HermiT JVM of batch builds: the same classifications as a fresh JVM per run,
inconsistency still found, and the ordinary per-run JVM when the warm one is gone."""

from __future__ import annotations

import pytest

from demo2prog import reasoner_jvm
from demo2prog.diagnostics import DemoError
from demo2prog.pipeline import CompileOptions, compile_demo

from conftest import CELL, DEMO, ROOT
from test_kb_io import CONTRADICTION

KITCHEN = ROOT / "examples" / "kitchen"
OPTIONS = CompileOptions(targets=("pddl", "urscript"))


def _classes(result) -> dict[str, str]:
    return {a.action.id: a.owl_class for a in result.actions.actions}


def _running() -> list[reasoner_jvm.WarmHermit]:
    return list(reasoner_jvm._SERVERS._running.values())


@pytest.fixture(scope="module")
def cold():
    return {name: compile_demo(str(folder / "demo.mcap"), str(folder / "cell.yaml"), OPTIONS) for name, folder in (("cabinet", DEMO.parent), ("kitchen", KITCHEN))}


def test_a_warm_jvm_classifies_demonstration_after_demonstration_as_a_fresh_one_does(cold):
    with reasoner_jvm.keep_warm():
        warm = [compile_demo(str(DEMO), str(CELL), OPTIONS), compile_demo(str(KITCHEN / "demo.mcap"), str(KITCHEN / "cell.yaml"), OPTIONS)]
        servers = _running()
        assert len(servers) == 1  # both compiles used the one JVM
        again = compile_demo(str(DEMO), str(CELL), OPTIONS)
        assert _running() == servers
    assert _running() == []  # the block's end stops it
    for result, name in zip(warm, ("cabinet", "kitchen")):
        assert _classes(result) == _classes(cold[name])
        assert result.artifacts == cold[name].artifacts
    assert again.artifacts == cold["cabinet"].artifacts
    assert "InsertTerminalBlock" in _classes(warm[0]).values()


def test_an_inconsistent_kb_is_found_by_the_warm_jvm(tmp_path):
    policy = tmp_path / "policy.owl"
    policy.write_text(CONTRADICTION)
    options = CompileOptions(targets=("pddl",), ontologies=(str(policy),))
    with pytest.raises(DemoError) as fresh:
        compile_demo(str(DEMO), str(CELL), options)
    with reasoner_jvm.keep_warm():
        with pytest.raises(DemoError) as warm:
            compile_demo(str(DEMO), str(CELL), options)
        assert len(_running()) == 1  # answered by the warm JVM, which survives the failure
        compile_demo(str(DEMO), str(CELL), OPTIONS)
    assert "contradicts the ontologies" in str(warm.value)
    assert str(warm.value) == str(fresh.value)


def test_a_warm_jvm_that_died_is_started_again(cold):
    with reasoner_jvm.keep_warm():
        compile_demo(str(DEMO), str(CELL), OPTIONS)
        (first,) = _running()
        first._process.kill()
        first._process.wait()
        result = compile_demo(str(DEMO), str(CELL), OPTIONS)
        (second,) = _running()
        assert second is not first and second._process.poll() is None
    assert result.artifacts == cold["cabinet"].artifacts


def test_without_a_warm_jvm_hermit_runs_the_ordinary_way(cold, monkeypatch, tmp_path):
    monkeypatch.setattr(reasoner_jvm, "SERVER_SOURCE", tmp_path / "missing" / "HermitServer.java")
    with reasoner_jvm.keep_warm():
        result = compile_demo(str(DEMO), str(CELL), OPTIONS)
        assert _running() == [] and len(reasoner_jvm._SERVERS._broken) == 1
    assert result.artifacts == cold["cabinet"].artifacts
