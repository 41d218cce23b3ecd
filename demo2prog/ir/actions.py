"""KB IR: composite actions with the classes the reasoner inferred for them."""

from __future__ import annotations

from dataclasses import dataclass, field

from demo2prog.ir.segments import CompositeAction


@dataclass
class ClassifiedAction:
    action: CompositeAction
    owl_class: str  # most specific inferred class, e.g. "InsertTerminalBlock"
    inferred_classes: list[str]  # all named classes the individual belongs to, sorted
    individual: str  # IRI fragment of the action individual in the KB


@dataclass
class ClassifiedActions:
    source: str
    start_ns: int
    reasoner: str
    ontologies: list[str]  # ontology IRIs loaded into the KB
    actions: list[ClassifiedAction] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
