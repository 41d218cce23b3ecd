"""Family (e): hostile names in the cell's id fields (the cell's name, an end effector's or
a robot's id, renamed everywhere the cell uses it), which reach the generated programs
through the backends' name mangling. `load_cell` reads every renamed cell; a few it accepts
go through a whole `demo2prog compile`."""

from __future__ import annotations

import json
import re
from functools import lru_cache

from hypothesis import given
from hypothesis import strategies as st

from demo2prog.cell import load_cell

from profiles import cli_settings, loader_settings
from harness import COMPILE, EXAMPLES, Sandbox, loader_case, read_then_run, sandbox_in
from yaml_mutants import names

CELL = "cell.yaml"
# Per example: the id fields that can be renamed, as a pattern of every use of the id.
FIELDS = {
    "duplo_tower": {"cell name": r"(?<=^name: )duplo-tower$", "end effector": r"(?<=end_effectors: \[)gripper(?=\])|(?<=^  )gripper(?=:)"},
    "lid_box": {"cell name": r"(?<=^name: )lid-box$", "robot": r"\brob_l\b"},
}


@lru_cache(maxsize=None)
def _seed(example: str) -> str:
    return (EXAMPLES / example / CELL).read_text()


def renamed(example: str, field: str, name: object) -> str:
    """The example's cell with the id `field` renamed to `name` (a YAML double-quoted scalar)."""
    quoted = json.dumps(str(name), ensure_ascii=False)
    return re.sub(FIELDS[example][field], lambda _: quoted, _seed(example), flags=re.MULTILINE)


def renames(examples: tuple[str, ...] = tuple(FIELDS)) -> st.SearchStrategy[tuple[str, str, object]]:
    return st.sampled_from(examples).flatmap(lambda e: st.tuples(st.just(e), st.sampled_from(sorted(FIELDS[e])), names()))


def _setup(sandbox: Sandbox, rename: tuple[str, str, object], with_demo: bool = False) -> bytes:
    example, field, name = rename
    sandbox.copy_example(example, with_demo)
    data = renamed(example, field, name).encode("utf-8", "surrogatepass")
    sandbox.write(CELL, data)
    return data


@loader_settings()
@given(rename=renames())
def test_cell_loader_takes_or_refuses_every_name(rename, sandbox_base):
    with sandbox_in(sandbox_base) as sandbox:
        data = _setup(sandbox, rename)
        loader_case("names", sandbox, lambda: load_cell(CELL), (CELL, data), text_inputs=(CELL,))


@cli_settings()
@given(rename=renames(("duplo_tower",)))
def test_compile_with_a_hostile_name_keeps_the_properties(rename, sandbox_base):
    with sandbox_in(sandbox_base, allowed=("out",)) as sandbox:
        data = _setup(sandbox, rename, with_demo=True)
        read_then_run("names", sandbox, lambda: load_cell(CELL), COMPILE, (CELL, data), text_inputs=(CELL,))
