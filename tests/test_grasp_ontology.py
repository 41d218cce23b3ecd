"""Grasp types in the ontology: every class of the grasp model an OWL class under its
Feix category, so that an action can be defined by a category ("any power grasp")."""

from __future__ import annotations

import pytest

from demo2prog import handmodel
from demo2prog.ir.geometry import Pose
from demo2prog.ir.segments import CompositeAction, Segments
from demo2prog.kb import NS, KnowledgeBase, OntologySource, classify_actions
from demo2prog.perception.grasp_model import shipped_classifier

# The GRASP taxonomy's categories of the types demonstrations show (Feix et al.).
CATEGORIES = {
    "Power": ["LargeDiameter", "SmallDiameter", "MediumWrap", "PowerSphere", "AdductedThumb", "IndexFingerExtension", "LightTool"],
    "Intermediate": ["Lateral", "Stick", "WritingTripod"],
    "Precision": ["Tripod", "TipPinch", "PrecisionSphere", "PalmarPinch", "PrismaticFourFinger"],
    "NonPrehensile": ["NoGrasp", "Point"],
}


def _definition(name: str, picked: str, grasp: str) -> str:
    """`name ≡ PickAndPlace ⊓ ∃hasPickObject.picked ⊓ grasp` (grasp: a restriction's body on hasGraspType)."""
    return f"""  <owl:Class rdf:about="&j;{name}">
    <owl:equivalentClass><owl:Class><owl:intersectionOf rdf:parseType="Collection">
      <rdf:Description rdf:about="&act;PickAndPlace"/>
      <owl:Restriction><owl:onProperty rdf:resource="&act;hasPickObject"/><owl:someValuesFrom rdf:resource="&j;{picked}"/></owl:Restriction>
      <owl:Restriction><owl:onProperty rdf:resource="&act;hasGraspType"/>{grasp}</owl:Restriction>
    </owl:intersectionOf></owl:Class></owl:equivalentClass>
  </owl:Class>
"""


JARS = (
    """<?xml version="1.0"?>
<!DOCTYPE rdf:RDF [
  <!ENTITY act "http://demo2prog.org/ontology/action#">
  <!ENTITY grasp "http://demo2prog.org/ontology/grasp#">
  <!ENTITY wc "http://demo2prog.org/ontology/workcell#">
  <!ENTITY j "http://example.org/jars#">
]>
<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#"
         xmlns:owl="http://www.w3.org/2002/07/owl#">
  <owl:Ontology rdf:about="http://example.org/jars">
    <owl:imports rdf:resource="http://demo2prog.org/ontology/action"/>
  </owl:Ontology>
  <owl:Class rdf:about="&j;Jar"><rdfs:subClassOf rdf:resource="&wc;Part"/></owl:Class>
  <owl:Class rdf:about="&j;Cap"><rdfs:subClassOf rdf:resource="&wc;Part"/></owl:Class>
  <owl:Class rdf:about="&j;Shelf"><rdfs:subClassOf rdf:resource="&wc;Fixture"/></owl:Class>
"""
    + _definition("CarryJar", "Jar", '<owl:someValuesFrom rdf:resource="&grasp;Power"/>')  # any power grasp
    + _definition("PinchCap", "Cap", '<owl:hasValue rdf:resource="&grasp;TipPinch"/>')  # as said when grasp types were individuals
    + "</rdf:RDF>\n"
)


@pytest.fixture
def jars(tmp_path):
    path = tmp_path / "jars.owl"
    path.write_text(JARS, encoding="utf-8")
    return OntologySource(path, "test")


def _action(action_id: str, pick: str, grasp: str) -> CompositeAction:
    return CompositeAction(action_id, "right", 0, 1, [], grasp, pick, None, "shelf", [], Pose(), Pose(), Pose())


def test_every_class_of_the_grasp_model_is_a_grasp_type_under_its_category():
    kb = KnowledgeBase([])
    try:
        prehensile, non_prehensile = kb.owl_class("Prehensile"), kb.owl_class("NonPrehensile")
        for category, names in CATEGORIES.items():
            for name in names:
                assert kb.owl_class(category) in kb.grasp_type(name).ancestors(), name
        for name in {*shipped_classifier().classes, *handmodel.GRASP_NAMES}:
            grasp_type = kb.grasp_type(name)
            assert grasp_type is not None, f"{name}: a class of the grasp model that ontology/grasp.owl lacks"
            shape = handmodel.GRASP_SHAPES.get(name)
            if shape is not None:  # the hand model says whether it holds
                assert (prehensile if shape.prehensile else non_prehensile) in grasp_type.ancestors(), name
        assert kb.grasp_type("RobotGripper") is None and kb.grasp_type("Power") is not None
    finally:
        kb.close()


@pytest.mark.parametrize("reasoner", ["hermit", "pellet"])
def test_an_action_defined_by_any_power_grasp(jars, reasoner):
    kb = KnowledgeBase([jars])
    try:
        for object_id, owl_class in {"jar": "Jar", "cap": "Cap", "shelf": "Shelf"}.items():
            kb.add_object(object_id, owl_class)
        actions = [
            _action("wrap", "jar", "MediumWrap"),
            _action("large", "jar", "LargeDiameter"),
            _action("ball", "jar", "PowerSphere"),
            _action("tripod", "jar", "Tripod"),  # a precision grasp: not a power one
            _action("key", "jar", "Lateral"),  # intermediate
            _action("pinch", "cap", "TipPinch"),  # `value TipPinch`, as ontologies said it when grasp types were individuals
            _action("cap_wrap", "cap", "MediumWrap"),
            _action("gripper", "jar", "RobotGripper"),  # no grasp type: no grasp asserted
        ]
        segments = Segments("test", 0, 0.3, [], actions)
        kb.add_actions(segments)
        classes = {a.action.id: a.owl_class for a in classify_actions(kb, segments, reasoner).actions}
        assert classes == {
            "wrap": "CarryJar", "large": "CarryJar", "ball": "CarryJar", "tripod": "PickAndPlace", "key": "PickAndPlace",
            "pinch": "PinchCap", "cap_wrap": "PickAndPlace", "gripper": "PickAndPlace",
        }  # fmt: skip
        # The reasoner's types, queried with owlready2's own SPARQL: the grasps of the actions in a power grasp.
        rows = kb.sparql("SELECT ?a WHERE { ?a act:hasGraspType ?g . ?g a ?t . ?t rdfs:subClassOf* grasp:Power }")
        assert sorted(kb.action_individual(a).name for a in ("wrap", "large", "ball", "cap_wrap")) == sorted(a.name for (a,) in rows)
        # The user's `value TipPinch` is read as the type while the reasoner runs, kept as written.
        pinch = kb.owl_class("PinchCap").equivalent_to[0].Classes[-1]
        assert pinch.type == kb._owl.VALUE and pinch.value is kb.grasp_type("TipPinch")
    finally:
        kb.close()


def test_the_grasp_types_a_part_is_expected_in(jars):
    kb = KnowledgeBase([jars])
    try:
        power = set(kb.expected_grasps("Jar"))
        assert set(CATEGORIES["Power"]) <= power and not power & {*CATEGORIES["Precision"], *CATEGORIES["Intermediate"], "NoGrasp"}
        assert kb.expected_grasps("Cap") == ["TipPinch"]
        assert set(kb.grasp_types_under(kb.world[NS["grasp"] + "Prehensile"])) >= {*CATEGORIES["Power"], *CATEGORIES["Precision"]}
    finally:
        kb.close()
