"""Where a build may write and what it may delete (docs/build.md, "Where a build reads, writes and deletes").

- Outputs and the manifest's cache resolve (symbolic links followed) inside the build's
  root: the current directory when it holds the manifest, else the manifest's folder.
  A job's output directory is never a symbolic link itself.
- An output directory that exists is replaced only when everything in it is something
  the build writes there: the files the job writes now or wrote last time (its stamp in
  the cache), and validation/ (written by `demo2prog validate`). A symbolic link, or any
  other file, makes the build refuse: it deletes only what it wrote, and never through a link.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterator

# What the build writes at the top of an output directory, besides a folder per target.
OUTPUT_FOLDERS = ("ir", "validation")
OUTPUT_FILES = ("report.html",)


def build_root(manifest_folder: str | os.PathLike) -> Path:
    """The folder a build writes in: the current directory if it holds the manifest's
    folder (`demo2prog build --manifest examples/manifest.toml` may write ../build/),
    else the manifest's folder."""
    folder, here = Path(os.path.realpath(manifest_folder)), Path(os.path.realpath(os.getcwd()))
    return here if here == folder or here in folder.parents else folder


def is_inside(path: str | os.PathLike, root: Path) -> bool:
    """`path`, its symbolic links (and those of the folders above it) followed, is `root`
    (a real path, as build_root gives) or below it."""
    return contains(root, Path(os.path.realpath(path)))


def contains(root: Path, path: Path) -> bool:
    """`path` is `root` or below it (both real paths)."""
    return path == root or root in path.parents


def has_nul(value: str) -> bool:
    return "\0" in value


NAME_MAX_BYTES = 255  # one name in a path, as Linux and macOS file systems allow
PATH_MAX_BYTES = 4095


def overlong(value: str) -> str | None:
    """Why `value` cannot be a path on the file system (a name or the whole too long), or None."""
    if len(value.encode("utf-8", "surrogatepass")) > PATH_MAX_BYTES:
        return f"the path is longer than {PATH_MAX_BYTES} bytes"
    if any(len(part.encode("utf-8", "surrogatepass")) > NAME_MAX_BYTES for part in value.split("/")):
        return f"a name in the path is longer than {NAME_MAX_BYTES} bytes"
    return None


def entries(root: Path) -> Iterator[tuple[str, os.DirEntry]]:
    """Every entry below `root` (relative POSIX path, entry), symbolic links not followed."""
    pending = [(root, "")]
    while pending:
        folder, prefix = pending.pop()
        with os.scandir(folder) as listing:
            for entry in sorted(listing, key=lambda e: e.name):
                relative = f"{prefix}{entry.name}"
                yield relative, entry
                if entry.is_dir(follow_symlinks=False):
                    pending.append((Path(entry.path), relative + "/"))


def foreign_entry(output: Path, written: Callable[[str, bool], bool]) -> str | None:
    """The first entry of an existing output directory that the build did not write, as
    `written(relative path, is a folder)` says; a symbolic link or a special file always
    counts. None when the folder holds only the build's files (or does not exist)."""
    if not output.is_dir() or output.is_symlink():
        return None
    for relative, entry in entries(output):
        is_folder = entry.is_dir(follow_symlinks=False)
        if entry.is_symlink() or not (is_folder or entry.is_file(follow_symlinks=False)) or not written(relative, is_folder):
            return relative
    return None


def written_by_a_build(targets: tuple[str, ...], stamped: set[str]) -> Callable[[str, bool], bool]:
    """What any build may have written, by the first component of its path (a folder per
    target, ir/, validation/, report.html), and the files of the output's stamp: checked
    before anything is built, when the job's file names are not known yet."""
    folders = set(targets) | set(OUTPUT_FOLDERS)

    def written(relative: str, is_folder: bool) -> bool:
        top, _, rest = relative.partition("/")
        return relative in stamped or (top in folders if (rest or is_folder) else top in OUTPUT_FILES)

    return written


def written_by_this_job(files: set[str]) -> Callable[[str, bool], bool]:
    """What the job writes now or wrote last time, folders on the way to them, and validation/."""
    folders = {str(Path(path).parent.as_posix()) for path in files}
    folders = {parent for folder in folders for parent in _ancestors(folder)}

    def written(relative: str, is_folder: bool) -> bool:
        if (relative == "validation" and is_folder) or relative.startswith("validation/"):
            return True
        return relative in folders if is_folder else relative in files

    return written


def _ancestors(folder: str) -> Iterator[str]:
    parts = folder.split("/")
    for end in range(1, len(parts) + 1):
        if parts[:end] != ["."]:
            yield "/".join(parts[:end])
