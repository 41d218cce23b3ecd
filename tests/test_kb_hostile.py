"""Hostile ontology files (issue 15): every malformed input is one located line, nothing
is downloaded, and an inconsistent or unsatisfiable ontology is explained by HermiT in
the user's terms, naming the user's file."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from demo2prog.diagnostics import DemoError
from demo2prog.ir.geometry import Pose
from demo2prog.ir.segments import CompositeAction, Segments
from demo2prog.kb import KnowledgeBase, OntologySource, classify_actions, resolve_ontology
from demo2prog.kb_input import MAX_BYTES, MAX_DEPTH

from conftest import CELL, DEMO

RDF_OPEN = """<?xml version="1.0"?>
<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" xmlns:owl="http://www.w3.org/2002/07/owl#"
         xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#" xml:base="http://example.org/{name}">
  <owl:Ontology rdf:about="http://example.org/{name}">{imports}</owl:Ontology>
"""
IMPORT = '<owl:imports rdf:resource="{iri}"/>'
CABINET = "http://demo2prog.org/ontology/control_cabinet"
ACT = "http://demo2prog.org/ontology/action#"


def _ontology(folder, name: str, body: str, imports=(CABINET,)) -> object:
    path = folder / f"{name}.owl"
    head = RDF_OPEN.format(name=name, imports="".join(IMPORT.format(iri=i) for i in imports))
    path.write_text(head + body + "</rdf:RDF>\n")
    return path


def _load_error(*paths) -> DemoError:
    with pytest.raises(DemoError) as error:
        KnowledgeBase([OntologySource(p, "cell.yaml") for p in paths])
    return error.value


def _located(error: DemoError) -> tuple[int, int]:
    assert error.where is not None and error.where.line is not None, str(error)
    return error.where.line, error.where.column


# -- malformed files: one located line


def test_malformed_xml_is_located_where_the_parser_stops_and_prints_nothing(tmp_path, capfd):
    path = _ontology(tmp_path, "bad", '  <owl:Class rdf:about="#A">\n')  # never closed
    error = _load_error(path)
    assert _located(error) == (6, 3) and "mismatched tag" in error.message  # at </rdf:RDF>
    assert capfd.readouterr().err == ""  # owlready2's traceback is not printed


def test_xml_that_is_not_rdf_is_refused_at_its_root(tmp_path):
    path = tmp_path / "page.owl"
    path.write_text('<?xml version="1.0"?>\n<html><body>an ontology?</body></html>\n')
    error = _load_error(path)
    assert _located(error)[0] == 2 and "<html> is not rdf:RDF" in error.message


@pytest.mark.parametrize("text", ["Prefix: : <http://x/>\nClass: A\n", '{"@context": {}}\n', "@prefix : <http://x/> .\n:a a :B .\n"])
def test_a_format_owlready2_does_not_read_is_refused(tmp_path, text):
    path = tmp_path / "other.owl"
    path.write_text(text)
    error = _load_error(path)
    assert _located(error) == (1, 1) and "not RDF/XML, OWL/XML or N-Triples" in error.message


def test_an_empty_file_is_refused(tmp_path):
    path = tmp_path / "empty.owl"
    path.write_text("\n  \n")
    assert "is empty" in _load_error(path).message


def test_a_file_over_the_size_bound_is_refused_unread(tmp_path):
    path = tmp_path / "huge.owl"
    with path.open("wb") as file:
        file.truncate(MAX_BYTES + 1)  # sparse: the size without the bytes
    assert f"at most {MAX_BYTES // 2**20} MiB" in _load_error(path).message


def test_deeply_nested_xml_is_refused(tmp_path):
    depth = MAX_DEPTH + 10
    path = _ontology(tmp_path, "deep", "<rdf:Description>" * depth + "</rdf:Description>" * depth + "\n")
    error = _load_error(path)
    assert f"deeper than {MAX_DEPTH}" in error.message and _located(error)[0] == 5


def test_an_entity_expansion_bomb_is_refused_at_its_declaration(tmp_path):
    entities = '<!ENTITY lol "lol">\n' + "".join(f'<!ENTITY lol{i} "{f"&lol{i - 1};" * 10 if i > 1 else "&lol;" * 10}">\n' for i in range(1, 10))
    path = tmp_path / "bomb.owl"
    path.write_text(f'<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [\n{entities}]>\n' + RDF_OPEN.format(name="bomb", imports="")[22:] + "<rdfs:label>&lol9;</rdfs:label></rdf:RDF>\n")
    error = _load_error(path)
    assert "'lol1' refers to another entity" in error.message and _located(error)[0] == 4


def test_many_references_to_a_plain_entity_are_bounded(tmp_path):
    value = "x" * 1000
    path = tmp_path / "wide.owl"
    path.write_text(f'<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [<!ENTITY w "{value}">]>\n' + RDF_OPEN.format(name="wide", imports="")[22:] + "&w;" * 5000 + "</rdf:RDF>\n")
    assert "would expand to more than" in _load_error(path).message


def test_plain_entities_as_the_shipped_ontologies_write_them_are_read(tmp_path):
    path = tmp_path / "abbreviated.owl"
    path.write_text(
        '<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [<!ENTITY act "http://demo2prog.org/ontology/action#">]>\n'
        + RDF_OPEN.format(name="abbreviated", imports="")[22:]
        + '<owl:Class rdf:about="http://example.org/abbreviated#Polish"><rdfs:subClassOf rdf:resource="&act;Action"/></owl:Class>\n</rdf:RDF>\n'
    )
    kb = KnowledgeBase([OntologySource(path, "cell.yaml")])
    assert kb.is_subclass("Polish", "Action")


def test_a_file_that_is_not_utf8_is_located_at_the_first_bad_byte(tmp_path):
    path = _ontology(tmp_path, "latin", '  <owl:Class rdf:about="#Caf\u00e9"/>\n')
    path.write_bytes(path.read_bytes().replace("\u00e9".encode(), "\u00e9".encode("latin-1")))
    error = _load_error(path)
    assert "not UTF-8 (byte 0xe9)" in error.message and _located(error) == (5, 29)  # the é of "#Café"


def test_an_import_that_is_not_available_offline_is_refused_at_its_line(tmp_path):
    path = _ontology(tmp_path, "remote", "", imports=[CABINET, "http://example.org/somewhere/else"])
    error = _load_error(path)
    assert _located(error)[0] == 4 and "imports <http://example.org/somewhere/else>" in error.message and "nothing is downloaded" in error.message


def test_owl_xml_is_read_and_its_imports_checked(tmp_path):
    path = tmp_path / "polish.owl"
    text = """<?xml version="1.0"?>
