"""Knowledge base: the demonstration's actions as OWL individuals, classified by a DL reasoner.

The KB is an owlready2 World holding the project's ontologies (ontology/), any product
ontologies the cell or the user names, the cell's objects and devices and the
recognised actions. One reasoner run (HermiT by default, or Pellet) classifies every
action; the class each action ends up in comes from the reasoner, never from Python
conditions. Lowering then queries the materialised KB with SPARQL.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import re
import sqlite3
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from demo2prog import reasoner_jvm
from demo2prog.diagnostics import DemoError
from demo2prog.ir.actions import ClassifiedAction, ClassifiedActions
from demo2prog.ir.segments import Segments
from demo2prog.kb_explain import Explained, explain, save_for_reasoner
from demo2prog.kb_input import Import, OntologyFile, read_ontology
from demo2prog.resources import ontology_dir

if TYPE_CHECKING:
    from demo2prog.segmentation import TableTop

BASE_ONTOLOGIES = ("skill", "grasp", "workcell", "action", "task")
OWL_ON_PROPERTY = "http://www.w3.org/2002/07/owl#onProperty"
DECLARATIVE_PREDICATES = {  # what may be said about performsSkill for _skill_links
    "http://www.w3.org/1999/02/22-rdf-syntax-ns#type",
    "http://www.w3.org/2000/01/rdf-schema#range",
    "http://www.w3.org/2000/01/rdf-schema#comment",
    "http://www.w3.org/2000/01/rdf-schema#label",
    "http://www.w3.org/2000/01/rdf-schema#seeAlso",
    "http://www.w3.org/2000/01/rdf-schema#isDefinedBy",
}
RUN_BASE = "http://demo2prog.org/run"
RUN_IRI = RUN_BASE + "#"
NS = {
    "act": "http://demo2prog.org/ontology/action#",
    "grasp": "http://demo2prog.org/ontology/grasp#",
    "skill": "http://demo2prog.org/ontology/skill#",
    "task": "http://demo2prog.org/ontology/task#",
    "wc": "http://demo2prog.org/ontology/workcell#",
    "run": RUN_IRI,
}
REASONERS = ("hermit", "pellet")
PLACEHOLDER_TRUE = "http://demo2prog.org/ontology/r#true"  # the object of a unary fact (planning/owl_to_pddl.py)
FACT_PROPERTIES = {  # WorldFact predicate -> the property of its triples
    "on": NS["wc"] + "isOn",
    "applied": NS["skill"] + "hasSkillApplied",
    "clear": NS["wc"] + "isClear",
    "holdsOne": NS["wc"] + "holdsOne",
    "closes": NS["wc"] + "closes",
}


class UnknownName(Exception):
    """A class, skill or grasp name the loaded ontologies do not define."""


class Inconsistent(Exception):
    """The reasoner found the KB inconsistent with this compile's individuals involved;
    `explanation` is HermiT's (kb_explain.py), `individuals` the recording's ids in it."""

    def __init__(self, reasoner: str, explanation: str, individuals: list[str]):
        super().__init__(f"{reasoner} found the knowledge base inconsistent")
        self.reasoner = reasoner
        self.axioms = [explanation]
        self.individuals = individuals  # ids of the objects and actions involved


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


@contextlib.contextmanager
def _quiet():
    """owlready2 prints a parser's traceback (sys.excepthook) before it raises: the
    error it raises is reported, its printout is not."""
    with contextlib.redirect_stderr(io.StringIO()):
        yield


@contextlib.contextmanager
def _own_temporary_folder():
    """owlready2 hands the KB to the reasoner in a temporary file that it leaves behind when
    the reasoner fails (an inconsistent KB): here it goes to a folder of ours, removed after."""
    previous = tempfile.tempdir
    with tempfile.TemporaryDirectory(prefix="demo2prog-reasoner-") as folder:
        tempfile.tempdir = folder
        try:
            yield
        finally:
            tempfile.tempdir = previous


def _parse_error(found: OntologyFile, message: str, traceback: str) -> DemoError:
    """`cannot load ontology (RDF/XML parsing error: <cause>)` at owlready2's line and column."""
    where = re.search(r"line (\d+)(?:, column (\d+))?", message)
    kind = re.search(r"[\w/-]+ parsing error", message)
    first = traceback.split("The above exception was the direct cause")[0].strip()  # the root of the chain
    cause = first.splitlines()[-1].split(": ", 1)[-1] if first else ""
    text = ": ".join(part for part in (kind.group(0) if kind else message, cause) if part)
    line, column = (int(where.group(1)), int(where.group(2) or 0) + 1) if where else (None, None)
    return found.error(f"cannot load ontology ({text[:200]})", line, column)


