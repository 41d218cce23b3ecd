"""Hypothesis profiles of the fuzzing harness (docs/reliability.md), loaded by the test modules that import it.

HYPOTHESIS_PROFILE=ci (the default, what `make test` runs): derandomised, so every run
draws the same cases, and sized to a few minutes on two cores. HYPOTHESIS_PROFILE=fuzz
(`make fuzz`): random, FUZZ_EXAMPLES cases per reading test (default 2000) and
FUZZ_COMPILES per whole-CLI test (default 40), failures kept in .hypothesis/."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, Phase, settings

QUIET = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example, HealthCheck.filter_too_much]
CI_EXAMPLES = {"loader": 40, "cli": 2}
FUZZ_EXAMPLES = {"loader": int(os.environ.get("FUZZ_EXAMPLES", 2000)), "cli": int(os.environ.get("FUZZ_COMPILES", 40))}

NO_SHRINK = (Phase.explicit, Phase.reuse, Phase.generate)  # shrinking reruns a case hundreds of times
settings.register_profile("ci", derandomize=True, database=None, deadline=None, suppress_health_check=QUIET, print_blob=True,
                          phases=NO_SHRINK)
settings.register_profile("fuzz", deadline=None, suppress_health_check=QUIET, print_blob=True)
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
settings.load_profile(PROFILE)


def examples(kind: str, scale: float = 1.0) -> int:
    """Cases for a test of `kind` ('loader': the reading stage in-process; 'cli': whole runs)."""
    table = FUZZ_EXAMPLES if PROFILE == "fuzz" else CI_EXAMPLES
    return max(1, int(table[kind] * scale))


def loader_settings(scale: float = 1.0) -> settings:
    return settings(max_examples=examples("loader", scale))  # the profile's phases: ci does not shrink


def cli_settings(scale: float = 1.0) -> settings:
    return settings(max_examples=examples("cli", scale), phases=NO_SHRINK)  # a whole compile is too dear to shrink

