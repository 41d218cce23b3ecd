"""Seeded demonstration generator: `demo2prog synth SCENARIO -o FILE --seed N`."""

from demo2prog.synth.generator import Demonstration, NoiseModel, generate
from demo2prog.synth.scenarios import SCENARIOS, Scenario
from demo2prog.synth.writer import write_demonstration

__all__ = ["SCENARIOS", "Scenario", "Demonstration", "NoiseModel", "generate", "write_demonstration"]
