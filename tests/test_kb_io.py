"""The knowledge base in and out: Turtle export, a shared quadstore, inconsistency
diagnostics and capability-based resource matching."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
import rdflib

from demo2prog.diagnostics import DemoError
from demo2prog.pipeline import CompileOptions, compile_demo

from conftest import CELL, DEMO, ROOT

KITCHEN = ROOT / "examples" / "kitchen"
RUN = rdflib.Namespace("http://demo2prog.org/run#")
CC = rdflib.Namespace("http://demo2prog.org/ontology/control_cabinet#")
WC = rdflib.Namespace("http://demo2prog.org/ontology/workcell#")
PDDL_ONLY = ("pddl",)


@pytest.fixture(scope="module")
def exported():
    return [compile_demo(str(DEMO), str(CELL), CompileOptions(targets=PDDL_ONLY, emit_kb=True)).kb_turtle for _ in range(2)]


def test_emitted_kb_is_turtle_with_the_inferred_classes(exported, compiled):
    graph = rdflib.Graph().parse(data=exported[0], format="turtle")
    for item in compiled.actions.actions:
        types = set(graph.objects(RUN[f"action_{item.action.id}"], rdflib.RDF.type))
        assert rdflib.URIRef(f"{_namespace(item.owl_class)}{item.owl_class}") in types
    assert (RUN.dev_ur5e, WC.canReach, RUN.obj_tb1) in graph
    assert (RUN.dev_gripper, WC.canHandle, RUN.obj_tb1) in graph


def _namespace(owl_class: str) -> str:
    return "http://demo2prog.org/ontology/action#" if owl_class in ("PickAndPlace", "CompositeAction") else str(CC)


def test_emitted_kb_is_byte_identical_and_has_no_local_paths(exported):
    assert exported[0] == exported[1]
    assert "file:" not in exported[0] and str(ROOT) not in exported[0]


def test_a_shared_store_holds_several_demonstrations(tmp_path):
    store = str(tmp_path / "kb.sqlite3")
    alone = compile_demo(str(DEMO), str(CELL), CompileOptions(targets=PDDL_ONLY))
    first = compile_demo(str(DEMO), str(CELL), CompileOptions(targets=PDDL_ONLY, kb_store=store))
    kitchen = compile_demo(str(KITCHEN / "demo.mcap"), str(KITCHEN / "cell.yaml"), CompileOptions(targets=PDDL_ONLY, kb_store=store))
    runs = _individuals_per_run(store)
    again = compile_demo(str(DEMO), str(CELL), CompileOptions(targets=PDDL_ONLY, kb_store=store, emit_kb=True))
    assert first.artifacts == alone.artifacts == again.artifacts
    assert [t.task_type for t in kitchen.tasks.tasks] == [t.task_type for t in _alone(KITCHEN).tasks.tasks]
    # One namespace per demonstration; compiling one again replaces its individuals.
    assert len(runs) == 2 and _individuals_per_run(store) == runs
    turtle = rdflib.Graph().parse(data=again.kb_turtle, format="turtle")
    subjects = {str(s) for s in turtle.subjects()}
    assert any(s.endswith("#obj_tb1") for s in subjects)  # this demonstration's individuals
    assert not any(s.endswith("#obj_teabag1") for s in subjects)  # not the kitchen's
    assert any(s.startswith("http://example.org/kitchen#") for s in subjects)  # but the store's ontologies


def _alone(example):
    return compile_demo(str(example / "demo.mcap"), str(example / "cell.yaml"), CompileOptions(targets=PDDL_ONLY))


def _individuals_per_run(store: str) -> dict[str, int]:
    import owlready2

    world = owlready2.World(filename=store)
    counts = {o.base_iri: len(list(o.individuals())) for o in world.ontologies.values() if re.match(r"http://demo2prog.org/run/\w+#$", o.base_iri)}
    world.close()
    return counts


CONTRADICTION = """<?xml version="1.0"?>
<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" xmlns:owl="http://www.w3.org/2002/07/owl#"
         xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#" xml:base="http://example.org/policy">
  <owl:Ontology rdf:about="http://example.org/policy">
    <owl:imports rdf:resource="http://demo2prog.org/ontology/control_cabinet"/>
  </owl:Ontology>
  <!-- The plant's rule: nobody carries an end bracket by hand. -->
  <owl:Class rdf:about="http://demo2prog.org/ontology/action#CompositeAction">
    <rdfs:subClassOf><owl:Restriction>
      <owl:onProperty rdf:resource="http://demo2prog.org/ontology/action#hasPickObject"/>
      <owl:allValuesFrom><owl:Class><owl:complementOf rdf:resource="http://demo2prog.org/ontology/control_cabinet#EndBracket"/></owl:Class></owl:allValuesFrom>
    </owl:Restriction></rdfs:subClassOf>
  </owl:Class>
