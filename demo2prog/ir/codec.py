"""JSON codec shared by every IR dataclass.

Each stage's IR is a tree of frozen-ish dataclasses, numpy arrays, lists, dicts and
scalars. `to_jsonable` turns it into plain JSON types with a fixed float precision so
that the same IR always serialises to the same bytes; `from_jsonable` rebuilds it from
the type hints. Polymorphic lists (program instructions) carry an ``op`` tag.

A field declared with ``metadata={"ir": "skip"}`` (image pixels) is not serialised;
when the IR is read back it takes its default.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from enum import Enum
from typing import Any, TypeVar, get_args, get_origin, get_type_hints

import numpy as np

FLOAT_DECIMALS = 6
T = TypeVar("T")

# Tagged classes: op name -> dataclass, filled by @tagged.
_TAGGED: dict[str, type] = {}


def tagged(cls: type[T]) -> type[T]:
    """Register a dataclass whose instances serialise with an ``op`` tag."""
    op = getattr(cls, "OP", None)
    if not op:
        raise TypeError(f"{cls.__name__} needs a class attribute OP")
    _TAGGED[op] = cls
    return cls


def _round_float(value: float) -> float | None:
    if not np.isfinite(value):
        return None
    rounded = round(float(value), FLOAT_DECIMALS)
    return 0.0 if rounded == 0 else rounded


def to_jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out: dict[str, Any] = {}
        op = getattr(type(value), "OP", None)
        if op:
            out["op"] = op
        for field in dataclasses.fields(value):
            if field.metadata.get("ir") != "skip":
                out[field.name] = to_jsonable(getattr(value, field.name))
        return out
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f":
            rounded = np.round(value.astype(np.float64), FLOAT_DECIMALS)
            rounded[rounded == 0] = 0.0
            as_list = rounded.tolist()
            return _nan_to_none(as_list) if not np.isfinite(rounded).all() else as_list
        return value.tolist()
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, (bool, str)) or value is None:
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _round_float(float(value))
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    raise TypeError(f"cannot serialise {type(value).__name__}")


def _nan_to_none(nested: Any) -> Any:
    if isinstance(nested, list):
        return [_nan_to_none(v) for v in nested]
    if isinstance(nested, float) and not np.isfinite(nested):
        return None
    return nested


def dumps(value: Any) -> str:
    """Serialise IR to canonical JSON text: objects indented one field per line, lists of
    numbers on one line (field order is the dataclass order, not sorted)."""
    return _dump(to_jsonable(value), 0) + "\n"


def _dump(value: Any, depth: int) -> str:
    if isinstance(value, dict):
        if not value:
            return "{}"
        pad = " " * (depth + 1)
        items = [f"{pad}{json.dumps(k)}: {_dump(v, depth + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * depth + "}"
    if isinstance(value, list):
        if _flat(value):
            return json.dumps(value, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
        pad = " " * (depth + 1)
        return "[\n" + ",\n".join(pad + _dump(v, depth + 1) for v in value) + "\n" + " " * depth + "]"
    return json.dumps(value, ensure_ascii=False, allow_nan=False)


def _flat(values: list) -> bool:
    """Lists of scalars, or nested lists of scalars (arrays), print on one line."""
    return all(not isinstance(v, dict) and (not isinstance(v, list) or _flat(v)) for v in values)


def from_jsonable(cls: Any, data: Any) -> Any:
    origin = get_origin(cls)
    if cls is Any:
        return data
    if origin in (typing.Union, types.UnionType):
        options = [a for a in get_args(cls) if a is not type(None)]
        if data is None:
            return None
        if isinstance(data, dict) and "op" in data:
            return from_jsonable(_TAGGED[data["op"]], data)
        return from_jsonable(options[0], data)
    if origin in (list, tuple):
        (item,) = get_args(cls)[:1] or (Any,)
        items = [from_jsonable(item, v) for v in data]
        return items if origin is list else tuple(items)
    if origin is dict:
        _, value_type = get_args(cls)
        return {k: from_jsonable(value_type, v) for k, v in data.items()}
    if cls is np.ndarray:
        return np.array(_none_to_nan(data))
    if isinstance(cls, type) and issubclass(cls, Enum):
        return cls(data)
    if dataclasses.is_dataclass(cls):
        if isinstance(data, dict) and "op" in data and getattr(cls, "OP", None) != data["op"]:
            cls = _TAGGED[data["op"]]
        hints = get_type_hints(cls)
        kwargs = {
            f.name: from_jsonable(hints[f.name], data[f.name])
            for f in dataclasses.fields(cls)
            if f.init and f.name in data
        }
        return cls(**kwargs)
    if cls is float:
        return float("nan") if data is None else float(data)
    if cls in (int, str, bool):
        return cls(data)
    return data


def _none_to_nan(nested: Any) -> Any:
    if isinstance(nested, list):
        return [_none_to_nan(v) for v in nested]
    return float("nan") if nested is None else nested


def loads(cls: type[T], text: str) -> T:
    return from_jsonable(cls, json.loads(text))
