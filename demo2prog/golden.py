"""Golden files: the expected artifacts and IR of a compile, compared byte for byte.

The recording IR (ir/recording.json) is left out: it is the decoded input, several MB,
and the MCAP file it comes from is itself under version control.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path

from demo2prog.diagnostics import DemoError
from demo2prog.pipeline import CompileResult, write_tree

EXCLUDED = frozenset({"ir/recording.json"})


@dataclass
class Report:
    compared: int = 0
    differences: list[str] = field(default_factory=list)
    diff: str = ""


def golden_files(result: CompileResult) -> dict[str, str]:
    return {path: text for path, text in result.artifacts.items() if path not in EXCLUDED}


def compare(result: CompileResult, golden: str) -> Report:
    return compare_files(golden_files(result), golden)


def compare_tree(output: str, golden: str) -> Report:
    """Compare a build's output directory (its artifacts and IR; not report.html nor
    validation/) with a golden directory."""
    root = Path(output)
    compared = [p for p in sorted(root.rglob("*")) if p.is_file() and _compared(str(p.relative_to(root)))]
    produced = {}
    for path in compared:
        try:
            produced[str(path.relative_to(root))] = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as error:
            raise DemoError(str(path), f"cannot compare with the golden file: {error}") from None
    return compare_files(produced, golden)


def _compared(relative: str) -> bool:
    return relative not in EXCLUDED and relative != "report.html" and not relative.startswith("validation/")


def compare_files(produced: dict[str, str], golden: str) -> Report:
    root = Path(golden)
    if not root.is_dir():
        raise DemoError(golden, "golden directory not found (create it with `demo2prog check ... --update`)")
    expected = {str(p.relative_to(root)): p for p in sorted(root.rglob("*")) if p.is_file()}
    report = Report()
    chunks: list[str] = []
    for path in sorted(set(produced) | set(expected)):
        report.compared += 1
        old = expected[path].read_text(encoding="utf-8") if path in expected else None
        new = produced.get(path)
        if old == new:
            continue
        report.differences.append(path)
        chunks.extend(
            difflib.unified_diff(
                (old or "").splitlines(keepends=True),
                (new or "").splitlines(keepends=True),
                fromfile=f"golden/{path}" if old is not None else "/dev/null",
                tofile=f"compiled/{path}" if new is not None else "/dev/null",
            )
        )
    report.diff = "".join(line if line.endswith("\n") else line + "\n" for line in chunks)
    return report


def update_golden(result: CompileResult, golden: str) -> None:
    write_tree(golden_files(result), golden)
