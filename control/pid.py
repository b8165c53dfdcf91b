"""PID block for the follow loops.

Features (all in the loop's own units; the caller documents them):

- error ``e = setpoint - measurement`` with a continuous deadband (``|e| <= deadband`` counts as 0,
  larger errors are reduced by the deadband, so there is no step at its edge);
- derivative on the measurement (no kick when the setpoint changes) through a first-order low-pass
  with time constant ``derivative_filter_tau_s``;
- anti-windup by conditional integration: the integrator stops growing while the output is held by
  the limit or the slew limit in the direction of the error, and ``ki * integral`` never exceeds the
  output limit;
- output clamped to ``+-output_limit`` (which the caller may lower per step, e.g. for a soft start)
  and slew-rate limited to ``max_output_rate`` per second; the limit wins over the slew limit;
- variable ``dt`` in seconds; ``dt == 0`` returns the previous output; a non-finite input, ``dt`` or
  intermediate result (overflow) resets the block and returns 0 (hold).
"""
from __future__ import annotations

import math

from control.config import PidGains


def apply_deadband(error: float, deadband: float) -> float:
    """``error`` shrunk towards 0 by ``deadband`` (continuous; 0 inside the band)."""
    if error > deadband:
        return error - deadband
    if error < -deadband:
        return error + deadband
    return 0.0


def clamp(x: float, lo: float, hi: float) -> float:
    """``x`` limited to ``[lo, hi]``."""
    return lo if x < lo else hi if x > hi else x


class PidController:
    """One PID loop with anti-windup, filtered derivative on measurement, deadband, clamp and slew limit."""

    def __init__(
        self,
        gains: PidGains,
        output_limit: float,
        *,
        deadband: float = 0.0,
        max_output_rate: float = math.inf,
    ) -> None:
        if not output_limit >= 0.0 or not deadband >= 0.0 or not max_output_rate > 0.0:
            raise ValueError(
                f"PID needs output_limit >= 0, deadband >= 0, max_output_rate > 0; got "
                f"{output_limit}, {deadband}, {max_output_rate}"
            )
        self.gains = gains
        self.output_limit = float(output_limit)
        self.deadband = float(deadband)
        self.max_output_rate = float(max_output_rate)
        self.reset()

    def reset(self) -> None:
        """Zero the integrator, derivative memory and previous output (call when follow engages)."""
        self.integral = 0.0
        self.output = 0.0
        self._last_measurement: float | None = None
        self._derivative = 0.0

    def update(self, setpoint: float, measurement: float, dt_s: float, output_limit: float | None = None,
               output_range: tuple[float, float] | None = None) -> float:
        """One step of ``dt_s`` seconds; returns the new output within ``+-min(output_limit, self.output_limit)``
        and, when given, within ``output_range`` ``(low, high)`` (a one-sided bound of this step, e.g. a braking
        curve; the integrator does not grow while it holds the output)."""
        if not (math.isfinite(setpoint) and math.isfinite(measurement) and math.isfinite(dt_s)) or dt_s < 0.0:
            self.reset()
            return 0.0
        limit = self.output_limit if output_limit is None else clamp(output_limit, 0.0, self.output_limit)
        if dt_s == 0.0:
            return clamp(self.output, -limit, limit)
        g = self.gains
        error = apply_deadband(setpoint - measurement, self.deadband)
        if self._last_measurement is not None:
            raw = -(measurement - self._last_measurement) / dt_s
            self._derivative += dt_s / (g.derivative_filter_tau_s + dt_s) * (raw - self._derivative)
        self._last_measurement = measurement

        integral = self.integral + error * dt_s
        integral = clamp(integral, -limit / g.ki, limit / g.ki) if g.ki > 0.0 else 0.0
        unsaturated = g.kp * error + g.ki * integral + g.kd * self._derivative
        if not math.isfinite(unsaturated):  # overflow from absurd inputs: hold
            self.reset()
            return 0.0
        step = self.max_output_rate * dt_s
        out = clamp(clamp(unsaturated, -limit, limit), self.output - step, self.output + step)
        out = clamp(out, -limit, limit)
        if output_range is not None:
            out = clamp(out, min(output_range[0], output_range[1]), output_range[1])
        held = unsaturated - out
        if not (held != 0.0 and error != 0.0 and (held > 0.0) == (error > 0.0)):
            self.integral = integral
        self.output = out
        return out


def rate_limit(previous: float, target: float, max_rate: float, dt_s: float) -> float:
    """``target`` approached from ``previous`` by at most ``max_rate * dt_s`` (same units per second)."""
    step = max_rate * max(dt_s, 0.0)
    return clamp(target, previous - step, previous + step)
