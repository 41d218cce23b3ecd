"""Ontology files checked before owlready2 parses them (docs/knowledge-base.md, "Hostile ontology files").

owlready2 prints a parser's traceback, parses anything that is not XML as N-Triples,
accepts XML that is not RDF as an empty ontology, lets the XML parser expand DTD
entities and downloads what a file imports. Every user ontology therefore goes
through `read_ontology` first: one read of a bounded size, one pass of the XML parser
(expat) that refuses what owlready2 must not see and records the ontology's IRI, its
imports and where each subject is defined. A problem is a DemoError at the line and
column where the parser found it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urljoin
from xml.parsers import expat

from demo2prog.diagnostics import DemoError, Location, line_and_column

MAX_BYTES = 64 * 1024 * 1024  # an ontology file of more is refused (owlready2 holds it all in memory)
MAX_DEPTH = 500  # XML elements nested deeper are refused (class expressions that deep are a fuzzer's)
MAX_ENTITY_CHARS = 1024  # a DTD entity is an abbreviation (an IRI), not a document
MAX_EXPANSION = 4 * 1024 * 1024  # characters all entity references may add together

RDF = "http://www.w3.org/1999/02/22-rdf-syntax-ns#"
OWL = "http://www.w3.org/2002/07/owl#"
XML_BASE = "http://www.w3.org/XML/1998/namespace base"
ROOTS = {f"{RDF} RDF": "rdfxml", f"{OWL} Ontology": "owlxml"}
SUBJECT_ATTRIBUTES = (f"{RDF} about", f"{RDF} ID", "IRI")  # RDF/XML, and OWL/XML's <Class IRI=...>
NTRIPLE = re.compile(
    r'\s*(<[^<>"{}|^`\\\s]*>|_:\S+)\s+<[^<>"{}|^`\\\s]*>\s+'
    r'(<[^<>"{}|^`\\\s]*>|_:\S+|"(?:[^"\\]|\\.)*"(?:\^\^<[^<>\s]*>|@[A-Za-z0-9-]+)?)\s*\.\s*(#.*)?'
)
NT_IMPORT = re.compile(rf"\s*<([^>]*)>\s+<{re.escape(OWL)}imports>\s+<([^>]*)>")
NT_ONTOLOGY = re.compile(rf"\s*<([^>]*)>\s+<{re.escape(RDF)}type>\s+<{re.escape(OWL)}Ontology>")


@dataclass
class Import:
    iri: str
    line: int
    column: int


@dataclass
class Description:
    """One top-level element of the file (an N-Triples line): the entity it is about,
    where it starts and every IRI inside it."""

    subject: str
    line: int
    column: int
    mentions: set[str] = field(default_factory=set)


@dataclass
class OntologyFile:
    """A user ontology as read: its bytes for owlready2 and what the checking pass saw."""

    path: Path
    shown: str  # the name diagnostics give it
    data: bytes
    format: str  # rdfxml, owlxml or ntriples
    iri: str | None = None  # the ontology's own IRI, if it declares one
    imports: list[Import] = field(default_factory=list)
    subjects: dict[str, tuple[int, int]] = field(default_factory=dict)  # IRI -> where the file first describes it
    descriptions: list[Description] = field(default_factory=list)

    def place_of(self, iris: set[str]) -> tuple[int, int] | None:
        """Where the file says something about these entities: the description of one of
        them that mentions most of them (an axiom is written inside its subject's)."""
        about = [d for d in self.descriptions if d.subject in iris]
        if not about:
            return None
        best = max(about, key=lambda d: len(d.mentions & iris))  # the first of the best
        return best.line, best.column

    def error(self, message: str, line: int | None = None, column: int | None = None) -> DemoError:
        return DemoError(self.shown, message, Location(line=line, column=column) if line is not None else None)


def read_ontology(path: Path, shown: str) -> OntologyFile:
    """The file's bytes and what they hold; a DemoError if they are not an ontology demo2prog reads."""
    data = _read_bounded(path, shown)
    text_start = data.lstrip(b"\xef\xbb\xbf \t\r\n")
    if not text_start:
        raise DemoError(shown, "the ontology file is empty")
    if text_start.startswith(b"<") and not _looks_like_ntriples(text_start):
        return _check_xml(OntologyFile(path, shown, data, "rdfxml"))
    return _check_ntriples(OntologyFile(path, shown, data, "ntriples"))


def _read_bounded(path: Path, shown: str) -> bytes:
    try:
        if path.is_dir():
            raise DemoError(shown, "is a directory, not an ontology file")
        if not path.exists():
            raise DemoError(shown, "no such ontology file")
        if not path.is_file():  # a FIFO or a device would block the read or never end
            raise DemoError(shown, "is not a regular file")
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise DemoError(shown, f"the ontology file is {size / 2**20:.0f} MiB; at most {MAX_BYTES // 2**20} MiB are read")
        with path.open("rb") as file:
            data = file.read(MAX_BYTES + 1)
    except OSError as error:
        raise DemoError(shown, f"cannot read the ontology file ({error.strerror or error})") from None
    if len(data) > MAX_BYTES:  # grew since stat, or a device that has no size
        raise DemoError(shown, f"the ontology file is more than {MAX_BYTES // 2**20} MiB")
    return data


def _looks_like_ntriples(start: bytes) -> bool:
    first = start.split(b"\n", 1)[0].rstrip()
    return first.endswith(b".") and not first.startswith((b"<?", b"<!"))


# -- N-Triples


def _check_ntriples(found: OntologyFile) -> OntologyFile:
    text = _utf8(found)
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if not NTRIPLE.fullmatch(line):
            what = "an N-Triples triple" if number > 1 else "RDF/XML, OWL/XML or N-Triples (the formats owlready2 reads)"
            raise found.error(f"not {what}", number, 1)
        if (imported := NT_IMPORT.match(line)) is not None:
            found.imports.append(Import(imported.group(2), number, 1))
        elif found.iri is None and (ontology := NT_ONTOLOGY.match(line)) is not None:
            found.iri = ontology.group(1)
        terms = [t[1:-1] for t in re.findall(r"<[^<>\s]*>", line)]
        if line.lstrip().startswith("<"):
            found.subjects.setdefault(terms[0], (number, 1))
            found.descriptions.append(Description(terms[0], number, 1, set(terms)))
    return found


def _utf8(found: OntologyFile) -> str:
    try:
        return found.data.decode("utf-8")
    except UnicodeDecodeError as error:
        line, column = line_and_column(found.data, error.start)
        raise found.error(f"not UTF-8 (byte 0x{found.data[error.start]:02x}); declare the file's encoding or convert it", line, column) from None




# -- XML


def _check_xml(found: OntologyFile) -> OntologyFile:
    if _declared_encoding(found.data) in (None, "utf-8", "utf8"):
        _utf8(found)
    reader = _XmlPass(found)
    try:
        reader.parser.Parse(found.data, True)
    except expat.ExpatError as error:
        raise found.error(f"not well-formed XML ({expat.ErrorString(error.code)})", error.lineno, error.offset + 1) from None
    except _Refused as refused:
        raise found.error(str(refused), reader.parser.CurrentLineNumber, reader.parser.CurrentColumnNumber + 1) from None
    except (LookupError, ValueError) as error:  # an encoding Python does not know
        raise found.error(f"cannot decode the XML ({error})", 1, 1) from None
    if reader.root is None:
        raise found.error("no XML element in the file", 1, 1)
    return found


def _declared_encoding(data: bytes) -> str | None:
    declaration = re.match(rb"(?:\xef\xbb\xbf)?\s*<\?xml[^>]*?encoding\s*=\s*[\"']([A-Za-z0-9._-]+)[\"']", data)
    return declaration.group(1).decode().lower() if declaration else None


class _Refused(Exception):
    """Raised inside an expat handler: the file holds what demo2prog does not read."""


class _XmlPass:
    """One expat pass over an XML ontology, with handlers that check it and take notes."""

    def __init__(self, found: OntologyFile):
        self.found = found
        self.parser = expat.ParserCreate(namespace_separator=" ")
        self.parser.StartElementHandler = self._start
        self.parser.EndElementHandler = self._end
        self.parser.CharacterDataHandler = self._text
        self.parser.EntityDeclHandler = self._entity
        self.parser.EndDoctypeDeclHandler = self._check_expansion
        self.parser.ExternalEntityRefHandler = self._external  # never fetched
        self.parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
        self.root: str | None = None
        self.depth = 0
        self.bases: list[str] = []
        self.entities: dict[str, int] = {}  # name -> length of its text
        self.description: Description | None = None  # of the current top-level element
        self.in_import = False  # inside OWL/XML's <Import>
        self.import_text = ""

    def _here(self) -> tuple[int, int]:
        return self.parser.CurrentLineNumber, self.parser.CurrentColumnNumber + 1

    def _start(self, name: str, attributes: dict[str, str]) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise _Refused(f"XML nested deeper than {MAX_DEPTH} elements")
        if self.root is None:
            self._check_root(name, attributes)
        parent = self.bases[-1] if self.bases else ""
        self.bases.append(urljoin(parent, attributes[XML_BASE]) if XML_BASE in attributes else parent)
        if self.depth == 2:
            self.description = None
        elif self.depth > 2 and " " in name:
            self._mention(name.replace(" ", ""))  # a property element is an entity too
        if self.found.format == "rdfxml":
            self._rdf_element(name, attributes)
        else:
            self._owlxml_element(name, attributes)

    def _check_root(self, name: str, attributes: dict[str, str]) -> None:
        self.root = name
        if name not in ROOTS:
            shown = name.split(" ")[-1]
            raise _Refused(f"the root element <{shown}> is not rdf:RDF (RDF/XML) or Ontology (OWL/XML)")
        rdf_node = f"{RDF} about" in attributes  # an RDF/XML document may be one owl:Ontology element
        self.found.format = "rdfxml" if rdf_node else ROOTS[name]

    def _rdf_element(self, name: str, attributes: dict[str, str]) -> None:
        base = self.bases[-1]
        if name == f"{OWL} Ontology" and self.found.iri is None:
            self.found.iri = urljoin(base, attributes.get(f"{RDF} about", "")) or None
        elif name == f"{OWL} imports" and f"{RDF} resource" in attributes:
            self.found.imports.append(Import(urljoin(base, attributes[f"{RDF} resource"]), *self._here()))
        self._note_subject(attributes, base)

    def _owlxml_element(self, name: str, attributes: dict[str, str]) -> None:
        if name == f"{OWL} Ontology" and self.depth == 1:
            self.found.iri = attributes.get("ontologyIRI")
        self.in_import = name == f"{OWL} Import"
        self.import_text = ""
        self._note_subject(attributes, self.bases[-1])

    def _note_subject(self, attributes: dict[str, str], base: str) -> None:
        for key in SUBJECT_ATTRIBUTES:
            if key in attributes:
                value = attributes[key]
                iri = urljoin(base, "#" + value) if key == f"{RDF} ID" else urljoin(base, value)
                self.found.subjects.setdefault(iri, self._here())
                self._mention(iri)
        if f"{RDF} resource" in attributes:
            self._mention(urljoin(base, attributes[f"{RDF} resource"]))

    def _mention(self, iri: str) -> None:
        """An IRI inside the current top-level element; the first is what it is about."""
        if self.depth < 2:
            return
        if self.description is None:
            self.description = Description(iri, *self._here())
            self.found.descriptions.append(self.description)
        self.description.mentions.add(iri)

    def _text(self, text: str) -> None:
        if self.in_import:
            self.import_text += text

    def _end(self, name: str) -> None:
        if self.in_import and name == f"{OWL} Import":
            self.found.imports.append(Import(urljoin(self.bases[-1], self.import_text.strip()), *self._here()))
            self.in_import = False
        self.depth -= 1
        self.bases.pop()

    def _entity(self, name, is_parameter, value, base, system_id, public_id, notation) -> None:
        """Plain abbreviations only (`<!ENTITY owl "http://...">`, as the shipped ontologies
        write): no parameter or external entity, none that refers to another."""
        if is_parameter:
            raise _Refused(f"the DTD declares the parameter entity '{name}'; only plain text entities are read")
        if value is None:
            raise _Refused(f"the DTD declares the external entity '{name}'; only plain text entities are read")
        if "&" in value or "%" in value:
            raise _Refused(f"the DTD entity '{name}' refers to another entity; only plain text entities are read")
        if len(value) > MAX_ENTITY_CHARS:
            raise _Refused(f"the DTD entity '{name}' is {len(value)} characters long; at most {MAX_ENTITY_CHARS}")
        self.entities[name] = len(value)

    def _check_expansion(self) -> None:
        """Before the document is parsed: what its entity references would add, at most."""
        added = 0
        for name, length in self.entities.items():
            added += length * self.found.data.count(f"&{name};".encode())
            if added > MAX_EXPANSION:
                raise _Refused(f"the DTD entities would expand to more than {MAX_EXPANSION // 2**20} Mi characters")

    def _external(self, context, base, system_id, public_id) -> int:
        raise _Refused("the file refers to an external entity; it is not read")
