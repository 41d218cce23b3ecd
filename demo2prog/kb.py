"""Knowledge base: the demonstration's actions as OWL individuals, classified by a DL reasoner.

The KB is an owlready2 World holding the project's ontologies (ontology/), any product
ontologies the cell or the user names, the cell's objects and devices and the
recognised actions. One reasoner run (HermiT by default, or Pellet) classifies every
action; the class each action ends up in comes from the reasoner, never from Python
conditions. Lowering then queries the materialised KB with SPARQL.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from demo2prog.diagnostics import DemoError
from demo2prog.ir.actions import ClassifiedAction, ClassifiedActions
from demo2prog.ir.segments import Segments
from demo2prog.resources import ontology_dir

BASE_ONTOLOGIES = ("skill", "grasp", "workcell", "action", "task")
RUN_IRI = "http://demo2prog.org/run#"
NS = {
    "act": "http://demo2prog.org/ontology/action#",
    "grasp": "http://demo2prog.org/ontology/grasp#",
    "skill": "http://demo2prog.org/ontology/skill#",
    "task": "http://demo2prog.org/ontology/task#",
    "wc": "http://demo2prog.org/ontology/workcell#",
    "run": RUN_IRI,
}
REASONERS = ("hermit", "pellet")


class UnknownName(Exception):
    """A class, skill or grasp name the loaded ontologies do not define."""


@dataclass(frozen=True)
class OntologySource:
    path: Path
    origin: str  # what named it: "package", the cell file, or "--ontology"


def resolve_ontology(name: str, relative_to: Path | None = None) -> Path | None:
    """A package ontology by name (`control_cabinet`) or a file path."""
    packaged = ontology_dir() / f"{name}.owl"
    if packaged.is_file():
        return packaged
    candidate = Path(name) if relative_to is None else relative_to / name
    return candidate.resolve() if candidate.is_file() else None


def sparql_prefixes() -> str:
    return "".join(f"PREFIX {prefix}: <{iri}>\n" for prefix, iri in NS.items())


class KnowledgeBase:
    def __init__(self, extra: list[OntologySource]):
        import owlready2  # loads the quadstore; the JVM only starts in classify()

        self._owl = owlready2
        self.world = owlready2.World()
        self.ontology_iris: list[str] = []
        for name in BASE_ONTOLOGIES:
            self._load(OntologySource(ontology_dir() / f"{name}.owl", "package"))
        seen = set()
        for source in extra:
            if source.path in seen:
                continue
            seen.add(source.path)
            self._load(source)
        self.run = self.world.get_ontology(RUN_IRI)
        self._classes = self._index(self.world.classes())
        self._individuals = self._index(self.world.individuals())
        self._objects: dict[str, Any] = {}
        self._actions: dict[str, Any] = {}
        self._names: set[str] = set()

    # -- loading

    def _load(self, source: OntologySource) -> None:
        try:
            ontology = self.world.get_ontology(source.path.as_uri()).load(only_local=True)
        except Exception as error:  # owlready2 raises many parser error types
            message = " ".join(str(error).split()) or type(error).__name__
            raise DemoError(str(source.path.name if source.origin == "package" else source.path),
                            f"cannot load ontology ({message})") from None
        self.ontology_iris.append(ontology.base_iri.rstrip("#/"))

    @staticmethod
    def _index(entities) -> dict[str, list[Any]]:
        index: dict[str, list[Any]] = {}
        for entity in entities:
            index.setdefault(entity.name, []).append(entity)
        return index

    def owl_class(self, name: str) -> Any:
        """A class by short name (`TerminalBlock`) or by full IRI."""
        if "://" in name:
            found = self.world[name]
            if found is None:
                raise UnknownName(f"class <{name}> is not defined by the loaded ontologies")
            return found
        matches = self._classes.get(name, [])
        if not matches:
            raise UnknownName(f"class '{name}' is not defined by the loaded ontologies")
        if len(matches) > 1:
            iris = ", ".join(sorted(c.iri for c in matches))
            raise UnknownName(f"class name '{name}' is ambiguous ({iris}); use the full IRI")
        return matches[0]

    def individual(self, name: str, kind: str) -> Any:
        matches = self._individuals.get(name, [])
        if len(matches) != 1:
            raise UnknownName(f"{kind} '{name}' is not defined by the loaded ontologies")
        return matches[0]

    def is_subclass(self, name: str, ancestor: str) -> bool:
        return self.owl_class(ancestor) in self.owl_class(name).ancestors()

    # -- asserting facts

    def _fresh_name(self, prefix: str, key: str) -> str:
        """An IRI fragment for a user-given id: safe characters only, unique."""
        safe = re.sub(r"[^A-Za-z0-9_]", "_", key)[:40]
        name = f"{prefix}_{safe}"
        if safe != key or name in self._names:
            name += "_" + hashlib.sha1(key.encode()).hexdigest()[:6]
        self._names.add(name)
        return name

    def add_object(self, object_id: str, class_name: str) -> None:
        owl_class = self.owl_class(class_name)
        wc = self.world[NS["wc"] + "PhysicalObject"]
        if wc not in owl_class.ancestors():
            raise UnknownName(f"class '{class_name}' is not a kind of PhysicalObject")
        with self.run:
            individual = owl_class(self._fresh_name("obj", object_id))
            individual.objectId = object_id
        self._objects[object_id] = individual

    def add_device(self, device_id: str, class_name: str, skills: list[str], mounted_on: str | None) -> None:
        owl_class = self.owl_class(class_name)
        with self.run:
            individual = owl_class(self._fresh_name("dev", device_id))
            individual.objectId = device_id
            individual.offersSkill = [self.individual(s if s.endswith("Skill") else s + "Skill", "skill") for s in skills]
            if mounted_on is not None:
                individual.isSubDeviceOf = [self._objects[mounted_on]]
        self._objects[device_id] = individual

    def add_actions(self, segments: Segments) -> None:
        act = self._namespace("act")
        primitives = {p.id: p for p in segments.primitives}
        with self.run:
            for action in segments.actions:
                individual = act.CompositeAction(self._fresh_name("action", action.id))
                if action.pick_object is not None:
                    individual.hasPickObject = [self._objects[action.pick_object]]
                if action.place_object is not None:
                    individual.hasPlaceObject = [self._objects[action.place_object]]
                individual.actsOn = [self._objects[o] for o in action.acts_on]
                if action.grasp_type in self._individuals:
                    individual.hasGraspType = [self.individual(action.grasp_type, "grasp type")]
                if action.motion is not None:
                    individual.hasMotion = [self.individual(action.motion, "motion")]
                individual.hand = action.hand
                individual.startTime = round((action.start_ns - segments.start_ns) / 1e9, 3)
                individual.endTime = round((action.end_ns - segments.start_ns) / 1e9, 3)
                individual.hasPrimitive = [self._primitive(primitives[p], act) for p in action.primitives]
                self._actions[action.id] = individual

    def _primitive(self, primitive, act) -> Any:
        individual = getattr(act, primitive.kind.value)(self._fresh_name("primitive", primitive.id))
        if primitive.performs_on is not None:
            individual.performsOn = [self._objects[primitive.performs_on]]
        return individual

    def _namespace(self, prefix: str):
        return self.world.get_namespace(NS[prefix])

    # -- reasoning and queries

    def classify(self, reasoner: str = "hermit") -> None:
        owl = self._owl
        try:
            if reasoner == "pellet":
                owl.sync_reasoner_pellet(self.world, infer_property_values=False, debug=0)
            else:
                owl.sync_reasoner_hermit(self.world, infer_property_values=False, debug=0)
        except owl.OwlReadyInconsistentOntologyError:
            raise DemoError("knowledge base", f"{reasoner} found the ontologies and the demonstration inconsistent") from None
        except FileNotFoundError:
            raise DemoError("knowledge base", f"{reasoner} needs Java: no 'java' on PATH") from None
        except owl.OwlReadyJavaError as error:
            raise DemoError("knowledge base", f"{reasoner} failed: {' '.join(str(error).split())[:300]}") from None

    def sparql(self, query: str) -> list[list[Any]]:
        return list(self.world.sparql(sparql_prefixes() + query))

    def object_id(self, individual: Any) -> str:
        return getattr(individual, "objectId", None) or individual.name

    def object_ids(self) -> set[str]:
        return set(self._objects)

    def ancestors(self, class_name: str) -> list[str]:
        """The class and its named ancestors, most specific first (method resolution order)."""
        return [c.name for c in self.owl_class(class_name).mro() if isinstance(c, self._owl.ThingClass) and c is not self._owl.Thing]

    def object_class(self, object_id: str) -> str:
        """The most specific class of a cell or recording object."""
        return self.most_specific_classes(self._objects[object_id])[0]

    def action_individual(self, action_id: str) -> Any:
        return self._actions[action_id]

    def most_specific_classes(self, individual: Any) -> list[str]:
        named = [c for c in individual.is_a if isinstance(c, self._owl.ThingClass)]
        specific = [c for c in named if not any(c in other.ancestors() and c is not other for other in named)]
        return sorted(c.name for c in specific)

    def all_classes(self, individual: Any) -> list[str]:
        names = set()
        for owl_class in individual.is_a:
            if isinstance(owl_class, self._owl.ThingClass):
                names |= {c.name for c in owl_class.ancestors() if c is not self._owl.Thing}
        return sorted(names)


def classify_actions(kb: KnowledgeBase, segments: Segments, reasoner: str) -> ClassifiedActions:
    """Run the reasoner once and read back the class of every action."""
    kb.classify(reasoner)
    result = ClassifiedActions(
        source=segments.source, start_ns=segments.start_ns, reasoner=reasoner, ontologies=sorted(kb.ontology_iris)
    )
    for action in segments.actions:
        individual = kb.action_individual(action.id)
        classes = kb.most_specific_classes(individual)
        if len(classes) > 1:
            result.warnings.append(f"{action.id}: the reasoner puts it in several unrelated classes ({', '.join(classes)}); using {classes[0]}")
        owl_class = classes[0] if classes else "CompositeAction"
        if owl_class == "CompositeAction":
            result.warnings.append(f"{action.id}: not a PickAndPlace (no object it was put on); no robot task")
        result.actions.append(
            ClassifiedAction(action=action, owl_class=owl_class, inferred_classes=kb.all_classes(individual), individual=individual.name)
        )
    return result
