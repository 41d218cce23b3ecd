"""Free-form paths: Ramer-Douglas-Peucker simplification and dynamic movement primitives.

A taught path that is neither a straight line nor a joint move is kept either as the
fewest points that stay within a tolerance of it (RDP), or as a discrete dynamic
movement primitive (Ijspeert et al. 2013) that reproduces its shape towards a new goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

STEP_SLACK = 1e-6  # of a step: a length this little over a whole number of steps is that number


def step_count(length: float, step: float) -> int:
    """How many steps of at most `step` cover `length` (at least one). A length that is a
    whole number of steps up to floating-point noise (a 60 mm stand-off in 5 mm steps)
    counts as exactly that many on every machine."""
    return max(1, math.ceil(length / step - STEP_SLACK))


def distance_to_segment(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distance of each point (N, 3) from the segment start-end."""
    direction = end - start
    length = float(direction @ direction)
    if length == 0.0:
        return np.linalg.norm(points - start, axis=1)
    s = np.clip((points - start) @ direction / length, 0.0, 1.0)
    return np.linalg.norm(points - (start + s[:, None] * direction), axis=1)


def simplify(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the points RDP keeps (first and last always)."""
    n = len(points)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    stack = [(0, n - 1)]
    while stack:
        first, last = stack.pop()
        if last - first < 2:
            continue
        inner = points[first + 1 : last]
        distances = distance_to_segment(inner, points[first], points[last])
        worst = int(np.argmax(distances))
        if distances[worst] > tolerance:
            split = first + 1 + worst
            keep[split] = True
            stack += [(first, split), (split, last)]
    return np.flatnonzero(keep)


@dataclass
class MovementPrimitive:
    """A discrete DMP per coordinate, in the goal-robust form of Pastor et al. (2009):

        tau z' = K (g - y) - D z - K (g - y0) x + K f(x),   tau y' = z,   tau x' = -alpha_x x

    with f a weighted sum of Gaussian basis functions of the phase x. The shape is kept
    when the goal moves, also for coordinates that start and end at the same value.
    """

    weights: np.ndarray  # (basis, D)
    centres: np.ndarray  # (basis,) in phase
    widths: np.ndarray  # (basis,)
    start: np.ndarray  # (D,) demonstrated start
    goal: np.ndarray  # (D,) demonstrated goal
    duration: float  # s
    stiffness: float = 156.25
    alpha_x: float = 4.0

    @property
    def damping(self) -> float:
        return 2.0 * np.sqrt(self.stiffness)  # critically damped

    @staticmethod
    def fit(t: np.ndarray, y: np.ndarray, basis: int = 30) -> "MovementPrimitive":
        """Learn the forcing term from one demonstration y (N, D) sampled at t (N,)."""
        stiffness, alpha_x = 156.25, 4.0
        damping = 2.0 * np.sqrt(stiffness)
        duration = float(t[-1] - t[0])
        x = np.exp(-alpha_x * (t - t[0]) / duration)
        centres = np.exp(-alpha_x * np.linspace(0, 1, basis))
        widths = 1.0 / np.maximum(np.diff(centres, append=centres[-1] * 0.5) ** 2, 1e-12)
        dy = np.gradient(y, t, axis=0)
        ddy = np.gradient(dy, t, axis=0)
        start, goal = y[0], y[-1]
        tau = duration
        target = (tau**2 * ddy + damping * tau * dy) / stiffness - (goal - y) + (goal - start) * x[:, None]
        psi = np.exp(-widths * (x[:, None] - centres) ** 2)  # (N, basis)
        features = psi * x[:, None] / (psi.sum(axis=1, keepdims=True) + 1e-12)
        weights, *_ = np.linalg.lstsq(features, target, rcond=None)
        return MovementPrimitive(weights, centres, widths, start, goal, duration, stiffness, alpha_x)

    def rollout(self, start: np.ndarray, goal: np.ndarray, steps: int = 400, settle: float = 0.25) -> np.ndarray:
        """The learned shape from `start` to `goal`: (steps * (1 + settle) + 1, D) points over the
        demonstrated duration and a `settle` share more, in which the system reaches the goal."""
        tau, dt = self.duration, self.duration / steps
        steps = int(round(steps * (1 + settle)))
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        y, z, x = start.copy(), np.zeros_like(start), 1.0
        out = [y.copy()]
        for _ in range(steps):
            psi = np.exp(-self.widths * (x - self.centres) ** 2)
            forcing = (psi @ self.weights) / (psi.sum() + 1e-12) * x
            dz = (self.stiffness * (goal - y) - self.damping * z - self.stiffness * (goal - start) * x + self.stiffness * forcing) / tau
            z = z + dz * dt
            y = y + z / tau * dt
            x = x - self.alpha_x * x / tau * dt
            out.append(y.copy())
        return np.array(out)
