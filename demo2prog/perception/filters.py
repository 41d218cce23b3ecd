"""Signal filters over frames (vectorised; no per-frame Python loops)."""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view


def hampel(signal: np.ndarray, window: int, sigmas: float) -> np.ndarray:
    """Replace samples further than `sigmas` scaled MADs from the window median by the median."""
    if len(signal) < window or window < 3:
        return signal.copy()
    half = window // 2
    padded = np.pad(signal, ((half, half), (0, 0)), mode="edge")
    windows = sliding_window_view(padded, window, axis=0)  # (N, D, window)
    median = np.median(windows, axis=-1)
    mad = 1.4826 * np.median(np.abs(windows - median[..., None]), axis=-1)
    outlier = np.abs(signal - median) > sigmas * np.maximum(mad, 1e-9)
    return np.where(outlier, median, signal)


def moving_average(signal: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or len(signal) < window:
        return signal.copy()
    half = window // 2
    padded = np.pad(signal, ((half, window - 1 - half), (0, 0)), mode="edge")
    return sliding_window_view(padded, window, axis=0).mean(axis=-1)


def derivative(position: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
    if len(position) < 2:
        return np.zeros_like(position)
    t = (t_ns - t_ns[0]) / 1e9
    return np.gradient(position, t, axis=0)


def schmitt(on: np.ndarray, off: np.ndarray) -> np.ndarray:
    """Hysteresis along axis 0: true from an `on` sample until the next `off` sample.

    Samples that are neither keep the last decision (false before any decision).
    """
    decision = np.where(on, 1, np.where(off, 0, -1))
    rows = np.arange(len(decision)).reshape((-1,) + (1,) * (decision.ndim - 1))
    last_decided = np.maximum.accumulate(np.where(decision >= 0, rows, -1), axis=0)
    state = np.take_along_axis(decision, np.maximum(last_decided, 0), axis=0)
    return (last_decided >= 0) & (state == 1)


def drop_short_runs(mask: np.ndarray, t_s: np.ndarray, shortest: float) -> np.ndarray:
    """Clear runs of true samples that last less than `shortest` seconds."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    out = mask.copy()
    for start, end in zip(starts, ends):
        if t_s[end] - t_s[start] < shortest:
            out[start : end + 1] = False
    return out
