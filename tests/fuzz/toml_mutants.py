"""Structured mutants of build manifests: examples/manifest.toml (or a one-job manifest of
the duplo-tower example) parsed, a value replaced (paths with '..', absolute paths, NUL,
globs that climb out, names, wrong types, huge numbers), [[demo]] entries multiplied, a
symlink out of the project put next to the manifest, written back as TOML, and TOML-only
hazards put into the text (deep inline tables and arrays, NUL, truncation)."""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from hypothesis import strategies as st

from harness import EXAMPLES
from hostile import Raw, hostile_values, index
from yaml_mutants import paths

ONE_JOB = """[build]
output = "../build/{demo}"
cache = "../cache"

[[demo]]
name = "duplo_tower"
file = "duplo_tower/demo.mcap"
cell = "duplo_tower/cell.yaml"
"""
PATHS = ("..", "../..", "../../../../../../etc", "/", "/etc/passwd", "/tmp", "a\x00b", "~", "{demo}/..", "../{demo}",
         "escape/x", "escape", "*", "**/*.mcap", "../*/*.mcap", "/**/*.mcap", "../**", "", ".", "build", "manifest.toml",
         "duplo_tower", "duplo_tower/demo.mcap", "{cell}/{demo}/{nope}", "{", "}", "\u202e.mcap")
LINKS = ("..", "/", "../..", "duplo_tower")
HAZARDS = ("deep-inline", "deep-array", "nul", "truncate", "bad-utf8", "duplicate-table", "crlf")


@dataclass(frozen=True)
class TomlMutant:
    seed: str  # "examples" or "one-job"
    ops: tuple[tuple, ...]
    link: str | None  # a symlink `escape` next to the manifest, to this target
    hazards: tuple[tuple, ...]


@lru_cache(maxsize=None)
def seed_text(seed: str) -> str:
    return ONE_JOB if seed == "one-job" else (EXAMPLES / "manifest.toml").read_text()


def toml_ops() -> st.SearchStrategy[tuple]:
    return st.one_of(
        st.tuples(st.just("set"), index(), st.sampled_from(PATHS)),
        st.tuples(st.just("set"), index(), hostile_values()),
        st.tuples(st.just("delete"), index()),
        st.tuples(st.just("jobs"), st.sampled_from([0, 2, 50, 5_000])),
        st.tuples(st.just("key"), st.sampled_from(["build", "options", "demo.0"]), st.sampled_from(["jobs", "output", "", "x y"]), hostile_values()),
    )


@st.composite
def toml_mutants(draw, seeds: tuple[str, ...] = ("examples", "one-job"), max_ops: int = 3, text: bool = True) -> TomlMutant:
    seed = draw(st.sampled_from(seeds))
    ops = tuple(draw(st.lists(toml_ops(), min_size=1, max_size=max_ops)))
    link = draw(st.none() | st.sampled_from(LINKS))
    hazards = tuple(draw(st.lists(st.tuples(st.sampled_from(HAZARDS), index()), max_size=1))) if text else ()
    return TomlMutant(seed, ops, link, hazards)


# --------------------------------------------------------------- rendering


def render(mutant: TomlMutant) -> str:
    tree = tomllib.loads(seed_text(mutant.seed))
    for op in mutant.ops:
        _apply(tree, op)
    text = dumps(tree)
    for hazard, where in mutant.hazards:
        text = _HAZARDS[hazard](text, where)
    return text


def _apply(tree: dict, op: tuple) -> None:
    kind = op[0]
    if kind == "jobs":
        demos = [d for d in tree.get("demo", []) if isinstance(d, dict)] if isinstance(tree.get("demo"), list) else []
        demos = demos or [{}]
        tree["demo"] = [dict(demos[i % len(demos)], name=f"job{i}") for i in range(op[1])]
        return
    if kind == "key":
        table = tree.setdefault(op[1], {}) if op[1] != "demo.0" else (tree.get("demo") or [{}])[0]
        if isinstance(table, dict):
            table[op[2]] = op[3]
        return
    found = [p for p in paths(tree)]
    if not found:
        return
    path = found[op[1] % len(found)]
    parent = tree
    for key in path[:-1]:
        parent = parent[key]
    if kind == "set":
        parent[path[-1]] = op[2]
    else:
        del parent[path[-1]]


def dumps(tree: dict) -> str:
    """TOML for a manifest-shaped tree: scalar keys first, then tables, then arrays of tables."""
    lines = _pairs(tree, lambda v: not _is_table(v) and not _is_table_array(v))
    for key, value in tree.items():
        if _is_table(value):
            lines += ["", f"[{_key(key)}]"] + _pairs(value, lambda v: True)
        elif _is_table_array(value):
            for entry in value:
                lines += ["", f"[[{_key(key)}]]"] + _pairs(entry, lambda v: True)
    return "\n".join(lines) + "\n"


def _is_table(value: Any) -> bool:
    return isinstance(value, dict)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _pairs(table: dict, keep) -> list[str]:
    return [f"{_key(k)} = {_value(v)}" for k, v in table.items() if keep(v)]


def _key(key: Any) -> str:
    return json.dumps(str(key), ensure_ascii=False)


def _value(value: Any) -> str:
    if isinstance(value, Raw):
        return value.text
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value) if -(2**63) <= value < 2**63 else json.dumps(str(value))  # TOML has 64-bit integers only
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + "}"
    return _string(str(value))  # None and others: TOML has no null


def _string(text: str) -> str:
    escaped = json.dumps(text, ensure_ascii=False)
    return escaped.replace("\\u0000", "\\u0000").replace("\x7f", "\\u007f")


def _insert(text: str, where: int, piece: str) -> str:
    at = where % (len(text) + 1)
    return text[:at] + piece + text[at:]


_HAZARDS = {
    "deep-inline": lambda text, where: "deep = " + "{a = " * 3_000 + "1" + "}" * 3_000 + "\n" + text,
    "deep-array": lambda text, where: "deep = " + "[" * 3_000 + "]" * 3_000 + "\n" + text,
    "nul": lambda text, where: _insert(text, where, "\x00"),
    "truncate": lambda text, where: text[: where % (len(text) + 1)],
    "bad-utf8": lambda text, where: _insert(text, where, "\udcff"),
    "duplicate-table": lambda text, where: text + "\n[build]\noutput = \"x\"\n",
    "crlf": lambda text, where: text.replace("\n", "\r\n").replace("\r\n", "\r", where % 3),
}


def encode(text: str) -> bytes:
    return text.encode("utf-8", "surrogateescape")
