"""A baseline grasp-type classifier, kept to measure the LSTM against.

`PrototypeGraspClassifier` is a Gaussian classifier with a diagonal covariance over the
hand-shape features of `handmodel.shape_features` (joint bend angles, fingertip
distances), one frame at a time. Its class statistics are estimated from seeded samples
of the kinematic hand model, so it needs no data files. A short majority filter removes
single-frame flicker. Compile uses the trained LSTM (grasp_model.py) unless asked for
this one (`--grasp-classifier prototype`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from demo2prog import handmodel
from demo2prog.perception.grasp_decoding import GraspReading, normalised

SAMPLES_PER_CLASS = 400
JOINT_SPREAD_DEG = 6.0
LANDMARK_NOISE = 0.03  # palm lengths (about 2.7 mm on an adult hand)
MAJORITY_WINDOW = 7  # frames


@dataclass(frozen=True)
class PrototypeGraspClassifier:
    classes: tuple[str, ...]
    mean: np.ndarray  # (C, F)
    inverse_variance: np.ndarray  # (C, F)
    log_norm: np.ndarray  # (C,)

    name = "gaussian-prototype@1"

    @staticmethod
    def fit(seed: int = 0) -> "PrototypeGraspClassifier":
        rng = np.random.default_rng(seed)
        means, variances = [], []
        for name in handmodel.GRASP_NAMES:
            angles = handmodel.GRASP_SHAPES[name].angles()
            samples = angles + np.radians(rng.normal(0.0, JOINT_SPREAD_DEG, (SAMPLES_PER_CLASS, angles.size)))
            points = handmodel.landmarks_local(samples)
            points += rng.normal(0.0, LANDMARK_NOISE, points.shape)
            features = handmodel.shape_features(points)
            means.append(features.mean(axis=0))
            variances.append(features.var(axis=0) + 1e-4)
        variance = np.array(variances)
        return PrototypeGraspClassifier(
            classes=tuple(handmodel.GRASP_NAMES),
            mean=np.array(means),
            inverse_variance=1.0 / variance,
            log_norm=0.5 * np.log(variance).sum(axis=1),
        )

    def log_likelihood(self, landmarks: np.ndarray) -> np.ndarray:
        """(N, C) per-frame class log-likelihoods for landmarks (N, 21, 3)."""
        features = handmodel.shape_features(landmarks)
        diff = features[:, None, :] - self.mean[None]
        return -0.5 * np.einsum("ncf,cf->nc", diff * diff, self.inverse_variance) - self.log_norm[None]

    def predict_track(self, t_ns: np.ndarray, landmarks: np.ndarray, valid: np.ndarray, side: str) -> np.ndarray:
        """Class index per row of a hand track; rows that are not valid repeat the last valid one."""
        return self.read_track(t_ns, landmarks, valid, side).labels

    def read_track(self, t_ns: np.ndarray, landmarks: np.ndarray, valid: np.ndarray, side: str, switch_cost: float = 0.0) -> GraspReading:
        """The majority-filtered labels and the per-frame posteriors of a hand track (equal
        class priors); rows that are not valid repeat the last valid one. The baseline
        keeps its own filter: `switch_cost` is not used."""
        labels = np.zeros(len(landmarks), dtype=np.int64)
        probabilities = np.full((len(landmarks), len(self.classes)), 1.0 / len(self.classes))
        if valid.any():
            labels[valid] = self.predict(landmarks[valid])
            probabilities[valid] = np.exp(normalised(self.log_likelihood(landmarks[valid])))
        last_valid = np.maximum.accumulate(np.where(valid, np.arange(len(valid)), 0))
        return GraspReading(labels[last_valid], probabilities[last_valid])

    def predict(self, landmarks: np.ndarray) -> np.ndarray:
        """(N,) class indices, majority-filtered over time."""
        if len(landmarks) == 0:
            return np.zeros(0, dtype=np.int64)
        raw = np.argmax(self.log_likelihood(landmarks), axis=1)
        return majority_filter(raw, len(self.classes), MAJORITY_WINDOW)


def majority_filter(labels: np.ndarray, classes: int, window: int) -> np.ndarray:
    """Most frequent label in a centred window (ties go to the lower index)."""
    one_hot = np.eye(classes, dtype=np.int32)[labels]
    pad = window // 2
    padded = np.pad(one_hot, ((pad, pad), (0, 0)), mode="edge")
    cumulative = np.cumsum(np.pad(padded, ((1, 0), (0, 0))), axis=0)
    counts = cumulative[window:] - cumulative[:-window]
    return np.argmax(counts, axis=1).astype(np.int64)


@lru_cache(maxsize=1)
def default_classifier() -> PrototypeGraspClassifier:
    return PrototypeGraspClassifier.fit(seed=0)