def sparql_prefixes() -> str:
    return "".join(f"PREFIX {prefix}: <{iri}>\n" for prefix, iri in NS.items())


def offline_imports() -> None:
    """owl:imports of the project's ontologies resolve to the shipped files, never to a download."""
    import owlready2

    folder = str(ontology_dir())
    if folder not in owlready2.onto_path:
        owlready2.onto_path.append(folder)


class KnowledgeBase:
    def __init__(self, extra: list[OntologySource], store: str | None = None, run_iri: str = RUN_IRI):
        """A KB in memory, or in an owlready2 SQLite quadstore shared by compiles (`store`):
        ontologies already in the store are not parsed again, and the individuals of this
        compile (under `run_iri`) replace those an earlier compile of it left there."""
        import owlready2  # loads the quadstore; the JVM only starts in classify()

        offline_imports()
        self._owl = owlready2
        self.world = self._open(store)
        self.store = store
        self.run_iri = run_iri
        self.ontology_iris: list[str] = []
        self.user_ontologies: list[OntologyFile] = []
        try:
            self._load_all([OntologySource(ontology_dir() / f"{n}.owl", "package") for n in BASE_ONTOLOGIES] + list(extra))
        except DemoError:
            self.world.close()
            raise
        self._forget_run()
        self.run = self.world.get_ontology(run_iri)
        with _quiet():  # owlready2 prints a warning for a cycle of subclasses (legal OWL)
            self._classes = self._index(self.world.classes())
            self._individuals = self._index(self.world.individuals())
        self._objects: dict[str, Any] = {}
        self._actions: dict[str, Any] = {}
        self._names: set[str] = set()

    # -- loading

    def _load_all(self, sources: list[OntologySource]) -> None:
        """The shipped ontologies by path, then the user's files, each read and checked
        first (kb_input.py) and every import of theirs available offline."""
        packaged = [s for s in dict.fromkeys(sources) if s.origin == "package"]
        for source in packaged:
            self._load(source)
        users = self._read_user_ontologies([s for s in dict.fromkeys(sources) if s.origin != "package" and s.path not in {p.path for p in packaged}])
        shipped = {self._shipped_iri(path) for path in ontology_dir().glob("*.owl")}
        for found in users:
            for imported in found.imports:
                self._check_import(found, imported, shipped | {u.iri for u in users})
        self._load_user_ontologies(users)

    def _read_user_ontologies(self, sources: list[OntologySource]) -> list[OntologyFile]:
        users: list[OntologyFile] = []
        for source in sources:
            found = read_ontology(source.path, self._shown(source))
            first = next((u for u in users if found.iri is not None and u.iri == found.iri), None)
            if first is not None:
                raise found.error(f"declares the ontology <{found.iri}>, as {first.shown} does")
            users.append(found)
        return users

    @staticmethod
    def _shown(source: OntologySource) -> str:
        packaged = source.path.parent == ontology_dir()
        return source.path.name if packaged or source.origin == "package" else str(source.path)

    @staticmethod
    def _shipped_iri(path: Path) -> str:
        return f"http://demo2prog.org/ontology/{path.stem}"

    def _check_import(self, found: OntologyFile, imported: Import, offline: set[str | None]) -> None:
        """Nothing is downloaded: an import names a shipped ontology, one of the user's
        files, or one the store holds."""
        iri = imported.iri.rstrip("#/")
        if iri in {o.rstrip("#/") for o in offline if o} or self._in_store(imported.iri):
            return
        if iri.startswith("file:"):
            advice = "a file by its path: import the ontology's IRI and list its file under 'ontologies:'"
        else:
            advice = "an ontology neither shipped nor listed: nothing is downloaded; list its file under 'ontologies:' (or --ontology)"
        raise found.error(f"imports <{imported.iri}>, {advice}", imported.line, imported.column)

    def _in_store(self, iri: str) -> bool:
        ontology = self.world.ontologies.get(iri) or self.world.ontologies.get(iri.rstrip("#/") + "#")
        return ontology is not None and ontology.loaded

    def _load_user_ontologies(self, users: list[OntologyFile]) -> None:
        """Every user ontology is marked loaded before any is parsed, so that their imports
        of one another (cycles included) find them instead of looking them up."""
        ontologies = [self.world.get_ontology(found.iri or found.path.as_uri()) for found in users]
        fresh = [not ontology.loaded for ontology in ontologies]
        for ontology in ontologies:
            ontology.loaded = True
        for found, ontology, parse in zip(users, ontologies, fresh):
            if parse:
                self._parse(found, ontology)
            self.ontology_iris.append(ontology.base_iri.rstrip("#/"))
            self.user_ontologies.append(found)

    def _open(self, store: str | None) -> Any:
        if not store:
            return self._owl.World()
        try:
            return self._owl.World(filename=store)
        except sqlite3.DatabaseError as error:  # locked by another compile, not a database, ...
            raise DemoError(store, f"cannot open the knowledge-base store ({error})") from None

    def _forget_run(self) -> None:
        """In a shared store: drop what an earlier compile of this demonstration asserted."""
        prefix = self.run_iri.rstrip("#")
        for ontology in list(self.world.ontologies.values()):
            if ontology.base_iri.startswith(prefix):
                for entity in list(ontology.individuals()):
                    self._owl.destroy_entity(entity)
                ontology.destroy()

    def save(self) -> None:
        """Commit a shared store."""
        if self.store:
            self.world.save()

    def close(self) -> None:
        """Release the store (an uncommitted compile leaves it as it was)."""
        self.world.close()

    def _load(self, source: OntologySource) -> None:
        """A shipped ontology, by its path (its imports are shipped files too)."""
        with _quiet():
            ontology = self.world.get_ontology(source.path.as_uri()).load(only_local=True)
        self.ontology_iris.append(ontology.base_iri.rstrip("#/"))

    def _parse(self, found: OntologyFile, ontology: Any) -> None:
        """owlready2 parses the checked bytes (it can still refuse an RDF construct: the
        error is its message, the cause the last line of the traceback it would print)."""
        printed = io.StringIO()
        try:
            with contextlib.redirect_stderr(printed):
                ontology.load(reload=True, fileobj=io.BytesIO(found.data), format=found.format)
        except Exception as error:  # owlready2 raises many parser error types
            raise _parse_error(found, " ".join(str(error).split()), printed.getvalue()) from None

    @staticmethod
    def _index(entities) -> dict[str, list[Any]]:
        """Short name -> the distinct entities of that name (an entity several ontologies
        mention is listed once)."""
        index: dict[str, list[Any]] = {}
        for entity in entities:
            same = index.setdefault(entity.name, [])
            if entity not in same:
                same.append(entity)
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

    def grasp_type(self, name: str) -> Any | None:
        """The grasp type class of a grasp classifier's class name (grasp.owl, or a user's
        class under grasp:GraspType); None for a name that is no grasp type."""
        root = self.world[NS["grasp"] + "GraspType"]
        found = [c for c in self._classes.get(name, []) if root in c.ancestors() and c is not root]
        return found[0] if len(found) == 1 else None

    def grasp_types_under(self, owl_class: Any) -> list[str]:
        """The names of the grasp types that are `owl_class` or below it (native SPARQL over
        the class hierarchy: `Power` gives SmallDiameter, MediumWrap, ...)."""
        rows = self.world.sparql(f"SELECT ?g WHERE {{ ?g <http://www.w3.org/2000/01/rdf-schema#subClassOf>* <{owl_class.iri}> }}")
        return sorted({g.name for (g,) in rows if isinstance(g, self._owl.ThingClass)})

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

    def add_capabilities(self, cell, specs: dict, objects: dict, table: TableTop | None = None) -> None:
        """canHandle and canReach from the cell's numbers (docs/knowledge-base.md):
        an end effector handles an object it can grasp (width, payload) or work on (the
        cell gives a working point); a robot reaches an object whose positions at rest
        (where it is picked, placed or worked on) all lie in its workspace box, and the
        `table` if the box's height range takes in the table top."""
        with self.run:
            if cell.dual_arm is not None:
                left, right = (self._objects[r] for r in (cell.dual_arm.left, cell.dual_arm.right))
                left.armPartnerOf, right.armPartnerOf = [right], [left]
            for robot in cell.robots:
                device = self._objects[robot.id]
                low, high = np.array(robot.limits.workspace_min), np.array(robot.limits.workspace_max)
                for object_id, track in objects.items():
                    rest = rest_positions(track)
                    if object_id in self._objects and np.all((rest >= low) & (rest <= high)) and (table is None or object_id != table.id):
                        device.canReach.append(self._objects[object_id])
                if table is not None and low[2] <= table.height <= high[2]:
                    device.canReach.append(self._objects[table.id])
                for tool_id in robot.tools:
                    tool = cell.end_effector(tool_id)
                    handled = [o for o in objects if o in self._objects and _handles(tool, specs.get(o))]
                    self._objects[tool_id].canHandle = [self._objects[o] for o in handled]

    def add_state(self, graph: str, facts: list) -> Any:
        """World-state facts as triples of their own named graph."""
        ontology = self.world.get_ontology(f"{self.run_iri.rstrip('#')}/{graph}#")
        self.add_facts(ontology, facts)
        return ontology

    def add_facts(self, ontology: Any, facts: list) -> None:
        """Facts (WorldFact) as triples of `ontology`: on(a, b) is `a wc:isOn b`,
        applied(skill, o) `o skill:hasSkillApplied skill`; the planner's cover facts
        (planning/supports.py) clear(o) `o wc:isClear r:true`, holdsOne(o) `o wc:holdsOne
        r:true` and closes(lid, c) `lid wc:closes c` (OWL to PDDL's mapping by arity)."""
        true = self.world._abbreviate(PLACEHOLDER_TRUE)
        for fact in facts:
            # Triples go straight into this graph: the same fact may stand in another graph too.
            if fact.predicate == "applied":
                skill_name, target = fact.arguments
                subject, obj = self._objects[target].storid, self.individual(skill_name, "skill").storid
            else:
                arguments = [self._objects[a].storid for a in fact.arguments]
                subject, obj = arguments[0], arguments[1] if len(arguments) == 2 else true
            ontology._add_obj_triple_spo(subject, self.world[FACT_PROPERTIES[fact.predicate]].storid, obj)

    def object_individual(self, object_id: str) -> Any:
        return self._objects[object_id]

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
                grasp_type = self.grasp_type(action.grasp_type)
                if grasp_type is not None:  # the hand's grasp in this action: an instance of its type
                    individual.hasGraspType = [grasp_type(self._fresh_name("grasp", action.id))]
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
        """One reasoner run; an inconsistent KB, a KB HermiT refuses or an action class
        that can have no member is a diagnostic with HermiT's explanation."""
        owl = self._owl
        reasoner_jvm.route_if_warm()
        try:
            with self._reasoner_view(), _quiet(), _own_temporary_folder():
                if reasoner == "pellet":
                    owl.sync_reasoner_pellet(self.world, infer_property_values=False, debug=0)
                else:
                    owl.sync_reasoner_hermit(self.world, infer_property_values=False, debug=0)
        except owl.OwlReadyInconsistentOntologyError:
            raise self._inconsistency(reasoner) from None
        except FileNotFoundError:
            raise DemoError("knowledge base", f"{reasoner} needs Java: no 'java' on PATH") from None
        except owl.OwlReadyJavaError as error:
            raise self._refusal(reasoner, str(error)) from None
        self._check_satisfiable(reasoner)

    @contextlib.contextmanager
    def _reasoner_view(self):
        """The KB as the reasoner gets it (and the explanation): without the skill
        nominals, with a class disjoint with itself said the way HermiT reads, and a
        grasp type named as a value said as the type it is."""
        with self._without_skill_nominals(), self._self_disjointness_as_complement(), self._grasp_values_as_types():
            yield

    @contextlib.contextmanager
    def _grasp_values_as_types(self):
        """`hasGraspType value G` with G a grasp type class reads `hasGraspType some G`.

        Grasp types were individuals, and ontologies written then (kitchen.owl's
        SqueezeSponge) say `value SmallDiameter`; they are classes now, and an action's
        grasp is an instance of its type, so under OWL's punning that value would be an
        individual of the same name that no action has. While the reasoner runs the
        restriction says what it meant; the KB keeps it as written."""
        restrictions = self._grasp_values()
        for restriction in restrictions:
            _ = restriction.value  # read while it is a value: owlready2 reads it lazily, by the restriction's type
            restriction.type = self._owl.SOME  # owlready2 rewrites the restriction's triples
        try:
            yield
        finally:
            for restriction in restrictions:
                restriction.type = self._owl.VALUE

    def _grasp_values(self) -> list[Any]:
        """The restrictions `hasGraspType value G`, G a grasp type class, wherever they are."""
        prop, root = self.world[NS["act"] + "hasGraspType"], self.world[NS["grasp"] + "GraspType"]
        if prop is None or root is None:
            return []
        types = {c.storid for c in root.descendants()}
        found = []
        for ontology in list(self.world.ontologies.values()):
            for bnode, _, _ in ontology._get_obj_triples_spo_spo(None, self._owl.owl_onproperty, prop.storid):
                if ontology._get_obj_triple_sp_o(bnode, self._owl.VALUE) in types:
                    found.append(ontology._parse_bnode(bnode))
        return found

    @contextlib.contextmanager
    def _self_disjointness_as_complement(self):
        """`C owl:disjointWith C` means C has no member. The OWL API reads it as a
        DisjointClasses axiom of one class, which HermiT rejects; while the reasoner runs
        it is `C ⊑ ¬C`, which says the same."""
        owl = self._owl
        stand_ins = []
        for ontology, storid in self._disjoint_with_themselves():
            owl_class = self.world._get_by_storid(storid)
            ontology._del_obj_triple_spo(storid, owl.owl_disjointwith, storid)
            with ontology:
                stand_in = owl.Not(owl_class)
                owl_class.is_a.append(stand_in)
            stand_ins.append((ontology, storid, owl_class, stand_in))
        try:
            yield
        finally:
            for ontology, storid, owl_class, stand_in in stand_ins:
                owl_class.is_a.remove(stand_in)
                ontology._add_obj_triple_spo(storid, owl.owl_disjointwith, storid)

    def _disjoint_with_themselves(self) -> list[tuple[Any, int]]:
        """(ontology, class) for each `C owl:disjointWith C` triple."""
        return [
            (ontology, subject)
            for ontology in list(self.world.ontologies.values())
            for subject, _, other in ontology._get_obj_triples_spo_spo(None, self._owl.owl_disjointwith, None)
            if other == subject
        ]

    def _explained(self, unsatisfiable: str | None = None) -> Explained:
        """HermiT's explanation of the inconsistency (or of why a class has no member)."""
        with tempfile.TemporaryDirectory(prefix="demo2prog-explain-") as folder:
            saved = Path(folder) / "kb.nt"
            with self._reasoner_view():
                save_for_reasoner(self.world, saved)
            explained = explain(saved, self.world, self._run_ids(), self.user_ontologies, unsatisfiable)
        for _, storid in self._disjoint_with_themselves():  # said as the user's file says it
            name = self.world._get_by_storid(storid).name
            explained.axioms = [a.replace(f"{name} SubClassOf not ({name})", f"{name} DisjointWith {name}") for a in explained.axioms]
        return explained

    def _run_ids(self) -> dict[str, str]:
        """IRI -> the recording's or the cell's id, for this compile's individuals."""
        return {individual.iri: key for key, individual in (self._objects | self._actions).items()}

    def _inconsistency(self, reasoner: str) -> Exception:
        """Inconsistent (the pipeline names the actions) when this compile's individuals
        are involved; else the ontologies alone contradict themselves: the user's file."""
        explained = self._explained()
        if explained.run_ids or explained.file is None:
            return Inconsistent(reasoner, explained.summary(), explained.run_ids)
        line, column = explained.where
        return explained.file.error(f"the ontologies are inconsistent ({reasoner}): {explained.summary()}", line, column)

    def _refusal(self, reasoner: str, java_text: str) -> DemoError:
        """What the reasoner would not reason with, in one line naming the user's file."""
        cause = re.search(r"Exception[^:\n]*: (?:Error: )?(.+)", java_text)
        message = " ".join((cause.group(1) if cause else java_text).split())
        iris = re.findall(r"<([^<>\s]+)>", message)
        message = re.sub(r"<([^<>\s]+)>", lambda m: re.split(r"[#/]", m.group(1).rstrip("#/"))[-1], message)[:240]
        for found in self.user_ontologies:
            places = [found.subjects[i] for i in iris if i in found.subjects]
            if places:
                return found.error(f"{reasoner} cannot reason with this ontology: {message}", *min(places))
        return DemoError("knowledge base", f"{reasoner} failed: {message}")

    def _check_satisfiable(self, reasoner: str) -> None:
        """An action class that can have no member is an error in the ontologies: no
        action would ever be classified as one."""
        action = self.world[NS["act"] + "Action"]
        empty = sorted((c for c in self.world.inconsistent_classes() if action in c.ancestors()), key=lambda c: c.iri)
        if not empty:
            return
        explained = self._explained(empty[0].iri)
        message = f"the action class {empty[0].name} can have no member ({reasoner}): {explained.summary()}"
        if explained.file is None:
            raise DemoError("knowledge base", message)
        raise explained.file.error(message, *explained.where)

    @contextlib.contextmanager
    def _without_skill_nominals(self):
        """Reason without the `SkillClass ⊑ performsSkill value skill` axioms.

        Their nominals make HermiT reason over every individual while it classifies
        (9x slower at 1,000 actions), and when performsSkill occurs nowhere else (no
        definition, domain, inverse or sub-property uses it) they entail nothing about
        classes or other properties: dropping them changes no inferred type. They are
        put back before anything reads the KB. If performsSkill is used otherwise, the
        reasoner gets everything."""
        links = self._skill_links()
        for owl_class, restriction in links:
            owl_class.is_a.remove(restriction)
        try:
            yield
        finally:
            for owl_class, restriction in links:
                owl_class.is_a.append(self._owl.Restriction(restriction.property, self._owl.VALUE, 0, restriction.value))

    def _skill_links(self) -> list[tuple[Any, Any]]:
        """(class, restriction) for each `performsSkill value` superclass, if the property
        is used nowhere else; else none."""
        owl = self._owl
        prop = self.world[NS["skill"] + "performsSkill"]
        if prop is None:
            return []
        links = [(c, r) for c in self.world.classes() for r in c.is_a if isinstance(r, owl.Restriction) and r.property is prop and r.type == owl.VALUE]
        mentions = list(self.world.sparql(f"SELECT ?s ?p WHERE {{ ?s ?p <{prop.iri}> }}"))
        about = {self._iri(p) for (p,) in self.world.sparql(f"SELECT ?p WHERE {{ <{prop.iri}> ?p ?o }}")}
        only_restrictions = len(mentions) == len(links) and all(self._iri(p) == OWL_ON_PROPERTY for _, p in mentions)
        declarative = about <= DECLARATIVE_PREDICATES
        ranges = tuple(r for r in prop.range if isinstance(r, owl.ThingClass))
        in_range = not ranges or all(isinstance(r.value, ranges) for _, r in links)
        return links if only_restrictions and declarative and in_range else []

    def _iri(self, term: Any) -> str:
        """SPARQL gives owlready2's built-in predicates as store ids."""
        if isinstance(term, int):
            return self.world._unabbreviate(term)
        return getattr(term, "iri", str(term))

    def sparql(self, query: str) -> list[list[Any]]:
        """Rows of a query; in a shared store, rows that mention another compile's
        individuals are dropped."""
        rows = self.world.sparql(sparql_prefixes() + query)
        return [row for row in rows if not any(self._foreign(value) for value in row)]

    def _foreign(self, value: Any) -> bool:
        iri = getattr(value, "iri", "")
        return iri.startswith(RUN_BASE) and not iri.startswith(self.run_iri)

    def object_id(self, individual: Any) -> str:
        return getattr(individual, "objectId", None) or individual.name

    def preferred_names(self) -> dict[str, str]:
        """IRI -> the id the cell or the recording gave the object or device."""
        return {individual.iri: object_id for object_id, individual in self._objects.items()}

    def object_ids(self) -> set[str]:
        return set(self._objects)

    def ancestors(self, class_name: str) -> list[str]:
        """The class and its named ancestors, most specific first (method resolution order)."""
        return [c.name for c in self.owl_class(class_name).mro() if isinstance(c, self._owl.ThingClass) and c is not self._owl.Thing]

    def expected_grasps(self, class_name: str) -> list[str]:
        """The grasp types the ontologies' defined actions take an object of this class
        with. Of the classes defined as an intersection with `hasPickObject some C` (the
        object's class a kind of C), those with the most specific C count: each names its
        `hasGraspType some G` or `value G`, G a grasp type or a category of them (`some
        Power`: every power grasp type). Empty if one of them names none (PutTeabag takes
        a teabag in any grasp), or if no definition is more specific than PickAndPlace's."""
        owl = self._owl
        pick = self.world[NS["act"] + "hasPickObject"]
        kinds = set(self.owl_class(class_name).ancestors())
        definitions: list[tuple[Any, list[str]]] = []  # (picked class, grasp types named)
        for definition in (e for c in self.world.classes() for e in c.equivalent_to if isinstance(e, owl.And)):
            restrictions = [r for r in definition.Classes if isinstance(r, owl.Restriction)]
            grasps = [g for r in restrictions for g in self._grasps_named(r)]
            definitions += [(r.value, grasps) for r in restrictions if r.property is pick and r.type == owl.SOME and r.value in kinds]
        picked = {c for c, _ in definitions}
        specific = [(c, grasps) for c, grasps in definitions if not any(c in other.ancestors() and c is not other for other in picked)]
        if not specific or any(not grasps for _, grasps in specific):
            return []
        return sorted({g for _, grasps in specific for g in grasps})

    def _grasps_named(self, restriction: Any) -> list[str]:
        """The grasp types a `hasGraspType` restriction takes: those under the class it
        names (`some G`, or `value G` said of a class), or the individual it names."""
        owl = self._owl
        if restriction.property is not self.world[NS["act"] + "hasGraspType"] or restriction.type not in (owl.SOME, owl.VALUE):
            return []
        if isinstance(restriction.value, owl.ThingClass):
            return self.grasp_types_under(restriction.value)
        return [restriction.value.name] if restriction.type == owl.VALUE and hasattr(restriction.value, "name") else []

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


REST_SPEED = 0.01  # m/s
REST_TIME = 0.5  # s: still for this long, an object is lying somewhere, not carried


def rest_positions(track) -> np.ndarray:
    from demo2prog.perception.filters import drop_short_runs

    if len(track.t_ns) < 2:
        return track.position
    t_s = (track.t_ns - track.t_ns[0]) * 1e-9
    speed = np.linalg.norm(np.gradient(track.position, t_s, axis=0), axis=1)
    still = drop_short_runs(speed < REST_SPEED, t_s, REST_TIME)
    still[[0, -1]] = True  # where it starts and ends
    return track.position[still]


def _handles(tool, spec) -> bool:
    if spec is None:
        return False
    if spec.place_offset is not None:  # a working point: a screw head, a button, a lever
        return True
    if not tool.max_width:
        return False
    if spec.grasp is not None:
        light_enough = not tool.max_payload or (spec.mass or 0.0) <= tool.max_payload
        return spec.grasp.width <= tool.max_width and light_enough
    if spec.two_arm_grasp is not None:  # carried by two arms: each takes half the weight
        light_enough = not tool.max_payload or (spec.mass or 0.0) / 2 <= tool.max_payload
        return spec.two_arm_grasp.width <= tool.max_width and light_enough
    return False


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
