"""Structured mutants of cell descriptions: a bundled cell.yaml is parsed, a node of the
tree replaced, removed or added (hostile values, unknown keys, duplicated entries, hostile
names), the tree written back as YAML, and then YAML-only hazards put into the text:
alias bombs, tags, complex keys, duplicate keys, NUL and odd bytes."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import yaml
from hypothesis import strategies as st

from harness import EXAMPLES
from hostile import UNICODE, Raw, hostile_values, index

SEEDS = ("duplo_tower", "lid_box", "kitchen", "switch_panel", "control_cabinet")
RAW_MARK = "__raw_{}__"
TAGS = ("!!python/object/apply:os.system ['touch pwned']", "!!binary AAAA", "!!timestamp 2001-12-14", "!!set {a, b}",
        "!custom 1", "!!float abc", "!!int 0x", "!!str", "!!map [1]")
DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
TEXT_HAZARDS = ("alias-bomb", "complex-key", "duplicate-key", "nul", "bom", "bad-utf8", "tab-indent", "deep-flow", "truncate")


@dataclass(frozen=True)
class YamlMutant:
    seed: str
    ops: tuple[tuple, ...]
    text_ops: tuple[tuple, ...]


@lru_cache(maxsize=None)
def seed_text(name: str) -> str:
    return (EXAMPLES / name / "cell.yaml").read_text()


def tree_ops() -> st.SearchStrategy[tuple]:
    return st.one_of(
        st.tuples(st.just("set"), index(), hostile_values()),
        st.tuples(st.just("delete"), index()),
        st.tuples(st.just("unknown-key"), index(), st.sampled_from(["colour", "robot", "", "1", "format "]), hostile_values()),
        st.tuples(st.just("duplicate-entry"), index()),
        st.tuples(st.just("rename-key"), index(), names()),
        st.tuples(st.just("tag"), index(), st.sampled_from(TAGS)),
    )


def names() -> st.SearchStrategy[Any]:
    """Names for ids: Unicode oddities, keywords of the targets, and keys that are no strings."""
    keywords = ["MODULE", "PROC", "def", "end", "if", "and", "wait", "robot", "None", "true", "null", "0", "1e3"]
    return st.one_of(st.sampled_from(UNICODE + keywords), st.text(min_size=1, max_size=16), st.sampled_from([1, 2.5, True, None]))


def text_ops() -> st.SearchStrategy[tuple]:
    return st.tuples(st.sampled_from(TEXT_HAZARDS), index())


@st.composite
def yaml_mutants(draw, seeds: tuple[str, ...] = SEEDS, max_ops: int = 3, text: bool = True) -> YamlMutant:
    seed = draw(st.sampled_from(seeds))
    ops = draw(st.lists(tree_ops(), min_size=0 if text else 1, max_size=max_ops))
    hazards = draw(st.lists(text_ops(), max_size=1)) if text else []
    if not ops and not hazards:
        ops = [draw(tree_ops())]
    return YamlMutant(seed, tuple(ops), tuple(hazards))


# --------------------------------------------------------------- rendering


def render(mutant: YamlMutant) -> str:
    tree = yaml.safe_load(seed_text(mutant.seed))
    raws: list[str] = []
    for op in mutant.ops:
        tree = _apply(tree, op, raws)
    text = yaml.dump(_marked(tree, raws), Dumper=DUMPER, sort_keys=False, allow_unicode=True, width=10_000)
    for i, raw in enumerate(raws):
        text = text.replace(RAW_MARK.format(i), raw, 1)
    for hazard, where in mutant.text_ops:
        text = _HAZARDS[hazard](text, where)
    return text


def _marked(node: Any, raws: list[str]) -> Any:
    """The tree with each Raw value replaced by a placeholder that `render` swaps back."""
    if isinstance(node, Raw):
        raws.append(node.text)
        return RAW_MARK.format(len(raws) - 1)
    if isinstance(node, dict):
        return {k: _marked(v, raws) for k, v in node.items()}
    if isinstance(node, list):
        return [_marked(v, raws) for v in node]
    return node


def paths(tree: Any) -> list[tuple]:
    """Every path to a node below the root, breadth first."""
    found: list[tuple] = []
    frontier: list[tuple[tuple, Any]] = [((), tree)]
    while frontier:
        path, node = frontier.pop(0)
        children = list(node.items()) if isinstance(node, dict) else list(enumerate(node)) if isinstance(node, list) else []
        for key, child in children:
            found.append(path + (key,))
            frontier.append((path + (key,), child))
    return found


def _parent(tree: Any, path: tuple) -> Any:
    for key in path[:-1]:
        tree = tree[key]
    return tree


def _apply(tree: Any, op: tuple, raws: list[str]) -> Any:
    kind, at, *args = op
    found = paths(tree)
    if not found:
        return tree
    path = found[at % len(found)]
    parent, key = _parent(tree, path), path[-1]
    if kind == "set":
        parent[key] = args[0]
    elif kind == "delete":
        del parent[key]
    elif kind == "tag":
        parent[key] = Raw(args[0])
    else:
        _APPLY_MORE[kind](parent, key, *args)
    return tree


def _unknown_key(parent: Any, key: Any, name: str, value: Any) -> None:
    target = parent[key] if isinstance(parent[key], dict) else parent
    if isinstance(target, dict):
        target[name] = value


def _duplicate_entry(parent: Any, key: Any) -> None:
    """A list entry twice, or a mapping entry (an id) under a second name that differs in case only."""
    if isinstance(parent, list):
        parent.insert(key, parent[key])
    elif isinstance(key, str):
        parent[key.upper() if key.upper() != key else key.lower() + "_"] = parent[key]


def _rename_key(parent: Any, key: Any, name: Any) -> None:
    if isinstance(parent, dict) and name not in parent:
        parent[name] = parent.pop(key)


_APPLY_MORE = {"unknown-key": _unknown_key, "duplicate-entry": _duplicate_entry, "rename-key": _rename_key}


# ------------------------------------------------------------ text hazards


def _alias_bomb(text: str, where: int) -> str:
    levels = ["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    levels += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
    return "\n".join(levels) + "\n" + _set_first_scalar(text, "*a8")


def _set_first_scalar(text: str, value: str) -> str:
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("name:"):
            lines[i] = f"name: {value}"
    return "\n".join(lines) + "\n"


def _complex_key(text: str, where: int) -> str:
    return text + "? [a, b]\n: 1\n? {x: 1}\n: 2\n"


def _duplicate_key(text: str, where: int) -> str:
    tops = [line for line in text.splitlines() if line and not line.startswith((" ", "#", "-"))]
    return text + (tops[where % len(tops)].split(":")[0] + ": 1\n" if tops else "")


def _insert(text: str, where: int, piece: str) -> str:
    at = where % (len(text) + 1)
    return text[:at] + piece + text[at:]


def _deep_flow(text: str, where: int) -> str:
    return text + "deep: " + "[" * 5_000 + "]" * 5_000 + "\n"


_HAZARDS = {
    "alias-bomb": _alias_bomb,
    "complex-key": _complex_key,
    "duplicate-key": _duplicate_key,
    "nul": lambda text, where: _insert(text, where, "\x00"),
    "bom": lambda text, where: "\ufeff" + _insert(text, where, "\ufeff"),
    "bad-utf8": lambda text, where: _insert(text, where, "\udcff"),  # written as the lone byte 0xff
    "tab-indent": lambda text, where: text.replace("\n  ", "\n\t", 1 + where % 3),
    "deep-flow": _deep_flow,
    "truncate": lambda text, where: text[: where % (len(text) + 1)],
}


def encode(text: str) -> bytes:
    """The file's bytes: UTF-8, with the escaped lone bytes of `bad-utf8` as they are."""
    return text.encode("utf-8", "surrogateescape")
