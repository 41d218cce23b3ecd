"""Load the pyparsing grammars kept in grammars/ (data the package ships, see resources.py)."""

from __future__ import annotations

import importlib.util
import sys
from functools import lru_cache
from types import ModuleType

from demo2prog.resources import grammars_dir


@lru_cache(maxsize=None)
def load(name: str) -> ModuleType:
    path = grammars_dir() / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"demo2prog_grammars.{name}", path)
    if spec is None or spec.loader is None:
        raise FileNotFoundError(f"grammar '{name}' is missing ({path})")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
