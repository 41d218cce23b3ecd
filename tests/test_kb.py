"""The knowledge base: actions classified by HermiT (or Pellet) from the ontologies."""

from __future__ import annotations

import pytest

from demo2prog.ir.geometry import Pose
from demo2prog.ir.segments import CompositeAction, Segments
from demo2prog.kb import KnowledgeBase, OntologySource, UnknownName, classify_actions, resolve_ontology

PRODUCT = OntologySource(resolve_ontology("control_cabinet"), "test")


def _action(action_id: str, pick: str, place: str | None, acts_on=(), grasp="Tripod") -> CompositeAction:
    return CompositeAction(action_id, "right", 0, 1, [], grasp, pick, None, place, list(acts_on), Pose(), Pose(), Pose())


def _classify(objects: dict[str, str], actions: list[CompositeAction], extra=(), reasoner="hermit"):
    kb = KnowledgeBase([PRODUCT, *extra])
    for object_id, owl_class in objects.items():
        kb.add_object(object_id, owl_class)
    segments = Segments("test", 0, 0.3, [], actions)
    kb.add_actions(segments)
    return {a.action.id: a.owl_class for a in classify_actions(kb, segments, reasoner).actions}


OBJECTS = {
    "tb": "FeedThroughTerminalBlock",
    "rail": "DinRail",
    "eb": "EndBracket",
    "sd": "Screwdriver",
    "s1": "Screw",
    "holder": "ToolHolder",
    "tray": "Tray",
}


@pytest.mark.parametrize("reasoner", ["hermit", "pellet"])
def test_reasoner_classifies_by_the_dl_definitions(reasoner):
    classes = _classify(
        OBJECTS,
        [
            _action("insert", "tb", "rail"),
            _action("bracket", "eb", "rail"),  # not a TerminalBlock: stays general
            _action("block_to_tray", "tb", "tray"),  # not onto a DinRail
            _action("screw", "sd", "holder", acts_on=["s1"], grasp="SmallDiameter"),
            _action("screwdriver_moved", "sd", "holder"),  # touched no screw
            _action("dropped", "tb", None),  # placed on nothing: not a PickAndPlace
        ],
        reasoner=reasoner,
    )
    assert classes == {
        "insert": "InsertTerminalBlock",
        "bracket": "PickAndPlace",
        "block_to_tray": "PickAndPlace",
        "screw": "ScrewTighten",
        "screwdriver_moved": "PickAndPlace",
        "dropped": "CompositeAction",
    }


def _user_ontology(folder, name: str, body: str):
    """An OWL file importing the control-cabinet ontology, with `body` in it."""
    path = folder / f"{name}.owl"
    path.write_text(
        f"""<?xml version="1.0"?>
<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" xmlns:owl="http://www.w3.org/2002/07/owl#"
         xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#" xml:base="http://example.org/{name}">
  <owl:Ontology rdf:about="http://example.org/{name}">
    <owl:imports rdf:resource="http://demo2prog.org/ontology/control_cabinet"/>
  </owl:Ontology>
{body}</rdf:RDF>
"""
    )
    return path


def test_a_user_ontology_adds_an_action_without_code(tmp_path):
    """A new DL-defined class in a user OWL file changes the classification."""
    owl = _user_ontology(tmp_path, "brackets", """
  <owl:Class rdf:about="http://example.org/brackets#FitEndBracket">
    <rdfs:subClassOf rdf:resource="http://demo2prog.org/ontology/action#SkillBasedAction"/>
    <owl:equivalentClass><owl:Class><owl:intersectionOf rdf:parseType="Collection">
      <rdf:Description rdf:about="http://demo2prog.org/ontology/action#PickAndPlace"/>
      <owl:Restriction>
        <owl:onProperty rdf:resource="http://demo2prog.org/ontology/action#hasPickObject"/>
        <owl:someValuesFrom rdf:resource="http://demo2prog.org/ontology/control_cabinet#EndBracket"/>
      </owl:Restriction>
      <owl:Restriction>
        <owl:onProperty rdf:resource="http://demo2prog.org/ontology/action#hasPlaceObject"/>
        <owl:someValuesFrom rdf:resource="http://demo2prog.org/ontology/control_cabinet#DinRail"/>
      </owl:Restriction>
    </owl:intersectionOf></owl:Class></owl:equivalentClass>
  </owl:Class>
""")
    classes = _classify(OBJECTS, [_action("bracket", "eb", "rail")], extra=[OntologySource(owl, "test")])
    assert classes == {"bracket": "FitEndBracket"}


def test_unknown_class_is_reported():
    kb = KnowledgeBase([PRODUCT])
    with pytest.raises(UnknownName, match="class 'Widget' is not defined"):
        kb.add_object("w1", "Widget")
    with pytest.raises(UnknownName, match="not a kind of PhysicalObject"):
        kb.add_object("x", "GraspType")


def test_hostile_ids_become_safe_iris():
    kb = KnowledgeBase([PRODUCT])
    kb.add_object('tb"> <evil', "TerminalBlock")
    kb.add_object("tb_", "TerminalBlock")
    names = {i.name for i in kb.run.individuals()}
    assert all(name.replace("_", "").isalnum() for name in names)
    assert len(names) == 2


def test_reasoning_without_the_skill_nominals_infers_the_same_classes(monkeypatch):
    """classify() hides `performsSkill value` superclasses from the reasoner (they make
    HermiT slow and entail no types); the classes must be those of the full ontology."""
    actions = [
        _action("insert", "tb", "rail"),
        _action("bracket", "eb", "rail"),
        _action("screw", "sd", "holder", acts_on=["s1"], grasp="SmallDiameter"),
        _action("dropped", "tb", None),
    ]
    fast = _classify(OBJECTS, actions)
    monkeypatch.setattr(KnowledgeBase, "_skill_links", lambda self: [])
    assert _classify(OBJECTS, actions) == fast


def test_skill_nominals_stay_when_a_user_ontology_defines_a_class_by_its_skill(tmp_path):
    owl = _user_ontology(tmp_path, "by_skill", """
  <owl:Class rdf:about="http://example.org/by_skill#Insertion">
    <owl:equivalentClass><owl:Restriction>
      <owl:onProperty rdf:resource="http://demo2prog.org/ontology/skill#performsSkill"/>
      <owl:hasValue rdf:resource="http://demo2prog.org/ontology/control_cabinet#InsertTerminalBlockSkill"/>
    </owl:Restriction></owl:equivalentClass>
  </owl:Class>
""")
    kb = KnowledgeBase([PRODUCT, OntologySource(owl, "test")])
    assert kb._skill_links() == []  # performsSkill is used in a definition: the reasoner sees it all
    for object_id, owl_class in OBJECTS.items():
        kb.add_object(object_id, owl_class)
    segments = Segments("test", 0, 0.3, [], [_action("insert", "tb", "rail")])
    kb.add_actions(segments)
    classify_actions(kb, segments, "hermit")
    assert "Insertion" in kb.all_classes(kb.action_individual("insert"))
