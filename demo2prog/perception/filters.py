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