</rdf:RDF>
"""


def test_a_demonstration_that_contradicts_the_ontologies_is_explained(tmp_path):
    policy = tmp_path / "policy.owl"
    policy.write_text(CONTRADICTION)
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "demo2prog.cli", "compile", str(DEMO), "--cell", str(CELL), "--ontology", str(policy), "--reasoner", "pellet", "-o", str(out)],
        capture_output=True, text=True,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr
    eb_action = next(a for a in compile_demo(str(DEMO), str(CELL), CompileOptions(targets=PDDL_ONLY)).segments.actions if a.pick_object == "eb1")
    assert re.search(rf"demo\.mcap:{eb_action.id} [\d.]+-[\d.]+s: the demonstration contradicts the ontologies \(pellet\): .*EndBracket", lines[0])
    assert "eb1" in lines[0]
    assert not out.exists()


def test_a_gripper_too_narrow_for_a_part_is_reported_at_the_action(tmp_path):
    cell = tmp_path / "cell.yaml"
    cell.write_text(CELL.read_text().replace("max_width: 0.085", "max_width: 0.040"))
    block = next(a for a in compile_demo(str(DEMO), str(CELL), CompileOptions(targets=PDDL_ONLY)).segments.actions if a.pick_object == "tb1")
    with pytest.raises(DemoError) as error:  # the first part wider than 40 mm across the fingers: a 45 mm terminal block
        compile_demo(str(DEMO), str(cell), CompileOptions(targets=PDDL_ONLY))
    assert re.fullmatch(
        rf".*demo\.mcap:{block.id} [\d.]+-[\d.]+s: no device of the cell can reproduce this InsertTerminalBlock: ur5e with gripper for InsertTerminalBlock: "
        r"gripper does not handle tb1: the part is 45\.0 mm across the fingers, they open 40\.0 mm; .*irb120 offers none of InsertTerminalBlock, PickAndPlace",
        str(error.value),
    )


def test_a_robot_that_cannot_reach_the_rails_is_not_given_the_insertions(tmp_path):
    """The UR5e's workspace ends short of the DIN rails: it still takes the parts from
    the tray, but nothing of the cell can insert the blocks."""
    cell = tmp_path / "cell.yaml"
    cell.write_text(CELL.read_text().replace("max: [0.85, 0.6, 0.6]", "max: [0.30, 0.6, 0.6]"))
    with pytest.raises(DemoError, match=r"a\d\d [\d.]+-[\d.]+s: no device of the cell can reproduce this InsertTerminalBlock: .*ur5e does not reach rail\d: it lies at \(.*\) m, outside the workspace box \(x = [\d.]+ > 0\.3\)"):
        compile_demo(str(DEMO), str(cell), CompileOptions(targets=PDDL_ONLY))


def test_emit_kb_from_the_command_line_writes_the_file_only_on_success(tmp_path):
    cli = [sys.executable, "-m", "demo2prog.cli", "compile", "--target", "pddl"]
    good = subprocess.run([*cli, str(DEMO), "--cell", str(CELL), "-o", str(tmp_path / "out"), "--emit-kb", str(tmp_path / "kb.ttl")], capture_output=True, text=True)
    assert good.returncode == 0, good.stderr
    assert rdflib.Graph().parse(str(tmp_path / "kb.ttl"), format="turtle")
    bad = subprocess.run([*cli, str(tmp_path / "missing.mcap"), "--cell", str(CELL), "-o", str(tmp_path / "out2"), "--emit-kb", str(tmp_path / "kb2.ttl")], capture_output=True, text=True)
    assert bad.returncode == 2 and not (tmp_path / "kb2.ttl").exists()
