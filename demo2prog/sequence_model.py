"""Per-frame sequence tagging with a bidirectional LSTM, shared by the grasp-type model
(perception) and the action segmenter (segmentation).

A network labels every frame of a fixed-length window. At inference a timeline is cut
into windows with a stride of half a window, all windows go through the network as one
batch, and each frame's log-probabilities are averaged over the windows that contain
it: every frame gets context on both sides for twice the work of one pass, not
`window` times. Checkpoints hold the state dict and a JSON-able config (classes, sizes).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


def build_network(inputs: int, classes: int, hidden: int, layers: int) -> Any:
    import torch
    from torch import nn

    class FrameTagger(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.lstm = nn.LSTM(inputs, hidden, layers, batch_first=True, bidirectional=True)
            self.head = nn.Linear(2 * hidden, classes)

        def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, T, F) -> (B, T, C)
            out, _ = self.lstm(x)
            return self.head(out)

    return FrameTagger()


@dataclass
class Tagger:
    network: Any
    config: dict  # classes, inputs, hidden, layers, window, and model-specific entries

    @property
    def classes(self) -> tuple[str, ...]:
        return tuple(self.config["classes"])

    @property
    def window(self) -> int:
        return int(self.config["window"])

    @staticmethod
    def load(path: Path) -> "Tagger":
        import torch

        # Hidden states decay towards zero over lost frames; denormal floats would make the
        # CPU kernels ten times slower for no difference in the result. Set before torch
        # starts its worker threads, which inherit the setting.
        torch.set_flush_denormal(True)
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
        config = checkpoint["config"]
        network = build_network(config["inputs"], len(config["classes"]), config["hidden"], config["layers"])
        network.load_state_dict(checkpoint["state_dict"])
        network.eval()
        return Tagger(network, config)

    def save(self, path: Path) -> None:
        import torch

        path.parent.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().clone() for k, v in self.network.state_dict().items()}
        torch.save({"config": self.config, "state_dict": state}, path)

    def window_log_probabilities(self, windows: np.ndarray) -> np.ndarray:
        """(B, T, F) inputs -> (B, T, C) log-probabilities, in batches."""
        import torch

        out = []
        with torch.inference_mode():
            for start in range(0, len(windows), 4096):
                logits = self.network(torch.from_numpy(np.ascontiguousarray(windows[start : start + 4096], dtype=np.float32)))
                out.append(torch.log_softmax(logits, dim=-1).numpy())
        if not out:
            return np.zeros((0, windows.shape[1], len(self.classes)), np.float32)
        return np.concatenate(out)

    def log_probabilities(self, inputs: np.ndarray) -> np.ndarray:
        """(N, F) inputs of a regular timeline -> (N, C), averaged over overlapping windows."""
        n, width = inputs.shape
        window = self.window
        stride = window // 2
        count = max(1, int(np.ceil(max(n - window, 0) / stride)) + 1)
        padded_length = (count - 1) * stride + window
        padded = np.zeros((padded_length, width), dtype=np.float32)
        padded[:n] = inputs
        starts = np.arange(count) * stride
        index = starts[:, None] + np.arange(window)[None]  # (W, T)
        scores = self.window_log_probabilities(padded[index])
        total = np.zeros((padded_length, len(self.classes)), dtype=np.float64)
        hits = np.zeros(padded_length)
        np.add.at(total, index.ravel(), scores.reshape(-1, len(self.classes)))
        np.add.at(hits, index.ravel(), 1.0)
        return (total / hits[:, None])[:n]


@dataclass(frozen=True)
class Training:
    """How a tagger is trained: Adam with a one-cycle schedule, deterministic on one machine."""

    seed: int
    epochs: int
    batch: int
    learning_rate: float
    threads: int = 2


def deterministic(training: Training) -> None:
    import torch

    torch.manual_seed(training.seed)
    torch.set_num_threads(training.threads)
    torch.use_deterministic_algorithms(True)


def fit(network: Any, x: np.ndarray, y: np.ndarray, training: Training, after_epoch=None) -> Any:
    """Train `network` on windows x (B, T, F) with per-frame labels y (B, T); calls
    after_epoch(epoch, mean loss) after each epoch. Returns the network in eval mode."""
    import torch

    classes = network.head.out_features
    optimiser = torch.optim.Adam(network.parameters(), lr=training.learning_rate)
    steps = training.epochs * int(np.ceil(len(x) / training.batch))
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=training.learning_rate, total_steps=steps)
    loss_function = torch.nn.CrossEntropyLoss()
    x_all, y_all = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)), torch.from_numpy(y)
    generator = torch.Generator().manual_seed(training.seed)
    for epoch in range(training.epochs):
        network.train()
        order = torch.randperm(len(x_all), generator=generator)
        total = 0.0
        for start in range(0, len(order), training.batch):
            rows = order[start : start + training.batch]
            loss = loss_function(network(x_all[rows]).reshape(-1, classes), y_all[rows].reshape(-1))
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            total += float(loss.detach()) * len(rows)
        network.eval()
        if after_epoch is not None:
            after_epoch(epoch, total / len(order))
    return network


def frame_slots(t_ns: np.ndarray) -> np.ndarray:
    """Index of each stamp on a regular grid with the median frame period."""
    if len(t_ns) < 2:
        return np.zeros(len(t_ns), dtype=np.int64)
    period = float(np.median(np.diff(t_ns)))
    slots = np.round((t_ns - t_ns[0]) / period).astype(np.int64)
    ordinal = np.arange(len(slots))
    return np.maximum.accumulate(slots - ordinal) + ordinal  # strictly increasing despite jitter


def on_grid(t_ns: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Place per-row inputs (N, F) on the regular frame grid; gaps stay zero (invalid).

    Returns the grid (G, F) and each row's slot.
    """
    slot = frame_slots(t_ns)
    grid = np.zeros(((slot[-1] + 1) if len(slot) else 0, rows.shape[1]), dtype=np.float32)
    grid[slot] = rows
    return grid, slot
