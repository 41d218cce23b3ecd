"""The fuzzing harness's figures (docs/reliability.md): for each family, the cases run by
the reading stage and by the whole CLI, how many the reader accepted and refused, the
failures and their distinct causes, and the time taken.

It runs tests/fuzz one family at a time in a fresh pytest, with FUZZ_KEEP_GOING (a
failing case is counted and the run goes on) and FUZZ_STATS (one line per case), then
prints the table as Markdown. The profile is `ci` unless HYPOTHESIS_PROFILE says otherwise
(the `fuzz` profile reads FUZZ_EXAMPLES and FUZZ_COMPILES).

    python benchmarks/fuzz_figures.py [--family mcap ...] [--findings DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FAMILIES = {"mcap": "test_fuzz_mcap.py", "cell": "test_fuzz_cell.py", "owl": "test_fuzz_owl.py",
            "manifest": "test_fuzz_manifest.py", "names": "test_fuzz_names.py"}


def run_family(family: str, findings: str | None) -> tuple[list[dict], float]:
    """The family's cases (one dict each) and the wall time of its pytest run."""
    with tempfile.TemporaryDirectory() as folder:
        stats = Path(folder) / "stats.jsonl"
        env = dict(os.environ, FUZZ_KEEP_GOING="1", FUZZ_STATS=str(stats))
        if findings:
            env["FUZZ_FINDINGS"] = findings
        command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(ROOT / "tests" / "fuzz" / FAMILIES[family])]
        start = time.monotonic()
        subprocess.run(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, check=False)
        seconds = time.monotonic() - start
        rows = [json.loads(line) for line in stats.read_text().splitlines()] if stats.exists() else []
    return rows, seconds


def summary(family: str, rows: list[dict], seconds: float) -> dict:
    loader = [r for r in rows if r["stage"] == "loader"]
    cli = [r for r in rows if r["stage"] == "cli"]
    results = Counter(r["result"] for r in loader)
    failed = [r for r in rows if r["result"] == "FAILED"]
    return {
        "family": family,
        "read": len(loader),
        "accepted": results["accepted"],
        "refused": results["refused"],
        "whole runs": len(cli),
        "exits": ", ".join(f"{k}: {v}" for k, v in sorted(Counter(r["result"] for r in cli).items())) or "-",
        "failures": len(failed),
        "causes": len({r["signature"] for r in failed}),
        "seconds": round(seconds),
    }


def table(lines: list[dict]) -> str:
    header = list(lines[0])
    rows = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    rows += ["| " + " | ".join(str(line[k]) for k in header) + " |" for line in lines]
    return "\n".join(rows)


def causes(family: str, rows: list[dict]) -> list[str]:
    found = Counter(r["signature"] for r in rows if r["result"] == "FAILED")
    return [f"- {family}: {count} x {signature}" for signature, count in found.most_common()]


def refusals(family: str, rows: list[dict], count: int = 6) -> list[str]:
    """A few of the family's refusals, one per kind of message (numbers and quotes aside)."""
    kinds: dict[str, str] = {}
    for row in rows:
        message = row.get("message", "")
        if row["result"] in ("refused", "exit 2") and message:
            kinds.setdefault(re.sub(r"'[^']*'|\d+", "_", message.split(": ", 2)[-1])[:60], message)
    return [f"- {family}: `{message}`" for message in list(kinds.values())[:count]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", action="append", choices=sorted(FAMILIES), help="Only these families (repeatable).")
    parser.add_argument("--findings", help="Keep each failing input in this folder (FUZZ_FINDINGS).")
    args = parser.parse_args()
    lines, notes, samples = [], [], []
    for family in args.family or list(FAMILIES):
        rows, seconds = run_family(family, args.findings)
        lines.append(summary(family, rows, seconds))
        notes += causes(family, rows)
        samples += refusals(family, rows)
        print(f"{family}: {len(rows)} cases in {seconds:.0f} s", file=sys.stderr)
    print(f"profile: {os.environ.get('HYPOTHESIS_PROFILE', 'ci')}\n")
    print(table(lines))
    if notes:
        print("\nfailure causes (the property, or the last line of the traceback):\n")
        print("\n".join(notes))
    if samples:
        print("\nwhat refusals look like:\n")
        print("\n".join(samples))


if __name__ == "__main__":
    main()
