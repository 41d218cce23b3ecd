"""Perception throughput and grasp accuracy, measured in one run.

- throughput: the bundled control-cabinet recording repeated to a 10-minute, 30 fps,
  two-hand demonstration, through the whole perception stage (filters, LSTM, objects);
- accuracy: the shipped LSTM and the per-frame prototype baseline on freshly generated
  held-out windows (a seed training never used, 10-30 % of frames lost).
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from demo2prog.frontend import read_recording  # noqa: E402
from demo2prog.ir.recording import HandTrack  # noqa: E402
from demo2prog.perception import PerceptionOptions, perceive  # noqa: E402
from demo2prog.perception.grasp import default_classifier  # noqa: E402
from demo2prog.perception.grasp_model import shipped_classifier  # noqa: E402
from demo2prog.perception.grasp_training import DataSpec, generate_windows  # noqa: E402


def ten_minutes(recording):
    """Tile each hand track (and the objects' time axes) to 600 s."""
    span = recording.end_ns - recording.start_ns + 33_333_333
    copies = int(np.ceil(600e9 / span))
    hands = []
    for hand in recording.hands:
        t = np.concatenate([hand.t_ns + k * span for k in range(copies)])
        keep = t < recording.start_ns + 600e9
        hands.append(HandTrack(hand.side, t[keep], np.tile(hand.landmarks, (copies, 1, 1))[keep], np.tile(hand.score, copies)[keep]))
    return replace(recording, hands=hands, end_ns=recording.start_ns + int(600e9))


def throughput() -> None:
    demo = read_recording(str(ROOT / "examples" / "control_cabinet" / "demo.mcap"))
    long = ten_minutes(demo)
    frames = sum(len(h.t_ns) for h in long.hands)
    sizes = {o.id: (0.05, 0.05, 0.05) for o in long.objects}
    for name in ("lstm", "prototype"):
        options = PerceptionOptions(grasp_classifier=name)
        perceive(demo, sizes, options)  # load the model outside the timing
        best = min(_timed(lambda: perceive(long, sizes, options)) for _ in range(3))
        print(f"perception ({name:9}): {frames:,} landmark frames (600 s, 2 hands, {len(long.objects)} objects) "
              f"in {best:.3f} s = {frames / best:,.0f} frames/s, {600 / best:,.0f}x real time")


def accuracy() -> None:
    lstm = shipped_classifier()
    data = generate_windows(DataSpec(3000, seed=4242, drop_rate=(0.10, 0.30)), list(lstm.classes))
    lost = 1 - data.valid.mean()
    predicted = np.argmax(lstm.window_log_probabilities(data.features), axis=-1)
    lstm_accuracy = float(((predicted == data.labels) & data.valid).sum() / data.valid.sum())
    # The baseline sees single frames: rebuild them from the same generator's landmarks.
    baseline = default_classifier()
    features = data.features[data.valid][:, :60].reshape(-1, 20, 3)
    landmarks = np.concatenate([np.zeros((len(features), 1, 3)), features], axis=1)
    baseline_accuracy = float((np.argmax(baseline.log_likelihood(landmarks), axis=1) == data.labels[data.valid]).mean())
    print(f"grasp accuracy on {data.valid.sum():,} tracked held-out frames ({lost:.0%} lost): "
          f"LSTM {lstm_accuracy:.2%}, prototype baseline {baseline_accuracy:.2%}")


def _timed(work) -> float:
    start = time.perf_counter()
    work()
    return time.perf_counter() - start


if __name__ == "__main__":
    throughput()
    accuracy()
