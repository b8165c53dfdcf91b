"""Soft start: a limit scale that ramps from 0 to 1 after follow engages (no step to full command)."""
from __future__ import annotations

import math


class SoftStart:
    """Linear ramp of a scale factor (dimensionless, 0..1) over ``duration_s`` seconds from engagement."""

    def __init__(self, duration_s: float) -> None:
        if not duration_s >= 0.0:
            raise ValueError(f"soft start duration must be >= 0 s, got {duration_s}")
        self.duration_s = float(duration_s)
        self._t0_s: float | None = None

    def engage(self, t_s: float) -> None:
        """Start the ramp at ``t_s`` (s)."""
        self._t0_s = float(t_s)

    @property
    def engaged_at_s(self) -> float | None:
        """When the ramp started (s), ``None`` before :meth:`engage`."""
        return self._t0_s

    def scale(self, t_s: float) -> float:
        """Scale at ``t_s``: 0 at engagement, rising linearly to 1 after ``duration_s`` (0 before engaging)."""
        if self._t0_s is None or not math.isfinite(t_s):
            return 0.0
        if self.duration_s == 0.0:
            return 1.0
        return min(1.0, max(0.0, (t_s - self._t0_s) / self.duration_s))
