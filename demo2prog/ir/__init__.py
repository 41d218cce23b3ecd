"""Typed, JSON-serialisable IR passed between the compiler's stages.

recording -> features -> segments -> actions -> tasks -> program
"""

from demo2prog.ir.codec import dumps, from_jsonable, loads, to_jsonable

__all__ = ["dumps", "loads", "to_jsonable", "from_jsonable"]
