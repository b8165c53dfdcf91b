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


class EngageBlend:
    """Direction-correct engagement: a weight (dimensionless, 0..1) that blends the commands from the vehicle's
    own motion at engagement into the controllers' over ``duration_s`` seconds.

    ``command = start + w (controller - start)`` with ``w`` rising linearly from 0 to 1; ``start`` is the
    vehicle's body velocity ``(forward, right, down)`` (m/s) and yaw rate (rad/s) when follow engaged, so the
    first setpoint continues the current motion instead of braking to zero. ``duration_s == 0`` disables it
    (weight always 1).
    """

    def __init__(self, duration_s: float) -> None:
        if not duration_s >= 0.0:
            raise ValueError(f"engagement blend duration must be >= 0 s, got {duration_s}")
        self.duration_s = float(duration_s)
        self._t0_s: float | None = None
        self.start: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @property
    def enabled(self) -> bool:
        return self.duration_s > 0.0

    def engage(self, t_s: float, start: tuple[float, float, float, float]) -> None:
        """Start blending at ``t_s`` (s) from ``start`` = ``(vx, vy, vz, yaw_rate)`` (m/s, m/s, m/s, rad/s)."""
        self._t0_s = float(t_s)
        self.start = tuple(float(v) for v in start)  # type: ignore[assignment]

    def weight(self, t_s: float) -> float:
        """Share of the controllers' command at ``t_s``: 0 at engagement, 1 after ``duration_s``."""
        if not self.enabled or self._t0_s is None or not math.isfinite(t_s):
            return 1.0
        return min(1.0, max(0.0, (t_s - self._t0_s) / self.duration_s))

    def blend(self, t_s: float, values: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        """``values`` = ``(vx, vy, vz, yaw_rate)`` blended from :attr:`start` with :meth:`weight`."""
        w = self.weight(t_s)
        return tuple(s + w * (v - s) for s, v in zip(self.start, values))  # type: ignore[return-value]
