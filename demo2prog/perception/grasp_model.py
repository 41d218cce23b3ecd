"""The grasp-type LSTM: landmark normalisation, the network, and batched inference.

Each frame's 21 landmarks are normalised (wrist at the origin, axes of the palm frame,
palm length 1, left hands mirrored into right hands), flattened and given a validity
flag (0 for frames the tracker lost or scored under the threshold). A bidirectional LSTM
labels every frame of a 30-frame window. At inference the hand's timeline is cut into
windows with a stride of half a window, all windows go through the network as one
batch, and each frame's log-probabilities are averaged over the windows that contain
it: every frame is seen with context on both sides and the work is twice the number
of frames, not thirty times.

The weights ship in demo2prog/models/; `demo2prog train grasp` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from demo2prog import handmodel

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


def build_network(classes: int, hidden: int, layers: int) -> Any:
    import torch
    from torch import nn

    class GraspLSTM(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.lstm = nn.LSTM(FEATURES, hidden, layers, batch_first=True, bidirectional=True)
            self.head = nn.Linear(2 * hidden, classes)

        def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, T, F) -> (B, T, C)
            out, _ = self.lstm(x)
            return self.head(out)

    return GraspLSTM()


@dataclass
class GraspLSTMClassifier:
    """Loads the shipped weights; `predict` labels every frame of a hand track."""

    classes: tuple[str, ...]
    network: Any
    card: dict

    name = "grasp-lstm"

    @staticmethod
    def load(path: Path = DEFAULT_WEIGHTS) -> "GraspLSTMClassifier":
        import torch

        # Hidden states decay towards zero over lost frames; denormal floats would make the
        # CPU kernels ten times slower for no difference in the result. Set before torch
        # starts its worker threads, which inherit the setting.
        torch.set_flush_denormal(True)
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
        config = checkpoint["config"]
        network = build_network(len(config["classes"]), config["hidden"], config["layers"])
        network.load_state_dict(checkpoint["state_dict"])
        network.eval()
        return GraspLSTMClassifier(tuple(config["classes"]), network, config)

    def window_log_probabilities(self, windows: np.ndarray) -> np.ndarray:
        """(B, T, F) features -> (B, T, C) log-probabilities, in batches."""
        import torch

        out = []
        with torch.inference_mode():
            for start in range(0, len(windows), 4096):
                logits = self.network(torch.from_numpy(windows[start : start + 4096]))
                out.append(torch.log_softmax(logits, dim=-1).numpy())
        return np.concatenate(out) if out else np.zeros((0, windows.shape[1], len(self.classes)), np.float32)

    def log_probabilities(self, features: np.ndarray) -> np.ndarray:
        """(N, F) features of a regular timeline -> (N, C), averaged over overlapping windows."""
        n = len(features)
        stride = WINDOW // 2
        count = max(1, int(np.ceil(max(n - WINDOW, 0) / stride)) + 1)
        padded_length = (count - 1) * stride + WINDOW
        padded = np.zeros((padded_length, FEATURES), dtype=np.float32)
        padded[:n] = features
        starts = np.arange(count) * stride
        windows = padded[starts[:, None] + np.arange(WINDOW)[None]]  # (W, T, F)
        scores = self.window_log_probabilities(windows)
        total = np.zeros((padded_length, len(self.classes)), dtype=np.float64)
        hits = np.zeros(padded_length)
        index = (starts[:, None] + np.arange(WINDOW)[None]).ravel()
        np.add.at(total, index, scores.reshape(-1, len(self.classes)))
        np.add.at(hits, index, 1.0)
        return (total / hits[:, None])[:n]

    def predict_track(self, t_ns: np.ndarray, landmarks: np.ndarray, valid: np.ndarray, side: str) -> np.ndarray:
        """Class index for every row of a hand track (rows in time order).

        The rows are placed on a regular frame grid (the median frame period), so the
        frames the tracker lost appear to the network as invalid frames.
        """
        if len(t_ns) == 0:
            return np.zeros(0, dtype=np.int64)
        slot = frame_slots(t_ns)
        features = np.zeros((slot[-1] + 1, FEATURES), dtype=np.float32)
        features[slot] = frame_features(landmarks, side, valid)
        return np.argmax(self.log_probabilities(features)[slot], axis=1).astype(np.int64)


def frame_slots(t_ns: np.ndarray) -> np.ndarray:
    """Index of each stamp on a regular grid with the median frame period."""
    if len(t_ns) < 2:
        return np.zeros(len(t_ns), dtype=np.int64)
    period = float(np.median(np.diff(t_ns)))
    slots = np.round((t_ns - t_ns[0]) / period).astype(np.int64)
    ordinal = np.arange(len(slots))
    return np.maximum.accumulate(slots - ordinal) + ordinal  # strictly increasing despite jitter


@lru_cache(maxsize=1)
def shipped_classifier() -> GraspLSTMClassifier:
    return GraspLSTMClassifier.load(DEFAULT_WEIGHTS)
