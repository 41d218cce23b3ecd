"""Why the knowledge base is inconsistent, or a class unsatisfiable, in the user's terms.

HermiT itself finds the axioms (reasoner_jvm.explain: a minimal set of the KB's axioms
it still finds inconsistent); this module turns them into one line: the recording's
ids for the compile's individuals, and for each axiom the user ontology file that
describes one of its entities, with the line where it does.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from demo2prog import reasoner_jvm
from demo2prog.kb_input import OntologyFile
from demo2prog.resources import ontology_dir


@dataclass
class Explained:
    axioms: list[str]  # in Manchester syntax, with ids of the recording and the cell
    run_ids: list[str]  # objects and actions of the compile involved
    classes: list[str]
    individuals: list[str]  # individuals of the ontologies involved
    file: OntologyFile | None = None  # the user file the first of its axioms comes from
    where: tuple[int, int] | None = None  # the line and column in it
    found: bool = field(default=True)  # False: the reasoner gave no explanation

    def summary(self) -> str:
        """`axiom; axiom [classes A, B; individuals x]`"""
        because = "; ".join(self.axioms) if self.found else "no explanation available"
        named = [f"classes {', '.join(self.classes)}"] if self.classes else []
        named += [f"individuals {', '.join(self.individuals)}"] if self.individuals else []
        return because + (f" [{'; '.join(named)}]" if named else "")


def hermit_jvm_command() -> list[str]:
    """The JVM owlready2 runs HermiT in (java, memory, classpath): the warm server's key."""
    import owlready2
    import owlready2.reasoning as reasoning

    return [owlready2.JAVA_EXE, f"-Xmx{reasoning.JAVA_MEMORY}M", "-cp", reasoning._HERMIT_CLASSPATH]


def save_for_reasoner(world: Any, path: Path) -> None:
    """The KB as HermiT gets it from owlready2 (one N-Triples file, without owl:imports),
    but not what a reasoner inferred before: the explanation is of what was asserted."""
    import owlready2
    import owlready2.reasoning as reasoning

    asserted = {id(o): o for o in world.ontologies.values() if o.base_iri != reasoning._INFERRENCES_ONTOLOGY}
    with path.open("wb") as file:
        for ontology in asserted.values():
            ontology.save(file, format="ntriples", filter=lambda graph, s, p, o, d: p != owlready2.owl_imports, commit=False)


def explain(ntriples: Path, world: Any, run_ids: dict[str, str], users: list[OntologyFile], unsatisfiable: str | None = None) -> Explained:
    """HermiT's minimal explanation of the saved KB, described for the user."""
    axioms = reasoner_jvm.explain(hermit_jvm_command(), str(ntriples), unsatisfiable)
    if not axioms:
        return Explained([], [], [], [], found=False)
    mentioned = {iri for _, iris in axioms for iri in iris}
    local = {iri: _local_name(iri) for iri in mentioned}
    ids = {local[iri]: run_ids[iri] for iri in mentioned if iri in run_ids}
    texts = [_with_ids(text, ids) + _origin(iris, users, run_ids) for text, iris in axioms]
    classes = sorted({local[i] for i in mentioned if _is_class(world, i)})
    others = sorted({local[i] for i in mentioned if i not in run_ids and _is_individual(world, i)})
    file, where = _first_origin([iris for _, iris in axioms], users)
    return Explained(texts, sorted(set(ids.values())), classes, others, file, where)


def _local_name(iri: str) -> str:
    return re.split(r"[#/]", iri.rstrip("#/"))[-1] or iri


def _with_ids(text: str, ids: dict[str, str]) -> str:
    for name, object_id in ids.items():
        text = re.sub(rf"(?<![\w-]){re.escape(name)}(?![\w-])", object_id, text)
    return text


def _is_class(world: Any, iri: str) -> bool:
    import owlready2

    return isinstance(world[iri], owlready2.ThingClass) and world[iri] not in (owlready2.Thing, owlready2.Nothing)


def _is_individual(world: Any, iri: str) -> bool:
    import owlready2

    return isinstance(world[iri], owlready2.Thing)


def _users_first(users: list[OntologyFile]) -> list[OntologyFile]:
    """The user's own files before shipped ontologies a cell names."""
    return sorted(users, key=lambda found: found.path.parent == ontology_dir())


def _describing(iris: list[str], users: list[OntologyFile]) -> tuple[OntologyFile, tuple[int, int]] | None:
    for found in _users_first(users):
        place = found.place_of(set(iris))
        if place is not None:
            return found, place
    return None


def _origin(iris: list[str], users: list[OntologyFile], run_ids: dict[str, str]) -> str:
    """` (file.owl:12)`: the user file that describes an entity of the axiom, unless the
    axiom is about this compile's individuals (the demonstration says those)."""
    if any(iri in run_ids for iri in iris):
        return ""
    described = _describing(iris, users)
    if described is None or described[0].path.parent == ontology_dir():
        return ""
    found, (line, _) = described
    return f" ({found.path.name}:{line})"


def _first_origin(axioms: list[list[str]], users: list[OntologyFile]) -> tuple[OntologyFile | None, tuple[int, int] | None]:
    """The first user file (not a shipped one) that describes an entity of the explanation."""
    own = [found for found in users if found.path.parent != ontology_dir()]
    for iris in axioms:
        described = _describing(iris, own)
        if described is not None:
            return described
    return None, None
