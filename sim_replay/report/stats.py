"""Small numeric helpers for the report: statistics that are ``None`` (JSON null) instead of NaN, frame
durations and runs of equal labels."""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np


def finite(values: np.ndarray) -> np.ndarray:
    """The finite entries of ``values`` (1-D float array)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    return v[np.isfinite(v)]


def mean_or_none(values: np.ndarray) -> Optional[float]:
    """Mean of the finite entries, or None when there are none."""
    v = finite(values)
    return float(v.mean()) if v.size else None


def percentile_or_none(values: np.ndarray, q: float) -> Optional[float]:
    """``q``-th percentile (0..100, numpy's linear interpolation) of the finite entries, or None."""
    v = finite(values)
    return float(np.percentile(v, q)) if v.size else None


def rms_or_none(values: np.ndarray) -> Optional[float]:
    """Root mean square of the finite entries, or None when there are none."""
    v = finite(values)
    return float(np.sqrt(np.mean(v * v))) if v.size else None


def frame_durations_s(t_s: np.ndarray) -> np.ndarray:
    """How long each frame's state holds, seconds: until the next frame's capture time; the last frame 0.

    The durations therefore add up to ``t_s[-1] - t_s[0]``.
    """
    t = np.asarray(t_s, dtype=np.float64)
    return np.append(np.diff(t), 0.0) if t.size else t


def runs(labels: Sequence[str]) -> list[tuple[str, int, int]]:
    """Maximal runs of equal consecutive labels as ``(label, start, stop)`` (``stop`` exclusive)."""
    out: list[tuple[str, int, int]] = []
    start = 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            out.append((labels[start], start, i))
            start = i
    return out
