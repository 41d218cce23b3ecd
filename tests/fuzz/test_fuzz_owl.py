"""Family (c): mutated ontologies. The knowledge base loads every mutant (with the shipped
base ontologies); a few it accepts, as the duplo-tower cell's ontology, go through a whole
`demo2prog compile` (where the reasoner meets them)."""

from __future__ import annotations

from pathlib import Path

from hypothesis import given

from demo2prog.kb import KnowledgeBase, OntologySource

from profiles import cli_settings, loader_settings
from harness import COMPILE, EXAMPLES, Sandbox, loader_case, read_then_run, sandbox_in
from owl_mutants import OwlMutant, encode, owl_mutants, render

FILES = {"duplo": "duplo.owl", "kitchen": "kitchen.owl"}
EXAMPLE = {"duplo": "duplo_tower", "kitchen": "kitchen"}


def _setup(sandbox: Sandbox, mutant: OwlMutant, with_demo: bool = False) -> tuple[str, bytes]:
    sandbox.copy_example(EXAMPLE[mutant.seed], with_demo)
    name = FILES[mutant.seed]
    if mutant.seed == "duplo":  # the cell names the shipped ontology: make it name the mutant
        cell = (EXAMPLES / "duplo_tower" / "cell.yaml").read_text().replace("ontologies: [duplo]", f"ontologies: [{name}]")
        sandbox.write("cell.yaml", cell)
    data = encode(render(mutant))
    sandbox.write(name, data)
    return name, data


def _load(path: Path):
    def work() -> None:
        KnowledgeBase([OntologySource(path, "cell.yaml")]).close()

    return work


@loader_settings()
@given(mutant=owl_mutants())
def test_knowledge_base_refuses_or_loads_every_mutant(mutant, sandbox_base):
    with sandbox_in(sandbox_base) as sandbox:
        name, data = _setup(sandbox, mutant)
        loader_case("owl", sandbox, _load(sandbox.path(name)), (name, data))


@cli_settings()
@given(mutant=owl_mutants(seeds=("duplo",), max_ops=1))
def test_compile_with_a_loaded_ontology_keeps_the_properties(mutant, sandbox_base):
    with sandbox_in(sandbox_base, allowed=("out",)) as sandbox:
        name, data = _setup(sandbox, mutant, with_demo=True)
        read_then_run("owl", sandbox, _load(sandbox.path(name)), COMPILE, (name, data))