<Ontology xmlns="http://www.w3.org/2002/07/owl#" xml:base="http://example.org/polish" ontologyIRI="http://example.org/polish">
    <Import>{iri}</Import>
    <Declaration><Class IRI="#Polish"/></Declaration>
    <SubClassOf><Class IRI="#Polish"/><Class IRI="http://demo2prog.org/ontology/action#Action"/></SubClassOf>
</Ontology>
"""
    path.write_text(text.format(iri="http://demo2prog.org/ontology/action"))
    assert KnowledgeBase([OntologySource(path, "cell.yaml")]).is_subclass("Polish", "Action")
    path.write_text(text.format(iri="http://example.org/elsewhere"))
    error = _load_error(path)
    assert _located(error)[0] == 3 and "imports <http://example.org/elsewhere>" in error.message


def test_ontologies_that_import_each_other_load_once_each(tmp_path):
    first = _ontology(tmp_path, "first", '  <owl:Class rdf:about="#A"/>\n', imports=[CABINET, "http://example.org/second"])
    second = _ontology(tmp_path, "second", '  <owl:Class rdf:about="#B"><rdfs:subClassOf rdf:resource="http://example.org/first#A"/></owl:Class>\n', imports=["http://example.org/first"])
    looped = _ontology(tmp_path, "looped", '  <owl:Class rdf:about="#C"/>\n', imports=["http://example.org/looped"])
    kb = KnowledgeBase([OntologySource(p, "cell.yaml") for p in (first, second, looped)])
    assert kb.is_subclass("B", "A") and kb.owl_class("C") is not None
    assert sorted(i for i in kb.ontology_iris if "example.org" in i) == ["http://example.org/first", "http://example.org/looped", "http://example.org/second"]


def test_two_files_declaring_one_ontology_are_refused(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    one, other = _ontology(tmp_path / "a", "same", ""), _ontology(tmp_path / "b", "same", "")
    assert "declares the ontology <http://example.org/same>" in _load_error(one, other).message


def test_a_directory_is_not_an_ontology(tmp_path):
    folder = tmp_path / "folder.owl"
    folder.mkdir()
    assert "is a directory" in _load_error(folder).message
    assert resolve_ontology("folder.owl", relative_to=tmp_path) is None  # the cell refuses it by name


def test_missing_unreadable_and_special_files_are_refused(tmp_path):
    assert "no such ontology file" in _load_error(tmp_path / "missing.owl").message
    fifo = tmp_path / "pipe.owl"
    os.mkfifo(fifo)
    assert "not a regular file" in _load_error(fifo).message  # never opened: the read would block


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a file without read permission")
def test_an_unreadable_file_is_refused(tmp_path):
    path = _ontology(tmp_path, "secret", "")
    path.chmod(0)
    assert "cannot read the ontology file (Permission denied)" in _load_error(path).message


def test_an_rdf_construct_owlready2_refuses_is_located_with_its_cause(tmp_path, capfd):
    path = _ontology(tmp_path, "literal", '  <owl:NamedIndividual rdf:about="#i"><rdfs:label rdf:datatype="http://www.w3.org/2001/XMLSchema#integer">abc</rdfs:label></owl:NamedIndividual>\n')
    error = _load_error(path)
    assert error.where.line == 5 and error.message.startswith("cannot load ontology (RDF/XML parsing error: ") and "'abc'" in error.message
    assert capfd.readouterr().err == ""


def test_a_cycle_of_subclasses_loads_without_a_printout(tmp_path, capfd):
    body = '  <owl:Class rdf:about="#A"><rdfs:subClassOf rdf:resource="#B"/></owl:Class>\n  <owl:Class rdf:about="#B"><rdfs:subClassOf rdf:resource="#A"/></owl:Class>\n'
    KnowledgeBase([OntologySource(_ontology(tmp_path, "cycle", body), "cell.yaml")])
    assert capfd.readouterr().err == ""


def test_odd_class_names_load(tmp_path):
    body = "".join(f'  <owl:Class rdf:about="http://example.org/odd#{n}"/>\n' for n in ("a%20b", "1st", "\u00fcber", "x-y.z", "")) + '  <owl:Class rdf:about="urn:weird:"/>\n'
    kb = KnowledgeBase([OntologySource(_ontology(tmp_path, "odd", body), "cell.yaml")])
    assert kb.owl_class("http://example.org/odd#1st") is not None


# -- inconsistent and unsatisfiable: HermiT's explanation, the user's file

OBJECTS = {"tb": "FeedThroughTerminalBlock", "rail": "DinRail", "eb": "EndBracket"}


def _action(action_id: str, pick: str, place: str) -> CompositeAction:
    return CompositeAction(action_id, "right", 0, 1, [], "Tripod", pick, None, place, [], Pose(), Pose(), Pose())


def _classify(extra, reasoner="hermit"):
    kb = KnowledgeBase([OntologySource(resolve_ontology("control_cabinet"), "cell.yaml"), *(OntologySource(p, "cell.yaml") for p in extra)])
    for object_id, owl_class in OBJECTS.items():
        kb.add_object(object_id, owl_class)
    segments = Segments("test", 0, 0.3, [], [_action("insert", "tb", "rail")])
    kb.add_actions(segments)
    return classify_actions(kb, segments, reasoner)


SELF_DISJOINT = """  <owl:Class rdf:about="#Odd"><owl:disjointWith rdf:resource="#Odd"/></owl:Class>
  <owl:NamedIndividual rdf:about="#thing"><rdf:type rdf:resource="#Odd"/></owl:NamedIndividual>
