"""Bounded yaw search while the target is lost.

Sweeps towards the side where the target was last seen up to ``search_max_angle_deg`` from the
heading at loss, then to the same angle on the other side, then back to the heading at loss, and
stops (yaw rate 0). The yaw rate (rad/s) ramps with the yaw slew limit; the sweep angle is measured
from the vehicle's yaw telemetry, so it stays bounded whatever the autopilot actually does.
"""
from __future__ import annotations

import math

from control.camera_model import wrap_angle_rad
from control.pid import rate_limit


class YawSearch:
    """State of one lost-target sweep (angles rad, rates rad/s)."""

    def __init__(self, max_angle_rad: float, yaw_rate_rad_s: float, max_accel_rad_s2: float) -> None:
        self.max_angle_rad = max_angle_rad
        self.yaw_rate_rad_s = yaw_rate_rad_s
        self.max_accel_rad_s2 = max_accel_rad_s2
        self._origin_rad: float | None = None
        self._direction = 1.0
        self._leg = 0
        self._rate = 0.0

    @property
    def active(self) -> bool:
        """True while a sweep is under way."""
        return self._origin_rad is not None and self._leg < 3

    def begin(self, yaw_rad: float, last_bearing_rad: float) -> None:
        """Start a sweep from heading ``yaw_rad`` towards the side of ``last_bearing_rad`` (right if >= 0)."""
        self._origin_rad = yaw_rad
        self._direction = 1.0 if last_bearing_rad >= 0.0 else -1.0
        self._leg = 0
        self._rate = 0.0

    def cancel(self) -> None:
        """Stop sweeping."""
        self._origin_rad = None
        self._rate = 0.0

    def offset_rad(self, yaw_rad: float) -> float:
        """Current heading relative to the heading at loss (rad)."""
        return 0.0 if self._origin_rad is None else wrap_angle_rad(yaw_rad - self._origin_rad)

    def update(self, yaw_rad: float, dt_s: float) -> float:
        """Yaw rate (rad/s) for this step; 0 once the sweep has finished or when none is active."""
        target = 0.0
        if self.active and math.isfinite(yaw_rad):
            offset = self.offset_rad(yaw_rad)
            # legs: 0 -> +max on the first side, 1 -> +max on the other side, 2 -> back to the origin
            sign = self._direction if self._leg in (0, 2) else -self._direction
            goal = 0.0 if self._leg == 2 else self.max_angle_rad
            if sign * offset >= goal:
                self._leg += 1
            if self._leg < 3:
                sign = self._direction if self._leg in (0, 2) else -self._direction
                target = sign * self.yaw_rate_rad_s
        self._rate = rate_limit(self._rate, target, self.max_accel_rad_s2, dt_s)
        # never sweep past the bound even while decelerating
        if self._origin_rad is not None and abs(self.offset_rad(yaw_rad)) >= self.max_angle_rad:
            if self._rate * self.offset_rad(yaw_rad) > 0.0:
                self._rate = 0.0
        return self._rate
