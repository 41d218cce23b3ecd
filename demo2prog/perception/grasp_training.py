"""Training data and training for the grasp-type LSTM (`demo2prog train grasp`).

Data comes from the kinematic hand model: 30-frame windows in which a hand holds one
grasp type or changes between two (with a minimum-jerk blend of the joint angles), with
per-window anatomical spread of the joint angles, hand sizes from small to large, left
and right hands, arbitrary wrist orientations that keep turning during the window
(approach directions), tracker noise stronger in depth, outliers, and frames lost or
under the confidence threshold in bursts. Everything is seeded: the same command gives
the same weights on the same machine.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from demo2prog import handmodel
from demo2prog.ir.geometry import quat_to_matrix
from demo2prog.perception.grasp_model import DEFAULT_WEIGHTS, FEATURES, WINDOW, frame_features
from demo2prog.sequence_model import Tagger, Training, build_network, deterministic, fit


@dataclass(frozen=True)
class DataSpec:
    windows: int
    seed: int
    drop_rate: tuple[float, float] = (0.10, 0.25)  # fraction of lost frames per window
    transition_share: float = 0.6  # windows in which the grasp type changes
    transition_frames: tuple[int, int] = (4, 12)
    hand_length: tuple[float, float] = (0.065, 0.110)  # wrist to middle MCP, m
    joint_spread_deg: float = 6.0  # per window, per joint
    joint_jitter_deg: float = 1.5  # per frame
    noise_m: tuple[float, float] = (0.0015, 0.004)  # landmark noise (x, y); depth twice that
    outlier_rate: float = 0.03
    outlier_m: float = 0.010
    turn_rate: float = 1.5  # rad/s, at most, of the wrist during a window


@dataclass
class Windows:
    features: np.ndarray  # (B, T, F) float32
    labels: np.ndarray  # (B, T) int64
    valid: np.ndarray  # (B, T) bool
    left: np.ndarray  # (B,) bool
    hand_length: np.ndarray  # (B,)


def _random_rotations(rng: np.random.Generator, count: int) -> np.ndarray:
    """Uniform random rotation matrices (count, 3, 3)."""
    q = rng.normal(size=(count, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return quat_to_matrix(q)


def _axis_angle_matrices(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues: (..., 3) unit axes and (...) angles -> (..., 3, 3)."""
    x, y, z = np.moveaxis(axes, -1, 0)
    zero = np.zeros_like(x)
    k = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)
    s, c = np.sin(angles)[..., None, None], np.cos(angles)[..., None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _bursts(rng: np.random.Generator, rates: np.ndarray, frames: int) -> np.ndarray:
    """(B, T) mask with about rates[b] of each row covered by bursts of 1-4 frames."""
    mask = np.zeros((len(rates), frames), dtype=bool)
    for _ in range(frames):  # at most T bursts; stop when every row has its share
        short = mask.mean(axis=1) < rates
        if not short.any():
            break
        rows = np.flatnonzero(short)
        start = rng.integers(0, frames, len(rows))
        length = rng.integers(1, 5, len(rows))
        for offset in range(4):
            columns = np.minimum(start + offset, frames - 1)
            mask[rows[offset < length], columns[offset < length]] = True
    return mask


def generate_windows(spec: DataSpec, classes: list[str]) -> Windows:
    rng = np.random.default_rng(spec.seed)
    b, t, c = spec.windows, WINDOW, len(classes)
    shapes = np.stack([handmodel.GRASP_SHAPES[name].angles() for name in classes])  # (C, 20)

    first = rng.integers(0, c, b)
    second = first.copy()
    changes = rng.random(b) < spec.transition_share
    # Changes mostly to or from the open hand, as in a demonstration.
    to_open = rng.random(b) < 0.7
    other = rng.integers(1, c, b)
    second[changes & to_open] = np.where(first[changes & to_open] == 0, other[changes & to_open], 0)
    mixed = changes & ~to_open
    second[mixed] = (first[mixed] + rng.integers(1, c, mixed.sum())) % c

    spread = np.radians(spec.joint_spread_deg)
    start_angles = shapes[first] + rng.normal(0, spread, (b, 20))
    end_angles = shapes[second] + rng.normal(0, spread, (b, 20))
    length = rng.integers(spec.transition_frames[0], spec.transition_frames[1] + 1, b)
    begin = rng.integers(0, t - length + 1)
    frame = np.arange(t)[None]
    s = np.clip((frame - begin[:, None]) / length[:, None], 0.0, 1.0)
    blend = np.where(changes[:, None], s**3 * (10 - 15 * s + 6 * s**2), 0.0)  # (B, T)
    angles = start_angles[:, None] + blend[..., None] * (end_angles - start_angles)[:, None]
    angles += rng.normal(0, np.radians(spec.joint_jitter_deg), angles.shape)
    labels = np.where(blend < 0.5, first[:, None], second[:, None]).astype(np.int64)

    left = rng.random(b) < 0.5
    hand_length = rng.uniform(*spec.hand_length, b)
    local = handmodel.landmarks_local(angles.reshape(b * t, 20), "right").reshape(b, t, 21, 3)
    local[left, ..., 0] *= -1.0
    local *= hand_length[:, None, None, None]

    start_rotation = _random_rotations(rng, b)
    axes = rng.normal(size=(b, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    rate = rng.uniform(0, spec.turn_rate, b)
    turning = _axis_angle_matrices(np.repeat(axes[:, None], t, 1), rate[:, None] * frame / 30.0)  # (B, T, 3, 3)
    rotation = turning @ start_rotation[:, None]
    position = rng.uniform(-0.3, 0.3, (b, 1, 3)) + rng.normal(0, 0.3, (b, 1, 3)) * frame[..., None] / 30.0
    world = position[:, :, None] + np.einsum("btij,btkj->btki", rotation, local)

    sigma = rng.uniform(*spec.noise_m, b)[:, None, None, None] * np.array([1.0, 1.0, 2.0])
    world += rng.normal(0, 1, world.shape) * sigma
    outliers = rng.random((b, t)) < spec.outlier_rate
    world[outliers] += rng.normal(0, spec.outlier_m, world[outliers].shape)
    valid = ~_bursts(rng, rng.uniform(*spec.drop_rate, b), t)

    features = np.zeros((b, t, FEATURES), dtype=np.float32)
    for side, rows in (("left", left), ("right", ~left)):
        if rows.any():
            flat = frame_features(world[rows].reshape(-1, 21, 3), side, valid[rows].ravel())
            features[rows] = flat.reshape(int(rows.sum()), t, FEATURES)
    return Windows(features, labels, valid, left, hand_length)


@dataclass(frozen=True)
class TrainSpec:
    seed: int = 7
    train_windows: int = 24000
    validation_windows: int = 3000
    test_windows: int = 6000
    epochs: int = 14
    batch: int = 256
    learning_rate: float = 3e-3
    hidden: int = 48
    layers: int = 2
    threads: int = 2
    classes: tuple[str, ...] = field(default_factory=lambda: tuple(handmodel.GRASP_NAMES))


def train(spec: TrainSpec, out: Path = DEFAULT_WEIGHTS, on_epoch: Callable[[int, float, float], None] | None = None) -> dict:
    """Train, evaluate on held-out data, write the weights and the model card; return the card."""
    training_plan = Training(spec.seed, spec.epochs, spec.batch, spec.learning_rate, spec.threads)
    deterministic(training_plan)
    classes = list(spec.classes)
    data = DataSpec(spec.train_windows, spec.seed)
    training = generate_windows(data, classes)
    validation = generate_windows(DataSpec(spec.validation_windows, spec.seed + 1), classes)
    held_out = generate_windows(DataSpec(spec.test_windows, spec.seed + 2), classes)

    network = build_network(FEATURES, len(classes), spec.hidden, spec.layers)

    def report(epoch: int, loss: float) -> None:
        if on_epoch is not None:
            on_epoch(epoch, loss, _evaluate(network, validation, classes)["valid_frames"])

    fit(network, training.features, training.labels, training_plan, report)
    results = _evaluate(network, held_out, classes)
    config = {
        "format": "demo2prog/grasp-lstm@1",
        "classes": classes,
        "inputs": FEATURES,
        "hidden": spec.hidden,
        "layers": spec.layers,
        "window": WINDOW,
    }
    Tagger(network, config).save(out)
    card = {
        "model": config,
        "training": {**asdict(spec), "classes": classes, "data": asdict(data)},
        "held_out": {"windows": spec.test_windows, "seed": spec.seed + 2, "data": asdict(DataSpec(spec.test_windows, spec.seed + 2)), **results},
        "parameters": int(sum(p.numel() for p in network.parameters())),
    }
    write_card(card, out)
    return card


def _evaluate(network, windows: Windows, classes: list[str]) -> dict:
    import torch

    with torch.inference_mode():
        logits = torch.cat([network(torch.from_numpy(windows.features[i : i + 2048])) for i in range(0, len(windows.features), 2048)])
    predicted = logits.argmax(-1).numpy()
    correct = predicted == windows.labels
    valid = windows.valid
    small = windows.hand_length < 0.08
    large = windows.hand_length > 0.095

    def rate(mask: np.ndarray) -> float:
        return round(float(correct[mask & valid].mean()), 4)

    confusion = np.zeros((len(classes), len(classes)), dtype=np.int64)
    np.add.at(confusion, (windows.labels[valid], predicted[valid]), 1)
    ones = np.ones_like(valid)
    return {
        "valid_frames": rate(ones),
        "all_frames": round(float(correct.mean()), 4),
        "lost_frames_share": round(float(1 - valid.mean()), 4),
        "left_hands": rate(np.broadcast_to(windows.left[:, None], valid.shape)),
        "right_hands": rate(np.broadcast_to(~windows.left[:, None], valid.shape)),
        "small_hands": rate(np.broadcast_to(small[:, None], valid.shape)),
        "large_hands": rate(np.broadcast_to(large[:, None], valid.shape)),
        "confusion": confusion.tolist(),
    }


def write_card(card: dict, weights: Path) -> None:
    """The model card next to the weights: JSON for machines, Markdown for people."""
    weights.with_suffix(".card.json").write_text(json.dumps(card, indent=1) + "\n", encoding="utf-8")
    classes = card["model"]["classes"]
    held = card["held_out"]
    lines = [
        "# Model card: grasp-type LSTM",
        "",
        "Labels every frame of a hand track with a grasp type (Feix taxonomy) from the 21",
        "MediaPipe landmarks. Written by `demo2prog train grasp`; do not edit.",
        "",
        f"- Classes: {', '.join(classes)} (from demo2prog/data/grasp_shapes.yaml)",
        f"- Network: bidirectional LSTM, {card['model']['layers']} layers of {card['model']['hidden']} units, "
        f"a linear layer per frame; {card['parameters']:,} parameters",
        f"- Input: {WINDOW}-frame windows; per frame the landmarks in the palm frame (wrist origin, palm "
        "length 1, left hands mirrored) and a validity flag",
        f"- Training data: {card['training']['train_windows']:,} generated windows (seed {card['training']['seed']}): "
        "hand lengths {0[0]}-{0[1]} m, left and right hands, any wrist orientation turning up to {1} rad/s, "
        "grasp changes in {2:.0%} of the windows, landmark noise {3[0]}-{3[1]} m (twice in depth), "
        "{4:.0%} outliers, {5[0]:.0%}-{5[1]:.0%} of frames lost in bursts".format(
            card["training"]["data"]["hand_length"],
            card["training"]["data"]["turn_rate"],
            card["training"]["data"]["transition_share"],
            card["training"]["data"]["noise_m"],
            card["training"]["data"]["outlier_rate"],
            card["training"]["data"]["drop_rate"],
        ),
        f"- Training: {card['training']['epochs']} epochs of Adam (one-cycle, peak lr {card['training']['learning_rate']}), "
        f"batches of {card['training']['batch']}, {card['training']['threads']} CPU threads, deterministic algorithms",
        "",
        f"## Held-out accuracy ({held['windows']:,} windows, seed {held['seed']}, {held['lost_frames_share']:.1%} of frames lost)",
        "",
        "| frames | accuracy |",
        "|---|---|",
        f"| tracked (not lost) | {held['valid_frames']:.2%} |",
        f"| all, lost ones included | {held['all_frames']:.2%} |",
        f"| left hands | {held['left_hands']:.2%} |",
        f"| right hands | {held['right_hands']:.2%} |",
        f"| small hands (< 0.08 m) | {held['small_hands']:.2%} |",
        f"| large hands (> 0.095 m) | {held['large_hands']:.2%} |",
        "",
        "## Confusion matrix (tracked frames; rows: truth, columns: predicted)",
        "",
        "| | " + " | ".join(classes) + " |",
        "|---" * (len(classes) + 1) + "|",
    ]
    for name, row in zip(classes, held["confusion"]):
        lines.append(f"| {name} | " + " | ".join(str(v) for v in row) + " |")
    weights.with_suffix(".card.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
