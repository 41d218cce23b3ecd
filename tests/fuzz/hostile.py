"""Hostile values shared by the mutators: the numbers, strings and shapes that break readers.

A `Raw` value is text spliced into the serialised file as is (a nesting too deep for the
serialiser itself, a YAML alias, ...)."""

from __future__ import annotations

from dataclasses import dataclass

from hypothesis import strategies as st

HUGE = 50_000  # elements of a huge list, characters of a long string
DEEP = (64, 1_000, 100_000)  # nesting depths: fine, past Python's recursion limit, far past it


@dataclass(frozen=True)
class Raw:
    """Text to put in the file in place of a value."""

    text: str


NUMBERS = [float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 5e-324, 2**63, 2**64, -(2**63) - 1, 10**400, -1, 0, 0.0, -0.0]
WRONG_TYPES = [None, True, False, "", "1.5", "NaN", "inf", "0x10", [], {}, [[]], [None], {"": None}]
UNICODE = [
    "\u202eevil",  # right-to-left override
    "a\u200bb",  # zero-width space
    "\U0001f916",  # emoji
    "e\u0301",  # combining accent
    "\u0430dmin",  # Cyrillic a
    "ｆｕｌｌ",  # full-width letters
    "tab\there",
    "line\nbreak",
    "semi;colon",
    "quote\"'",
    "back\\slash",
    "nul\x00byte",
    "\x1b[31mred",
    "\ufeffbom",
    "a" * 300,
    "/abs/path",
    "../up",
    "",
    " ",
]


def long_string() -> str:
    return "x" * HUGE


def deep_json(depth: int) -> Raw:
    return Raw("[" * depth + "]" * depth)


def hostile_scalars() -> st.SearchStrategy:
    """Numbers, wrong types and odd strings: the leaf values every family tries."""
    return st.one_of(
        st.sampled_from(NUMBERS),
        st.sampled_from(WRONG_TYPES),
        st.sampled_from(UNICODE),
        st.integers(),
        # subnormals come from NUMBERS (5e-324): a library built with -ffast-math (in the same
        # test process) flushes them to zero, and hypothesis then refuses to draw them
        st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=False),
        st.text(max_size=12),
    )


def hostile_values() -> st.SearchStrategy:
    """Scalars, and the shapes: huge lists and strings, deep nesting, containers of hostile leaves."""
    leaves = hostile_scalars()
    return st.one_of(
        leaves,
        st.lists(leaves, max_size=4),
        st.dictionaries(st.text(max_size=6), leaves, max_size=3),
        st.just(None).map(lambda _: long_string()),
        st.just(None).map(lambda _: [0.5] * HUGE),
        st.sampled_from(DEEP).map(deep_json),
        st.just(Raw("9" * 5_000)),  # more digits than Python converts to an int by default
    )


def index() -> st.SearchStrategy[int]:
    """An index into something whose size is known only later (taken modulo the size)."""
    return st.integers(min_value=0, max_value=1 << 20)
