"""The grasp-type LSTM: landmark normalisation, the network, and batched inference.

Each frame's 21 landmarks are normalised (wrist at the origin, axes of the palm frame,
palm length 1, left hands mirrored into right hands), flattened and given a validity
flag (0 for frames the tracker lost or scored under the threshold). A bidirectional LSTM
(sequence_model.Tagger) gives every frame of 30-frame windows its class probabilities;
the labels are the best path through them (grasp_decoding.py).

The weights ship in demo2prog/models/; `demo2prog train grasp` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from demo2prog import handmodel
from demo2prog.perception.grasp_decoding import SWITCH_COST, GraspReading, decode, normalised
from demo2prog.sequence_model import Tagger, on_grid

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
DEFAULT_WEIGHTS = MODELS_DIR / "grasp_lstm.pt"
WINDOW = 30
FEATURES = 20 * 3 + 1  # landmarks 1..20 in the palm frame, and the validity flag


def normalise(landmarks: np.ndarray, side: str) -> np.ndarray:
    """(N, 21, 3) world landmarks -> (N, 60) hand-centred, palm-scaled, right-handed."""
    if len(landmarks) == 0:
        return np.zeros((0, 60))
    rotation = handmodel.palm_frames(landmarks, side)  # columns: palm axes in the world
    centred = landmarks - landmarks[:, :1]
    local = np.einsum("nji,nkj->nki", rotation, centred)
    local /= handmodel.palm_length(landmarks)[:, None, None]
    if side == "left":
        local[..., 0] *= -1.0
    return local[:, 1:].reshape(len(landmarks), 60)


def frame_features(landmarks: np.ndarray, side: str, valid: np.ndarray) -> np.ndarray:
    """(N, 61) network input; invalid frames are zeros with flag 0."""
    features = np.zeros((len(landmarks), FEATURES), dtype=np.float32)
    if valid.any():
        features[valid, :60] = normalise(landmarks[valid], side)
        features[valid, 60] = 1.0
    return features


@dataclass
class GraspLSTMClassifier:
    """The shipped grasp-type tagger; `predict_track` labels every frame of a hand track."""

    tagger: Tagger

    name = "grasp-lstm"

    @property
    def classes(self) -> tuple[str, ...]:
        return self.tagger.classes

    @staticmethod
    def load(path: Path = DEFAULT_WEIGHTS) -> "GraspLSTMClassifier":
        return GraspLSTMClassifier(Tagger.load(path))

    def window_log_probabilities(self, windows: np.ndarray) -> np.ndarray:
        return self.tagger.window_log_probabilities(windows)

    def predict_track(self, t_ns: np.ndarray, landmarks: np.ndarray, valid: np.ndarray, side: str) -> np.ndarray:
        """Class index for every row of a hand track (rows in time order)."""
        return self.read_track(t_ns, landmarks, valid, side).labels

    def read_track(self, t_ns: np.ndarray, landmarks: np.ndarray, valid: np.ndarray, side: str, switch_cost: float = SWITCH_COST) -> GraspReading:
        """Every row's class probabilities and its class on the best path through them
        (grasp_decoding.py).

        The rows are placed on a regular frame grid (the median frame period), so the
        frames the tracker lost appear to the network as invalid frames; the path runs
        over the whole grid, lost frames included.
        """
        if len(t_ns) == 0:
            return GraspReading(np.zeros(0, dtype=np.int64), np.zeros((0, len(self.classes))))
        grid, slot = on_grid(t_ns, frame_features(landmarks, side, valid))
        log_probabilities = normalised(self.tagger.log_probabilities(grid))
        return GraspReading(decode(log_probabilities, switch_cost)[slot], np.exp(log_probabilities[slot]))


@lru_cache(maxsize=1)
def shipped_classifier() -> GraspLSTMClassifier:
    return GraspLSTMClassifier.load(DEFAULT_WEIGHTS)
