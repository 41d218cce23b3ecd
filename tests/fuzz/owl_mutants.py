"""Mutants of ontologies (RDF/XML text): malformed XML, entity bombs and external entities,
classes and individuals disjoint with themselves, unknown and odd imports, cycles, unknown
classes, a base IRI taken from a shipped ontology, odd bytes."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from hypothesis import strategies as st

from harness import EXAMPLES, ONTOLOGY
from hostile import UNICODE, index

SEEDS = {"duplo": ONTOLOGY / "duplo.owl", "kitchen": EXAMPLES / "kitchen" / "kitchen.owl"}
IMPORTS = ("http://example.org/no/such/ontology", "file:///etc/passwd", "missing.owl", "http://demo2prog.org/ontology/duplo",
           "", "urn:x", "http://demo2prog.org/ontology/task#Task")
BASES = ("http://demo2prog.org/ontology/action", "http://demo2prog.org/ontology/task", "", "not an iri", "file:///tmp/x")
OPS = ("truncate", "entity-bomb", "external-entity", "disjoint-self", "individual-disjoint-self", "import", "cycle",
       "unknown-class", "base", "garble-tag", "drop-close", "nul", "bad-utf8", "name")
CLOSE = "</rdf:RDF>"


@dataclass(frozen=True)
class OwlMutant:
    seed: str
    ops: tuple[tuple, ...]


@lru_cache(maxsize=None)
def seed_text(name: str) -> str:
    return SEEDS[name].read_text()


def owl_mutants(seeds: tuple[str, ...] = tuple(SEEDS), max_ops: int = 2) -> st.SearchStrategy[OwlMutant]:
    op = st.tuples(st.sampled_from(OPS), index(), st.sampled_from(IMPORTS + BASES), st.sampled_from(UNICODE))
    return st.builds(OwlMutant, st.sampled_from(seeds), st.lists(op, min_size=1, max_size=max_ops).map(tuple))


def classes(text: str) -> list[str]:
    """The IRIs (as written) of the classes the text declares."""
    found, at = [], 0
    while (at := text.find('<owl:Class rdf:about="', at)) >= 0:
        at += len('<owl:Class rdf:about="')
        found.append(text[at: text.index('"', at)])
    return found or ["#Thing"]


def render(mutant: OwlMutant) -> str:
    text = seed_text(mutant.seed)
    for kind, where, iri, name in mutant.ops:
        text = _OPS[kind](text, where, iri, name)
    return text


def _before_close(text: str, piece: str) -> str:
    at = text.rfind(CLOSE)
    return text[:at] + piece + "\n" + text[at:] if at >= 0 else text + piece


def _in_doctype(text: str, piece: str) -> str:
    at = text.find("]>")
    if at < 0:
        head = text.find("?>") + 2 if "?>" in text else 0
        return text[:head] + f"\n<!DOCTYPE rdf:RDF [\n{piece}\n]>" + text[head:]
    return text[:at] + piece + "\n" + text[at:]


def _entity_bomb(text: str, where: int, iri: str, name: str) -> str:
    entities = ['<!ENTITY lol0 "lollollollollollollollollollol">']
    entities += [f'<!ENTITY lol{i} "' + f"&lol{i - 1};" * 10 + '">' for i in range(1, 10)]
    text = _in_doctype(text, "\n".join(entities))
    return _before_close(text, '<owl:Class rdf:about="#Bomb"><rdfs:comment>&lol9;</rdfs:comment></owl:Class>')


def _external_entity(text: str, where: int, iri: str, name: str) -> str:
    text = _in_doctype(text, '<!ENTITY leak SYSTEM "file:///etc/hostname">')
    return _before_close(text, '<owl:Class rdf:about="#Leak"><rdfs:comment>&leak;</rdfs:comment></owl:Class>')


def _pick(text: str, where: int) -> str:
    found = classes(text)
    return found[where % len(found)]


def _disjoint_self(text: str, where: int, iri: str, name: str) -> str:
    cls = _pick(text, where)
    return _before_close(text, f'<owl:Class rdf:about="{cls}"><owl:disjointWith rdf:resource="{cls}"/></owl:Class>')


def _individual_disjoint_self(text: str, where: int, iri: str, name: str) -> str:
    cls = _pick(text, where)
    return _before_close(text, f'<owl:Class rdf:about="{cls}"><owl:disjointWith rdf:resource="{cls}"/></owl:Class>\n'
                               f'<owl:NamedIndividual rdf:about="#fuzzed"><rdf:type rdf:resource="{cls}"/></owl:NamedIndividual>')


def _import(text: str, where: int, iri: str, name: str) -> str:
    return text.replace("</owl:Ontology>", f'<owl:imports rdf:resource="{iri}"/></owl:Ontology>', 1)


def _cycle(text: str, where: int, iri: str, name: str) -> str:
    a, b = _pick(text, where), _pick(text, where + 1)
    return _before_close(text, f'<owl:Class rdf:about="{a}"><rdfs:subClassOf rdf:resource="{b}"/></owl:Class>'
                               f'<owl:Class rdf:about="{b}"><rdfs:subClassOf rdf:resource="{a}"/></owl:Class>')


def _unknown_class(text: str, where: int, iri: str, name: str) -> str:
    cls = _pick(text, where)
    return _before_close(text, f'<owl:Class rdf:about="{cls}"><rdfs:subClassOf rdf:resource="http://nowhere.example/#Nothing"/></owl:Class>')


def _base(text: str, where: int, iri: str, name: str) -> str:
    start = text.find('xml:base="')
    if start < 0:
        return text
    start += len('xml:base="')
    end = text.index('"', start)
    return text[:start] + iri + text[end:]


def _garble_tag(text: str, where: int, iri: str, name: str) -> str:
    at = text.find("<owl:", where % max(len(text), 1))
    return text if at < 0 else text[:at] + "<owl:Garbled" + text[at + len("<owl:Class"):]


def _drop_close(text: str, where: int, iri: str, name: str) -> str:
    return text.replace(CLOSE, "")


def _insert(text: str, where: int, piece: str) -> str:
    at = where % (len(text) + 1)
    return text[:at] + piece + text[at:]


def _name(text: str, where: int, iri: str, name: str) -> str:
    """A class with a hostile name (escaped for XML, so the file stays well-formed)."""
    escaped = name.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;").replace("\x00", "").replace("\x1b", "")
    cls = _pick(text, where)
    return _before_close(text, f'<owl:Class rdf:about="#{escaped}"><rdfs:subClassOf rdf:resource="{cls}"/></owl:Class>')


_OPS = {
    "truncate": lambda text, where, iri, name: text[: where % (len(text) + 1)],
    "entity-bomb": _entity_bomb,
    "external-entity": _external_entity,
    "disjoint-self": _disjoint_self,
    "individual-disjoint-self": _individual_disjoint_self,
    "import": _import,
    "cycle": _cycle,
    "unknown-class": _unknown_class,
    "base": _base,
    "garble-tag": _garble_tag,
    "drop-close": _drop_close,
    "nul": lambda text, where, iri, name: _insert(text, where, "\x00"),
    "bad-utf8": lambda text, where, iri, name: _insert(text, where, "\udcfe"),
    "name": _name,
}


def encode(text: str) -> bytes:
    return text.encode("utf-8", "surrogateescape")


def seed_path(name: str) -> Path:
    return SEEDS[name]
