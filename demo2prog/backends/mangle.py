"""Identifier mangling per target, with a two-way map back to the source names.

Names in generated code come from cells, ontologies and recordings; none of them may
reach the output unchecked. A `Mangler` turns any string into an identifier that is
valid for the target (character set, length, reserved words) and unique within one
program, and remembers the mapping so diagnostics can name the original.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field


@dataclass
class Mangler:
    max_length: int
    reserved: frozenset[str]
    case_sensitive: bool = True
    prefix: str = "id_"  # used when a name does not start with a letter
    forward: dict[str, str] = field(default_factory=dict)
    backward: dict[str, str] = field(default_factory=dict)

    def __call__(self, name: str) -> str:
        if name in self.forward:
            return self.forward[name]
        candidate = re.sub(r"[^A-Za-z0-9_]", "_", name)
        candidate = re.sub(r"_+", "_", candidate).strip("_") or "x"
        if not candidate[0].isalpha():
            candidate = self.prefix + candidate
        if self._key(candidate) in self._reserved_keys():
            candidate = candidate + "_"
        candidate = self._fit(candidate, name)
        while self._key(candidate) in {self._key(v) for v in self.backward}:
            candidate = self._fit(candidate + "_", name, force_hash=True)
        self.forward[name] = candidate
        self.backward[candidate] = name
        return candidate

    def original(self, mangled: str) -> str:
        return self.backward.get(mangled, mangled)

    def _fit(self, candidate: str, original: str, force_hash: bool = False) -> str:
        if len(candidate) <= self.max_length and not force_hash:
            return candidate
        digest = hashlib.sha1(original.encode()).hexdigest()[:6]
        return candidate[: self.max_length - 7].rstrip("_") + "_" + digest

    def _key(self, name: str) -> str:
        return name if self.case_sensitive else name.lower()

    def _reserved_keys(self) -> set[str]:
        return {self._key(r) for r in self.reserved}


def quote_comment(text: str) -> str:
    """Text safe inside a one-line comment: printable ASCII, no line breaks."""
    return re.sub(r"[^ -~]", "?", text.replace("\n", " ").replace("\r", " "))
