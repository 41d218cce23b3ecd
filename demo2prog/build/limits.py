"""Bounds on a manifest, checked before and after tomllib parses it.

tomllib parses nested arrays and inline tables by recursion, so a few hundred `[` or `{`
in a row end in RecursionError; dotted keys (`a.b.c...`) nest tables without recursion,
but everything that walks the options afterwards (JSON for the cache keys) recurses.
A manifest needs a few levels (`[options] pass_options = { pass = { key = 1 } }` is 4).
"""

from __future__ import annotations

import re

MAX_MANIFEST_BYTES = 4 * 1024 * 1024  # ~60,000 [[demo]] entries
MAX_NESTING = 16  # tables and arrays inside one another, the top-level table counted

# What can hold a bracket that is not one: strings (multi-line first) and comments.
_TOKENS = re.compile(r'"""(?:[^\\]|\\.)*?"""|\'\'\'.*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|[\[\]{}]', re.DOTALL)


def deep_bracket(text: str, limit: int = MAX_NESTING) -> int | None:
    """The offset of the first `[` or `{` that opens more than `limit` levels (the
    top-level table is one), or None. Strings and comments are skipped."""
    depth = 1
    for token in _TOKENS.finditer(text):
        mark = token.group()
        if mark in "[{":
            depth += 1
            if depth > limit:
                return token.start()
        elif mark in "]}":
            depth = max(1, depth - 1)
    return None


def deepest_path(data: dict, limit: int = MAX_NESTING) -> list[str] | None:
    """The keys down to the first value nested more than `limit` levels deep, or None.
    Walked with a stack, not by recursion: the data may be as deep as dotted keys go."""
    stack: list[tuple[object, list[str], int]] = [(data, [], 1)]
    while stack:
        value, path, depth = stack.pop()
        if depth > limit:
            return path
        children = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
        for key, child in children:
            if isinstance(child, (dict, list)):
                stack.append((child, [*path, str(key)], depth + 1))
    return None
