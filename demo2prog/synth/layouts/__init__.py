"""Random layouts of the bundled scenarios: `demo2prog synth SCENARIO --layout random --seed N`."""

from demo2prog.synth.layouts.registry import RANDOM_LAYOUTS, draw_layout

__all__ = ["RANDOM_LAYOUTS", "draw_layout"]