"""


@pytest.mark.parametrize("reasoner", ["hermit", "pellet"])
def test_a_class_disjoint_with_itself_with_a_member_is_explained_in_the_users_file(tmp_path, reasoner):
    path = _ontology(tmp_path, "odd", SELF_DISJOINT)
    with pytest.raises(DemoError) as error:
        _classify([path], reasoner)
    assert error.value.file == str(path) and _located(error.value) in ((5, 3), (6, 3))  # where the file says either
    assert error.value.message.startswith(f"the ontologies are inconsistent ({reasoner}): ")
    assert "Odd DisjointWith Odd (odd.owl:5)" in error.value.message and "thing Type Odd (odd.owl:6)" in error.value.message
    assert error.value.message.endswith("[classes Odd; individuals thing]")
    assert "java" not in error.value.message.lower()


@pytest.mark.parametrize("reasoner", ["hermit", "pellet"])
def test_an_inconsistent_kb_leaves_no_temporary_file(tmp_path, monkeypatch, reasoner):
    """owlready2 gives the reasoner the KB in a temporary file that it did not remove when
    the reasoner found the KB inconsistent (tests/fuzz saw it left in TMPDIR)."""
    import tempfile

    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))
    with pytest.raises(DemoError):
        _classify([_ontology(tmp_path, "odd", SELF_DISJOINT)], reasoner)
    assert list(temporary.iterdir()) == []


def test_the_explanation_is_minimal_and_names_the_classes_involved(tmp_path):
    """An inconsistency among several unrelated classes: the explanation holds only the
    axioms it needs (HermiT finds the rest consistent)."""
    body = (
        '  <owl:Class rdf:about="#Wet"/><owl:Class rdf:about="#Dry"><owl:disjointWith rdf:resource="#Wet"/></owl:Class>\n'
        '  <owl:Class rdf:about="#Sponge"><rdfs:subClassOf rdf:resource="#Wet"/></owl:Class>\n'
        '  <owl:Class rdf:about="#Towel"><rdfs:subClassOf rdf:resource="#Dry"/></owl:Class>\n'
        '  <owl:NamedIndividual rdf:about="#s1"><rdf:type rdf:resource="#Sponge"/><rdf:type rdf:resource="#Towel"/></owl:NamedIndividual>\n'
        '  <owl:NamedIndividual rdf:about="#t1"><rdf:type rdf:resource="#Towel"/></owl:NamedIndividual>\n'
    )
    with pytest.raises(DemoError) as error:
        _classify([_ontology(tmp_path, "cleaning", body)])
    message = error.value.message
    assert message.endswith("[classes Dry, Sponge, Towel, Wet; individuals s1]")
    assert len(message.split(": ", 1)[1].split(" [")[0].split("; ")) == 5  # two types, two subclasses, one disjointness
    assert "t1" not in message


@pytest.mark.parametrize("reasoner", ["hermit", "pellet"])
def test_an_action_class_that_can_have_no_member_is_named_with_why(tmp_path, reasoner):
    body = f"""  <owl:Class rdf:about="#MoveRail">
    <rdfs:subClassOf rdf:resource="{ACT}SkillBasedAction"/>
    <rdfs:subClassOf><owl:Class><owl:complementOf rdf:resource="{ACT}PickAndPlace"/></owl:Class></rdfs:subClassOf>
    <owl:equivalentClass><owl:Class><owl:intersectionOf rdf:parseType="Collection">
      <rdf:Description rdf:about="{ACT}PickAndPlace"/>
      <owl:Restriction><owl:onProperty rdf:resource="{ACT}hasPickObject"/><owl:someValuesFrom rdf:resource="{CABINET}#DinRail"/></owl:Restriction>
    </owl:intersectionOf></owl:Class></owl:equivalentClass>
  </owl:Class>
