"""Learned action segmentation: non-prehensile and continuous actions (seed 001).

A bidirectional LSTM tags each frame of a hand with a motion (Flip, Push, Turn,
MoveGrasped, or Other) from windows of per-frame inputs that fuse the hand skeleton with
the interacted object: the normalised skeleton, the palm velocity, the grasp type, the
kind of the object near the fingers and its distance. Post-processing follows seed 001
§2.2: the intervals between "Other" segments each take their most frequent motion, and
intervals shorter than half the window are dropped.

Object kinds are the model's small vocabulary (ToggleSwitch, Button, Crank, ...): an
object takes the first kind among the ancestors of its OWL class, so a user's subclass
of ToggleSwitch is a ToggleSwitch to the model.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from demo2prog.ir.features import NO_OBJECT, Features, HandFeatures
from demo2prog.sequence_model import Tagger, on_grid

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
DEFAULT_WEIGHTS = MODELS_DIR / "segmenter.pt"
OTHER = "Other"
NOTHING = "Nothing"
VELOCITY_SCALE = 0.5  # m/s
DISTANCE_SCALE = 0.1  # m


@dataclass(frozen=True)
class MotionInterval:
    motion: str
    hand: str
    first: int  # frame indices into the hand's features (inclusive)
    last: int


def input_width(grasp_classes: list[str], object_kinds: list[str]) -> int:
    return 60 + 1 + 4 + len(grasp_classes) + len(object_kinds) + 1


def frame_inputs(hand: HandFeatures, features: Features, kinds: dict[str, str], config: dict) -> np.ndarray:
    """(N, F) inputs for the kept frames of one hand (see the module docstring)."""
    n = len(hand.t_ns)
    grasp_vocabulary: list[str] = config["grasp_classes"]
    kind_vocabulary: list[str] = config["object_kinds"]
    t = (hand.t_ns - hand.t_ns[0]) / 1e9 if n else np.zeros(0)
    velocity = np.gradient(hand.position, t, axis=0) if n > 1 else np.zeros((n, 3))
    grasp_index = np.array([grasp_vocabulary.index(c) if c in grasp_vocabulary else 0 for c in features.grasp_classes])
    object_kind = np.array([kind_vocabulary.index(kinds.get(o, NOTHING)) for o in features.object_ids] + [kind_vocabulary.index(NOTHING)])
    near = np.where(hand.nearest_object == NO_OBJECT, len(features.object_ids), hand.nearest_object)
    inputs = np.zeros((n, input_width(grasp_vocabulary, kind_vocabulary)), dtype=np.float32)
    inputs[:, :60] = hand.skeleton
    inputs[:, 60] = 1.0
    inputs[:, 61:64] = np.clip(velocity / VELOCITY_SCALE, -4, 4)
    inputs[:, 64] = np.clip(hand.speed / VELOCITY_SCALE, 0, 4)
    column = 65
    inputs[np.arange(n), column + grasp_index[hand.grasp]] = 1.0
    column += len(grasp_vocabulary)
    inputs[np.arange(n), column + object_kind[near]] = 1.0
    column += len(kind_vocabulary)
    inputs[:, column] = np.clip(np.nan_to_num(hand.object_distance, posinf=DISTANCE_SCALE) / DISTANCE_SCALE, 0, 1)
    return inputs


def object_kind(ancestors: list[str], vocabulary: list[str]) -> str:
    """The first kind of the model's vocabulary among the class and its ancestors."""
    return next((c for c in ancestors if c in vocabulary), NOTHING)


@dataclass
class ActionSegmenter:
    tagger: Tagger

    name = "segmenter-lstm"

    @property
    def motions(self) -> tuple[str, ...]:
        return self.tagger.classes

    @property
    def object_kinds(self) -> list[str]:
        return list(self.tagger.config["object_kinds"])

    @staticmethod
    def load(path: Path = DEFAULT_WEIGHTS) -> "ActionSegmenter":
        return ActionSegmenter(Tagger.load(path))

    def frame_motions(self, hand: HandFeatures, features: Features, kinds: dict[str, str]) -> np.ndarray:
        """(N,) motion index per kept frame of the hand."""
        if len(hand.t_ns) == 0:
            return np.zeros(0, dtype=np.int64)
        grid, slot = on_grid(hand.t_ns, frame_inputs(hand, features, kinds, self.tagger.config))
        return np.argmax(self.tagger.log_probabilities(grid)[slot], axis=1).astype(np.int64)

    def intervals(self, hand: HandFeatures, features: Features, kinds: dict[str, str]) -> list[MotionInterval]:
        labels = self.frame_motions(hand, features, kinds)
        return post_process(labels, self.motions, hand.side, self.tagger.window)


def post_process(labels: np.ndarray, motions: tuple[str, ...], side: str, window: int) -> list[MotionInterval]:
    """Seed 001 §2.2: one motion per interval between "Other" segments (the most frequent),
    intervals shorter than half the window dropped."""
    other = motions.index(OTHER)
    active = labels != other
    edges = np.diff(np.concatenate([[0], active.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    out = []
    for first, last in zip(starts, ends):
        if last - first + 1 < window / 2:
            continue
        counts = np.bincount(labels[first : last + 1], minlength=len(motions))
        counts[other] = 0
        out.append(MotionInterval(motions[int(np.argmax(counts))], side, int(first), int(last)))
    return out


@lru_cache(maxsize=1)
def shipped_segmenter() -> ActionSegmenter:
    return ActionSegmenter.load(DEFAULT_WEIGHTS)
