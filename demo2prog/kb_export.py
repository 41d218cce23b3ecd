"""The materialised knowledge base as Turtle (`compile --emit-kb FILE.ttl`).

Every ontology of the world (the project's, the product's, the cell and the
demonstration's individuals, the reasoner's inferences, the state graphs) is written as
one Turtle document: subjects sorted, rdf:type first, the project's prefixes. The
graphs are merged; blank nodes keep owlready2's stable labels, so the same compile
writes the same bytes.
"""

from __future__ import annotations

import io
import re
from collections import defaultdict
from typing import Any

from demo2prog.kb import NS, RUN_BASE

PREFIXES = {
    "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
    "rdfs": "http://www.w3.org/2000/01/rdf-schema#",
    "owl": "http://www.w3.org/2002/07/owl#",
    "xsd": "http://www.w3.org/2001/XMLSchema#",
    **{k: v for k, v in NS.items() if k != "run"},
}
OWLREADY_GRAPHS = {"http://anonymous/", "http://inferrences/"}  # owlready2's own, for blank nodes and inferences
TRIPLE = re.compile(r"^(\S+)\s+(\S+)\s+(.+?)\s*\.\s*$")
RDF_TYPE = "<http://www.w3.org/1999/02/22-rdf-syntax-ns#type>"


def turtle(world: Any, run_namespace: str) -> str:
    """The world's triples about this compile. In a shared store, other compiles'
    individuals are left out; so are the local file IRIs ontologies were loaded from."""
    triples: set[tuple[str, str, str]] = set()
    for ontology in list(world.ontologies.values()):
        buffer = io.BytesIO()
        ontology.save(buffer, format="ntriples")
        for line in buffer.getvalue().decode("utf-8").splitlines():
            match = TRIPLE.match(line)
            if match and not any(_elsewhere(term, run_namespace) for term in match.groups()):
                triples.add(match.groups())
    prefixes = {**_ontology_prefixes(world, run_namespace), **PREFIXES, "run": run_namespace}
    by_subject: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for s, p, o in triples:
        by_subject[s].append((p, o))
    lines = [f"@prefix {name}: <{iri}> ." for name, iri in sorted(prefixes.items())] + [""]
    for subject in sorted(by_subject, key=lambda s: (s.startswith("_:"), s)):
        pairs = sorted(by_subject[subject], key=lambda po: (po[0] != RDF_TYPE, po[0], po[1]))
        body = " ;\n    ".join(f"{_term(p, prefixes, predicate=True)} {_term(o, prefixes)}" for p, o in pairs)
        lines.append(f"{_term(subject, prefixes)}\n    {body} .")
    return "\n".join(lines) + "\n"


def _ontology_prefixes(world: Any, run_namespace: str) -> dict[str, str]:
    """A prefix for every loaded ontology's namespace, named by its last path segment."""
    out: dict[str, str] = {}
    for base in sorted({o.base_iri for o in world.ontologies.values()} - set(PREFIXES.values()) - OWLREADY_GRAPHS):
        name = re.split(r"[#/]", base.rstrip("#/"))[-1].lower()
        if re.fullmatch(r"[a-z][a-z0-9_]*", name) and not _elsewhere(f"<{base}>", run_namespace) and not base.startswith(RUN_BASE):
            out.setdefault(name, base)
    return out


def _elsewhere(term: str, run_namespace: str) -> bool:
    return term.startswith("<file:") or (term.startswith("<" + RUN_BASE) and not term.startswith("<" + run_namespace))


def _term(term: str, prefixes: dict[str, str], predicate: bool = False) -> str:
    if predicate and term == RDF_TYPE:
        return "a"
    if term.startswith("<") and term.endswith(">"):
        iri = term[1:-1]
        for name, namespace in prefixes.items():
            local = iri[len(namespace):]
            if iri.startswith(namespace) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", local or "-"):
                return f"{name}:{local}"
        return term
    literal = re.fullmatch(r'(".*")\^\^<(.+)>', term)
    if literal:
        return f"{literal.group(1)}^^{_term('<' + literal.group(2) + '>', prefixes)}"
    return term
