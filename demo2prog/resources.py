"""Where the data the package needs lives: templates/, grammars/, ontology/.

In a source checkout (or an editable install) they are at the top of the repository;
in a wheel they are packaged as demo2prog/_data/ (see pyproject.toml).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


@lru_cache(maxsize=None)
def data_dir(name: str) -> Path:
    for candidate in (_PACKAGE / "_data" / name, _PACKAGE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"demo2prog data directory '{name}' is missing from this installation")


def ontology_dir() -> Path:
    return data_dir("ontology")


def templates_dir() -> Path:
    return data_dir("templates")


def grammars_dir() -> Path:
    return data_dir("grammars")
