"""A content-addressed store of stage outputs, under .demo2prog-cache/ (or --cache-dir).

    keys/ab/<key>       the digest of the output a stage produced for that key
    objects/cd/<digest> that output, pickled
    files.json          size, mtime and inode -> sha256 of input files (like git's index)
    stamps/<out>.json   what an output directory was written from, to know it is current
    targets/ab/<key>    the targets a job resolved to
    CACHEDIR.TAG        marks the folder as a cache (bford.info/cachedir): the build
                        uses, and prunes, only a folder it made or that holds only these

A stage's key is a sha256 over what it reads (graph.py); an output's digest is a sha256
of its exact content (`fingerprint`), so a stage that reruns and produces the same
output leaves every later stage's key as it was (early cut-off). Every file is written
to a temporary name and renamed: concurrent builds sharing a cache never see half a file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
import re
import struct
import tempfile
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np


def sha256_text(*parts: str) -> str:
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part.encode("utf-8"))
        digest.update(b"\0")
    return digest.hexdigest()


def fingerprint(value: Any) -> str:
    """sha256 of a value's exact content: floats bit for bit, arrays by dtype, shape and
    bytes, dataclasses field by field (including fields the IR codec leaves out)."""
    digest = hashlib.sha256()
    _feed(digest, value)
    return digest.hexdigest()


def _feed(digest: Any, value: Any) -> None:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        digest.update(f"<{type(value).__qualname__}".encode())
        for field in dataclasses.fields(value):
            digest.update(field.name.encode() + b"=")
            _feed(digest, getattr(value, field.name))
        digest.update(b">")
    elif isinstance(value, np.ndarray):
        digest.update(f"a{value.dtype.str}{value.shape}".encode())
        digest.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (str, bool, int, type(None))) or isinstance(value, np.integer | np.bool_):
        digest.update(f"{type(value).__name__}:{value!r};".encode())
    elif isinstance(value, (float, np.floating)):
        digest.update(b"f" + struct.pack("<d", float(value)))
    elif isinstance(value, Enum):
        digest.update(f"e{type(value).__qualname__}.{value.name};".encode())
    elif isinstance(value, dict):
        digest.update(b"{")
        for key, item in value.items():
            _feed(digest, key)
            _feed(digest, item)
        digest.update(b"}")
    elif isinstance(value, (list, tuple)):
        digest.update(b"[" if isinstance(value, list) else b"(")
        for item in value:
            _feed(digest, item)
        digest.update(b"]")
    elif isinstance(value, (set, frozenset)):
        digest.update(b"s")
        for item in sorted(value, key=repr):
            _feed(digest, item)
    elif isinstance(value, Path):
        digest.update(f"p{value};".encode())
    else:
        digest.update(pickle.dumps(value, protocol=5))


def write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


class Cache:
    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def key_path(self, key: str) -> Path:
        return self.root / "keys" / key[:2] / key

    def object_path(self, digest: str) -> Path:
        return self.root / "objects" / digest[:2] / digest

    def check_writable(self) -> None:
        """The cache directory exists or can be made, takes files and is a cache (its tag,
        or nothing but a cache's files): else a diagnostic."""
        from demo2prog.diagnostics import DemoError

        if self.root.exists() and not self.root.is_dir():
            raise DemoError(str(self.root), "cannot use as the build cache: not a directory")
        if self.root.exists():
            self._check_own()
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            handle, probe = tempfile.mkstemp(prefix=".probe.", dir=self.root)
            os.close(handle)
            os.unlink(probe)
            if not (self.root / TAG_NAME).is_file():
                write_atomic(self.root / TAG_NAME, TAG_TEXT.encode("ascii"))
        except OSError as error:
            raise DemoError(str(self.root), f"cannot use as the build cache: {error.strerror or error}") from None

    def _check_own(self) -> None:
        """A folder that holds what a cache does not is someone else's: the build writes,
        and prune deletes, only in a folder of its own (and never through a link)."""
        from demo2prog.diagnostics import DemoError

        for name in sorted(os.listdir(self.root)):
            path = self.root / name
            if path.is_symlink() or not CACHE_ENTRY.fullmatch(name):
                what = "a symbolic link" if path.is_symlink() else "not a cache file"
                raise DemoError(str(path), f"cannot use {self.root} as the build cache: it holds {name}, {what} (a cache is a folder of its own)")

    def lookup(self, key: str) -> str | None:
        """The digest of the output stored for `key`, if its output is still there."""
        try:
            digest = self.key_path(key).read_text(encoding="ascii").strip()
        except OSError:
            return None
        return digest if self.object_path(digest).is_file() else None

    def load(self, digest: str) -> Any:
        with self.object_path(digest).open("rb") as stream:
            return pickle.load(stream)

    def store(self, key: str, value: Any) -> str:
        digest = fingerprint(value)
        target = self.object_path(digest)
        if not target.is_file():
            write_atomic(target, pickle.dumps(value, protocol=5))
        write_atomic(self.key_path(key), digest.encode("ascii"))
        return digest

    # -- stamps: what an output directory holds

    def relative(self, output: str) -> str:
        """An output directory as seen from the cache (a project moved as a whole keeps its stamps)."""
        return os.path.relpath(Path(output).resolve(), self.root.resolve())

    def stamp_path(self, output: str) -> Path:
        return self.root / "stamps" / f"{sha256_text(self.relative(output))[:32]}.json"

    def stamp(self, output: str) -> dict | None:
        try:
            return json.loads(self.stamp_path(output).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    def write_stamp(self, output: str, stamp: dict) -> None:
        write_atomic(self.stamp_path(output), json.dumps(stamp, indent=1, sort_keys=True).encode("utf-8"))


    # -- pruning

    def prune(self, used: set[Path], dry_run: bool = False) -> Pruned:
        """Remove every stored key, output, stamp and target list not in `used`: regular
        files of the cache's own folders only (a symbolic link is neither followed nor removed)."""
        pruned = Pruned()
        keep = {os.path.abspath(p) for p in used}
        for path, size in self._stored_files():
            if path in keep:
                pruned.kept_files, pruned.kept_bytes = pruned.kept_files + 1, pruned.kept_bytes + size
                continue
            pruned.removed_files, pruned.removed_bytes = pruned.removed_files + 1, pruned.removed_bytes + size
            if not dry_run:
                Path(path).unlink(missing_ok=True)
        return pruned

    def _stored_files(self) -> list[tuple[str, int]]:
        """(absolute path, size) of the regular files under keys/, objects/, stamps/ and targets/."""
        from demo2prog.build.confine import entries

        found = []
        for folder in PRUNED_FOLDERS:
            top = self.root.absolute() / folder
            if top.is_symlink() or not top.is_dir():
                continue
            found += [(entry.path, entry.stat(follow_symlinks=False).st_size) for _, entry in entries(top) if entry.is_file(follow_symlinks=False)]
        return sorted(found)


PRUNED_FOLDERS = ("keys", "objects", "stamps", "targets")
TAG_NAME = "CACHEDIR.TAG"
TAG_TEXT = "Signature: 8a477f597d28d172789f06886806bc55\n# The stage cache of demo2prog build (docs/build.md).\n"
# What a cache folder holds: its folders, files.json, the tag, and the temporary files of
# write_atomic (".NAME.XXXX") and check_writable (".probe.XXXX") while a build writes them.
CACHE_ENTRY = re.compile(rf"(?:{'|'.join(PRUNED_FOLDERS)}|files\.json|CACHEDIR\.TAG|\.(?:files\.json|CACHEDIR\.TAG|probe)\.\w+)")


@dataclasses.dataclass
class Pruned:
    removed_files: int = 0
    removed_bytes: int = 0
    kept_files: int = 0
    kept_bytes: int = 0


class FileDigests:
    """sha256 of input files, recomputed only when size, mtime or inode change."""

    def __init__(self, cache: Cache):
        self.path = cache.root / "files.json"
        try:
            self.known: dict[str, list] = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            self.known = {}
        self.changed = False

    def digest(self, path: str | os.PathLike) -> str:
        resolved = str(Path(path).resolve())
        status = os.stat(resolved)
        signature = [status.st_size, status.st_mtime_ns, status.st_ino]
        entry = self.known.get(resolved)
        if entry is not None and entry[:3] == signature:
            return entry[3]
        digest = hashlib.sha256(Path(resolved).read_bytes()).hexdigest()
        self.known[resolved] = [*signature, digest]
        self.changed = True
        return digest

    def save(self) -> None:
        if self.changed:
            write_atomic(self.path, json.dumps(self.known, sort_keys=True).encode("utf-8"))
            self.changed = False
