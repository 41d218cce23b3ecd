"""From per-frame grasp-type evidence to one grasp type per frame.

The sequence model gives every frame a distribution over the grasp classes. Taking each
frame's most probable class lets a few doubtful frames in the middle of a hold flip the
label (and a flip splits a grasp episode in two). Instead the labels are the most
probable path of a hidden Markov model whose emissions are the frames' probabilities
and whose transitions cost `switch_cost` nats for a change of class and nothing for a
stay (Viterbi): a change is made only where the frames after it favour the new class by
more than e^switch_cost together, so a confident change of grasp is followed at once
and a doubtful stretch keeps the class around it.

Long stretches in which the model is sure of one class need no search: once two
consecutive frames favour the same class by at least the switch cost over every other,
every best path passes through that class there (each other class is then at least a
switch behind). The search runs only between such frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SWITCH_COST = 6.0  # nats: what the frames must favour a new class by, together, to change to it


@dataclass(frozen=True)
class GraspReading:
    """A hand track's grasp types: `labels` (N,) class indices, decoded over time;
    `probabilities` (N, C) the classifier's own per-frame class probabilities (rows sum to 1)."""

    labels: np.ndarray
    probabilities: np.ndarray


def normalised(log_probabilities: np.ndarray) -> np.ndarray:
    """(N, C) log-scores -> log-probabilities whose rows sum to 1 in probability."""
    if log_probabilities.size == 0:
        return log_probabilities.astype(np.float64)
    peak = log_probabilities.max(axis=1, keepdims=True)
    shifted = log_probabilities - peak
    return shifted - np.log(np.exp(shifted).sum(axis=1, keepdims=True))


def decode(log_probabilities: np.ndarray, switch_cost: float = SWITCH_COST) -> np.ndarray:
    """(N,) the class of each frame on the best path through (N, C) per-frame log-probabilities."""
    n, classes = log_probabilities.shape
    labels = np.argmax(log_probabilities, axis=1).astype(np.int64) if n else np.zeros(0, np.int64)
    if n < 2 or classes < 2:
        return labels
    settled = _settled(log_probabilities, labels, switch_cost)
    for start, end in _runs(~settled):
        entering = int(labels[start - 1]) if start > 0 else None
        leaving = int(labels[end]) if end < n else None
        labels[start:end] = _best_path(log_probabilities[start:end], entering, leaving, switch_cost)
    return labels


def _settled(log_probabilities: np.ndarray, labels: np.ndarray, switch_cost: float) -> np.ndarray:
    """(N,) frames every best path labels with their most probable class: the second of
    two consecutive frames that each favour the same class by at least the switch cost."""
    ordered = np.sort(log_probabilities, axis=1)
    sure = ordered[:, -1] - ordered[:, -2] >= switch_cost
    settled = np.zeros(len(labels), dtype=bool)
    settled[1:] = sure[1:] & sure[:-1] & (labels[1:] == labels[:-1])
    return settled


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _best_path(log_probabilities: np.ndarray, entering: int | None, leaving: int | None, switch_cost: float) -> np.ndarray:
    """Viterbi over a stretch between settled frames (`entering`: the class of the one
    before, None at the start of the track; `leaving`: of the one after, None at the end).

    `behind[k]` is how far the best path ending in class k falls behind the best path so
    far; a class more than a switch behind is reached by switching from the best instead.
    """
    m, classes = log_probabilities.shape
    if entering is None:
        behind = log_probabilities[0].max() - log_probabilities[0]
        first = 1
    else:
        behind = np.full(classes, switch_cost)
        behind[entering] = 0.0
        first = 0
    leader = np.zeros(m, dtype=np.int64)  # the best class before frame i
    switched = np.zeros((m, classes), dtype=bool)  # whether frame i's class k was switched to from it
    for i in range(first, m):
        leader[i] = int(np.argmin(behind))
        switched[i] = behind >= switch_cost
        scores = np.minimum(behind, switch_cost) - log_probabilities[i]
        behind = scores - scores.min()
    if leaving is None:
        last = int(np.argmin(behind))
    else:  # the settled frame after came from `leaving` itself or by a switch from the best
        last = leaving if behind[leaving] < switch_cost else int(np.argmin(behind))
    path = np.empty(m, dtype=np.int64)
    path[-1] = last
    for i in range(m - 1, 0, -1):
        path[i - 1] = leader[i] if switched[i, path[i]] else path[i]
    return path
