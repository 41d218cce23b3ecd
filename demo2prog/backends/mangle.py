"""Names are data: identifier mangling per target, and escaping for comments and strings.

Names in generated code come from cells, ontologies and recordings; none of them may
reach the output unchecked. A `Mangler` turns any string into an identifier that is
valid for the target (character set, first character, length, reserved words) and
unique within one program (compared without case where the target ignores it), and
remembers the mapping so diagnostics can name the original. A name that is already a
valid, free identifier is kept as it is, so ordinary names do not change.

Text that is not an identifier (comments, the names comments carry, XML text) goes
through `escape_text` or `escape_name`: printable ASCII on one line, reversible with
`unescape` (`\\\\` for a backslash, `\\n`, `\\r`, `\\t`, `\\xHH`, `\\uHHHH`, `\\UHHHHHHHH`).
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field

WINDOWS_DEVICE = r"(?i:con|prn|aux|nul|com[1-9]|lpt[1-9])"  # no file may have such a name, in any case


@dataclass
class Mangler:
    """Original name (per kind) -> identifier, deterministic and injective.

    `allowed` is the character class of identifiers (others become '_'), `reserved` the
    words no identifier may be, `reserved_patterns` regular expressions no identifier may
    match (fully), `reserved_prefixes` starts no identifier may have. `kind` keeps the same
    original apart when it names two things (a target "v_100" and the speed v_100)."""

    max_length: int
    reserved: frozenset[str]
    case_sensitive: bool = True
    prefix: str = "id_"  # put before a name that does not start with a letter
    allowed: str = "A-Za-z0-9_"
    reserved_patterns: tuple[str, ...] = ()
    reserved_prefixes: tuple[str, ...] = ()
    forward: dict[tuple[str, str], str] = field(default_factory=dict)
    backward: dict[str, str] = field(default_factory=dict)
    taken: set[str] = field(default_factory=set)  # keys of every identifier given out or held for a companion

    def __call__(self, name: str, kind: str = "", companions: tuple[str, ...] = ()) -> str:
        """The identifier of `name`. `companions` are suffixes the caller will append to it
        (URScript's `<target>_q`): those identifiers are held for it too."""
        if (kind, name) in self.forward:
            return self.forward[(kind, name)]
        room = self.max_length - max((len(s) for s in companions), default=0)
        base = self._base(name)
        candidate = self._fit(base, name, room)
        attempt = 0
        while not self._free(candidate, companions):
            attempt += 1
            candidate = self._fit(base, name if attempt == 1 else f"{attempt}:{name}", room, force_hash=True)
        self.forward[(kind, name)] = candidate
        self.backward[candidate] = name
        self.taken |= {self._key(candidate + s) for s in ("", *companions)}
        return candidate

    def reserve(self, *identifiers: str) -> None:
        """Identifiers written elsewhere (signal names, the module's name) that no name may take."""
        self.taken |= {self._key(i) for i in identifiers}

    def original(self, mangled: str) -> str:
        return self.backward.get(mangled, mangled)

    def valid(self, identifier: str) -> bool:
        """A valid identifier of the target, not a reserved word (it may be taken)."""
        return bool(re.fullmatch(rf"[A-Za-z][{self.allowed}]*", identifier)) and len(identifier) <= self.max_length and not self._reserved(identifier)

    def _base(self, name: str) -> str:
        if self.valid(name):
            return name
        candidate = re.sub(rf"[^{self.allowed}]", "_", name)
        candidate = re.sub(r"_+", "_", candidate).strip("_") or "x"
        if not candidate[0].isalpha():
            candidate = self.prefix + candidate
        if self._prefixed(candidate):
            candidate = "n_" + candidate
        if self._reserved(candidate):
            candidate = candidate + "_"
        return candidate

    def _prefixed(self, candidate: str) -> bool:
        return any(self._key(candidate).startswith(self._key(p)) for p in self.reserved_prefixes)

    def _reserved(self, candidate: str) -> bool:
        key = self._key(candidate)
        if key in {self._key(r) for r in self.reserved} or self._prefixed(candidate):
            return True
        flags = 0 if self.case_sensitive else re.IGNORECASE
        return any(re.fullmatch(p, candidate, flags) for p in self.reserved_patterns)

    def _free(self, candidate: str, companions: tuple[str, ...]) -> bool:
        return not self._reserved(candidate) and all(self._key(candidate + s) not in self.taken for s in ("", *companions))

    def _fit(self, candidate: str, original: str, room: int, force_hash: bool = False) -> str:
        if len(candidate) <= room and not force_hash:
            return candidate
        digest = hashlib.sha1(original.encode("utf-8", "surrogatepass")).hexdigest()[:6]
        return candidate[: room - 7].rstrip("_") + "_" + digest

    def _key(self, name: str) -> str:
        return name if self.case_sensitive else name.lower()


_NAMED_ESCAPES = {"\\": "\\\\", "\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape_char(c: str, keep_space: bool) -> str:
    if c in _NAMED_ESCAPES:
        return _NAMED_ESCAPES[c]
    if " " < c <= "~" or (c == " " and keep_space):
        return c
    code = ord(c)
    if code < 0x100:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"


def escape_text(text: str) -> str:
    """Text safe inside a one-line comment, a string or XML text: printable ASCII, no line
    breaks; `unescape` gives the text back."""
    return "".join(_escape_char(c, keep_space=True) for c in text)


def escape_name(name: str) -> str:
    """A name as a comment carries it: `escape_text` with spaces escaped too (\\x20), so the
    name is one word the readback can find again."""
    return "".join(_escape_char(c, keep_space=False) for c in name)


_ESCAPE = re.compile(r"\\(\\|n|r|t|x[0-9a-fA-F]{2}|u[0-9a-fA-F]{4}|U[0-9a-fA-F]{8})")


def unescape(text: str) -> str:
    """The text `escape_text` or `escape_name` was given."""

    def replace(match: re.Match) -> str:
        code = match.group(1)
        if code in ("\\", "n", "r", "t"):
            return {"\\": "\\", "n": "\n", "r": "\r", "t": "\t"}[code]
        return chr(int(code[1:], 16))

    return _ESCAPE.sub(replace, text)


def quote_comment(text: str) -> str:
    """Text safe inside a one-line comment (`escape_text`)."""
    return escape_text(text)
