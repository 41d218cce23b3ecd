"""Readback figures: parsing every golden RAPID and URScript artifact back into program IR.

Prints lines per second per language (best of three). No thresholds: the numbers are for
people, tests never assert on time.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from demo2prog.readback import read_rapid, read_urscript  # noqa: E402


def main() -> None:
    for pattern, read in (("*/rapid/*.mod", read_rapid), ("*/urscript/*.script", read_urscript)):
        files = sorted((ROOT / "golden").glob(pattern))
        texts = [(str(f.relative_to(ROOT)), f.read_text(encoding="utf-8")) for f in files]
        lines = sum(text.count("\n") for _, text in texts)
        best = float("inf")
        for _ in range(3):
            start = time.perf_counter()
            instructions = sum(len(read(text, origin).all_instructions()) for origin, text in texts)
            best = min(best, time.perf_counter() - start)
        print(f"{pattern}: {len(files)} files, {lines} lines, {instructions} instructions in {best * 1000:.0f} ms ({lines / best:,.0f} lines/s)")


if __name__ == "__main__":
    main()