"""
    path = _ontology(tmp_path, "rails", body)
    with pytest.raises(DemoError) as error:
        _classify([path], reasoner)
    assert error.value.file == str(path) and _located(error.value) == (5, 3)
    assert error.value.message.startswith(f"the action class MoveRail can have no member ({reasoner}): ")
    assert "MoveRail SubClassOf not (PickAndPlace)" in error.value.message
    assert "MoveRail EquivalentTo PickAndPlace and (hasPickObject some DinRail)" in error.value.message
    assert "Nothing" not in error.value.message  # the asserted axioms, not the reasoner's earlier conclusion


def test_a_construct_hermit_refuses_names_the_users_file(tmp_path):
    """A non-simple (transitive) property in a cardinality restriction is outside OWL 2 DL."""
    body = f"""  <owl:ObjectProperty rdf:about="#partOf"><rdf:type rdf:resource="http://www.w3.org/2002/07/owl#TransitiveProperty"/></owl:ObjectProperty>
  <owl:Class rdf:about="#Single">
    <rdfs:subClassOf rdf:resource="{ACT}SkillBasedAction"/>
    <rdfs:subClassOf><owl:Restriction><owl:onProperty rdf:resource="#partOf"/>
      <owl:maxCardinality rdf:datatype="http://www.w3.org/2001/XMLSchema#nonNegativeInteger">1</owl:maxCardinality></owl:Restriction></rdfs:subClassOf>
  </owl:Class>
"""
    path = _ontology(tmp_path, "nonsimple", body)
    with pytest.raises(DemoError) as error:
        _classify([path])
    assert error.value.file == str(path) and _located(error.value)[0] in (5, 6)
    assert error.value.message.startswith("hermit cannot reason with this ontology: ") and "partOf" in error.value.message
    assert "Exception" not in error.value.message and "http://" not in error.value.message


# -- the command line: exit status 2, one line, nothing written


def _compile(tmp_path, ontology) -> subprocess.CompletedProcess:
    cell = tmp_path / "cell.yaml"
    cell.write_text(CELL.read_text().replace("ontologies: [control_cabinet]", f"ontologies: [control_cabinet, {ontology.name}]"))
    return subprocess.run(
        [sys.executable, "-m", "demo2prog.cli", "compile", str(DEMO), "--cell", str(cell), "--target", "pddl", "-o", str(tmp_path / "out")],
        capture_output=True, text=True,
    )


@pytest.mark.parametrize("body", ['  <owl:Class rdf:about="#A">\n', SELF_DISJOINT], ids=["malformed", "inconsistent"])
def test_the_command_line_reports_one_line(tmp_path, body):
    path = _ontology(tmp_path, "user", body)
    done = _compile(tmp_path, path)
    assert done.returncode == 2
    assert re.fullmatch(rf"demo2prog: error: {re.escape(str(path))}:\d+:\d+: [^\n]+\n", done.stderr), done.stderr
    assert not (tmp_path / "out").exists()
