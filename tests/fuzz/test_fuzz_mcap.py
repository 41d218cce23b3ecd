"""Family (a): mutated MCAP recordings. The reader runs on every mutant; the few it accepts
with the whole duplo-tower recording kept go through a whole `demo2prog compile`."""

from __future__ import annotations

from hypothesis import example, given

from demo2prog.frontend import read_recording

from profiles import cli_settings, loader_settings
from harness import COMPILE, EXAMPLES, Sandbox, loader_case, read_then_run, sandbox_in
from mcap_mutants import McapMutant, mcap_mutants, render


def _setup(sandbox: Sandbox, mutant: McapMutant) -> bytes:
    data = render(mutant)
    sandbox.write("demo.mcap", data)
    sandbox.copy(EXAMPLES / mutant.seed / "cell.yaml", "cell.yaml")
    return data


def _read(path: str):
    return lambda: read_recording(path)


@loader_settings(scale=1.5)
@given(mutant=mcap_mutants())
def test_reader_refuses_or_reads_every_mutant(mutant, sandbox_base):
    with sandbox_in(sandbox_base) as sandbox:
        data = _setup(sandbox, mutant)
        loader_case("mcap", sandbox, _read("demo.mcap"), ("demo.mcap", data))


# Most drawn whole-recording mutants are refused by the reader; this one it reads (the
# gripper's messages out of order, small lz4 chunks), so every run compiles at least once.
GRIPPER_BACKWARDS = McapMutant("duplo_tower", None, (("reverse-times", "/demo/gripper"),), ("lz4", 4096, True, True), ())


@cli_settings()
@example(mutant=GRIPPER_BACKWARDS)
@given(mutant=mcap_mutants(seeds=("duplo_tower",), whole=True, max_ops=2))
def test_compile_of_a_read_mutant_keeps_the_properties(mutant, sandbox_base):
    with sandbox_in(sandbox_base, allowed=("out",)) as sandbox:
        data = _setup(sandbox, mutant)
        read_then_run("mcap", sandbox, _read("demo.mcap"), COMPILE, ("demo.mcap", data))
