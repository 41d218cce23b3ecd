"""Family (b): mutated cell descriptions. `load_cell` runs on every mutant; a few the loader
accepts go through a whole `demo2prog compile` of the duplo-tower recording."""

from __future__ import annotations

from hypothesis import given

from demo2prog.cell import load_cell

from profiles import cli_settings, loader_settings
from harness import COMPILE, Sandbox, loader_case, read_then_run, sandbox_in
from yaml_mutants import YamlMutant, encode, render, yaml_mutants

CELL = "cell.yaml"


def _setup(sandbox: Sandbox, mutant: YamlMutant, with_demo: bool = False) -> bytes:
    sandbox.copy_example(mutant.seed, with_demo)
    data = encode(render(mutant))
    sandbox.write(CELL, data)
    return data


@loader_settings(scale=2)
@given(mutant=yaml_mutants())
def test_cell_loader_refuses_or_reads_every_mutant(mutant, sandbox_base):
    with sandbox_in(sandbox_base) as sandbox:
        data = _setup(sandbox, mutant)
        loader_case("cell", sandbox, lambda: load_cell(CELL), (CELL, data), text_inputs=(CELL,))


@cli_settings()
@given(mutant=yaml_mutants(seeds=("duplo_tower",), max_ops=1, text=False))
def test_compile_with_a_read_cell_keeps_the_properties(mutant, sandbox_base):
    with sandbox_in(sandbox_base, allowed=("out",)) as sandbox:
        data = _setup(sandbox, mutant, with_demo=True)
        read_then_run("cell", sandbox, lambda: load_cell(CELL), COMPILE, (CELL, data), text_inputs=(CELL,))
