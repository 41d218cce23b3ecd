"""Backends: one module per target, a registry, and an entry-point group for more.

Third parties add a target by exposing an object with `name`, `controllers` and
`emit(context)` under the entry-point group `demo2prog.backends`.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import entry_points

from demo2prog.backends.base import Backend, EmitContext

BUILTIN = {
    "rapid": "demo2prog.backends.rapid:BACKEND",
    "urscript": "demo2prog.backends.urscript:BACKEND",
    "pddl": "demo2prog.backends.pddl:BACKEND",
    "crcl": "demo2prog.backends.crcl:BACKEND",
}
ENTRY_POINT_GROUP = "demo2prog.backends"


def available() -> list[str]:
    names = set(BUILTIN) | {e.name for e in entry_points(group=ENTRY_POINT_GROUP)}
    return sorted(names, key=lambda n: (n not in BUILTIN, list(BUILTIN).index(n) if n in BUILTIN else 0, n))


def load(name: str) -> Backend:
    if name in BUILTIN:
        module, _, attribute = BUILTIN[name].partition(":")
        return getattr(import_module(module), attribute)
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        if entry.name == name:
            return entry.load()
    raise KeyError(name)


__all__ = ["Backend", "EmitContext", "available", "load"]
