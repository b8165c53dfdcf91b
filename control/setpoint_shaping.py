"""Setpoint shaping: jerk- and acceleration-limited tracking of a command, and the line-of-sight filter of the
gimbal loop.

:class:`JerkLimiter` follows a target value (a velocity in m/s or a rate in rad/s) with its rate of change
bounded by ``max_rate`` (the acceleration, units/s) and the change of that rate bounded by ``max_jerk``
(units/s^2), braking in time so that it reaches a steady target without overshoot (up to one step's
rounding); a target that jumps towards the value is overshot and returned to within the limits rather than
landed on with a rate jump. Variable ``dt`` in seconds.

:class:`LineOfSightFilter` smooths an angle (rad) with a critically damped second-order (type-2) filter:
``x' = v + 2 w e``, ``v' = w^2 e`` with ``e = z - x`` and ``w = 1 / tau``; it follows a constant angular rate
with zero steady-state lag, so it removes pixel noise without the lag of a first-order low-pass.
"""
from __future__ import annotations

import math

from control.camera_model import wrap_angle_rad


class JerkLimiter:
    """Acceleration- and jerk-limited follower of a target value (see the module doc)."""

    def __init__(self, max_rate: float, max_jerk: float) -> None:
        if not (max_rate > 0.0 and max_jerk > 0.0 and math.isfinite(max_rate) and math.isfinite(max_jerk)):
            raise ValueError(f"jerk limiter needs finite positive limits, got rate {max_rate}, jerk {max_jerk}")
        self.max_rate = float(max_rate)
        self.max_jerk = float(max_jerk)
        self.value: float | None = None
        self.rate = 0.0

    def reset(self, value: float | None = None, rate: float = 0.0) -> None:
        """Start again from ``value`` with rate ``rate`` (None: the next target is taken as is)."""
        self.value = value
        self.rate = float(rate) if value is not None else 0.0

    def update(self, target: float, dt_s: float) -> float:
        """The shaped value after ``dt_s`` seconds towards ``target``."""
        if self.value is None or not math.isfinite(self.value):
            self.value, self.rate = float(target), 0.0
            return self.value
        if dt_s <= 0.0:
            return self.value
        error = target - self.value
        # The largest rate from which steps of max_jerk * dt can still brake to zero at the target: braking from
        # rate r covers r (r + J dt) / (2 J), so r = (sqrt((J dt)^2 + 8 J |e|) - J dt) / 2.
        jdt = self.max_jerk * dt_s
        brake = (math.sqrt(jdt * jdt + 8.0 * self.max_jerk * abs(error)) - jdt) / 2.0
        wanted = math.copysign(min(self.max_rate, brake, abs(error) / dt_s), error)
        step = self.max_jerk * dt_s
        self.rate = min(self.max_rate, max(-self.max_rate, self.rate + max(-step, min(step, wanted - self.rate))))
        new = self.value + self.rate * dt_s
        if (new - target) * (self.value - target) < 0.0 and abs(self.rate) <= step:
            # crossed the target this step at a rate the jerk limit may zero at once: land on it. A faster crossing
            # (the target moved towards the value) overshoots and brakes back within the jerk limit instead.
            new, self.rate = target, 0.0
        self.value = new
        return new

    def bound(self, limit: float) -> float:
        """Clamp the shaped value to ``[-limit, limit]`` (a limit that shrinks, e.g. while coasting, wins over the
        shaping; the rate is zeroed when it clamps); returns the value."""
        if self.value is not None and abs(self.value) > limit:
            self.value, self.rate = math.copysign(limit, self.value), 0.0
        return 0.0 if self.value is None else self.value


class LineOfSightFilter:
    """Critically damped type-2 filter of an angle (rad), time constant ``tau_s`` (see the module doc)."""

    def __init__(self, tau_s: float) -> None:
        if not (tau_s > 0.0 and math.isfinite(tau_s)):
            raise ValueError(f"line-of-sight filter needs a positive time constant, got {tau_s}")
        self.omega = 1.0 / tau_s
        self.angle: float | None = None
        self.rate = 0.0

    def reset(self) -> None:
        self.angle, self.rate = None, 0.0

    def update(self, measured_rad: float, dt_s: float) -> float:
        """The filtered angle (rad) after a measurement ``measured_rad`` taken ``dt_s`` s after the previous."""
        if self.angle is None or dt_s <= 0.0 or not math.isfinite(self.angle):
            if self.angle is None or not math.isfinite(self.angle):
                self.angle, self.rate = float(measured_rad), 0.0
            return self.angle
        predicted = self.angle + self.rate * dt_s
        error = wrap_angle_rad(measured_rad - predicted)
        gain = min(1.0, 2.0 * self.omega * dt_s)
        self.angle = predicted + gain * error
        self.rate += min(1.0 / dt_s, self.omega * self.omega * dt_s) * error
        return self.angle
