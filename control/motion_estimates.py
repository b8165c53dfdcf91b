"""Ground-motion estimates for the feed-forward terms and the soft engagement.

:class:`VehicleMotion` estimates the vehicle's own horizontal velocity (NED, m/s) and yaw rate (rad/s) from
consecutive telemetry positions and headings (the telemetry snapshot carries no velocity). A position that has
not changed since the previous step (telemetry slower than the camera) is not a zero velocity: the difference is
taken over the time since the position last changed (at most :data:`MAX_SAMPLE_GAP_S`).

:class:`TargetMotion` estimates the target's ground velocity (NED, m/s) from the target's horizontal offset
(from the filtered box and the camera geometry: the motion point of :class:`control.controllers.TargetGeometry`,
yaw-aligned body axes) and the vehicle's position: ``p_target = p_vehicle + R(yaw) (forward, right)``, differentiated and
low-passed with time constant ``tau_s``; its acceleration, the derivative of that low-passed velocity low-passed
again with ``accel_tau_s`` (zero until the velocity estimate has settled, :data:`ACCEL_WARM_UP_TAUS` x ``tau_s``
after a reset, so the velocity estimate's own rise from zero is not read as an acceleration); and the
line-of-sight rate ``d/dt atan2(offset_e, offset_n)`` (rad/s)
that the target's motion relative to the vehicle causes (what the yaw loop must turn at to keep the bearing).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from control.camera_model import wrap_angle_rad
from control.telemetry import VehicleTelemetry

#: Longest time (s) over which a position or heading difference is still a velocity.
MAX_SAMPLE_GAP_S = 0.5
#: :class:`TargetMotion`: the acceleration estimate starts this many velocity time constants after a reset.
ACCEL_WARM_UP_TAUS = 3.0
#: Time constant (s) of the low-pass on the vehicle's own velocity (telemetry positions are clean: short).
VEHICLE_VELOCITY_TAU_S = 0.15


def _blend(old: float, new: float, dt_s: float, tau_s: float) -> float:
    """First-order low-pass step (time constant ``tau_s``)."""
    return old + (new - old) * dt_s / (tau_s + dt_s)


class VehicleMotion:
    """Vehicle velocity north/east and climb rate (m/s, up positive) and yaw rate (rad/s) from telemetry
    differences, low-passed."""

    def __init__(self, tau_s: float = VEHICLE_VELOCITY_TAU_S) -> None:
        self.tau_s = float(tau_s)
        self.reset()

    def reset(self) -> None:
        self._sample: tuple[float, float, float, float, float] | None = None  # t, north, east, down, yaw
        self.velocity_ne_m_s = (0.0, 0.0)
        self.climb_rate_m_s = 0.0
        self.yaw_rate_rad_s = 0.0

    def update(self, t_s: float, telemetry: VehicleTelemetry) -> None:
        """Take the telemetry of step ``t_s`` (s)."""
        n, e, d, yaw = telemetry.north_m, telemetry.east_m, telemetry.down_m, telemetry.yaw_rad
        if self._sample is None:
            self._sample = (t_s, n, e, d, yaw)
            return
        t0, n0, e0, d0, yaw0 = self._sample
        dt = t_s - t0
        if dt <= 0.0:
            return
        moved = (n, e, d, yaw) != (n0, e0, d0, yaw0)
        if not moved and dt < MAX_SAMPLE_GAP_S:
            return  # the telemetry has not updated yet: keep the estimate
        if dt > MAX_SAMPLE_GAP_S:
            self.velocity_ne_m_s, self.climb_rate_m_s, self.yaw_rate_rad_s = (0.0, 0.0), 0.0, 0.0
            raw_n = raw_e = raw_up = raw_yaw = 0.0
            if moved:  # too long ago to differentiate: restart from this sample
                self._sample = (t_s, n, e, d, yaw)
                return
        else:
            raw_n, raw_e, raw_up = (n - n0) / dt, (e - e0) / dt, (d0 - d) / dt
            raw_yaw = wrap_angle_rad(yaw - yaw0) / dt
        vn, ve = self.velocity_ne_m_s
        self.velocity_ne_m_s = (_blend(vn, raw_n, dt, self.tau_s), _blend(ve, raw_e, dt, self.tau_s))
        self.climb_rate_m_s = _blend(self.climb_rate_m_s, raw_up, dt, self.tau_s)
        self.yaw_rate_rad_s = _blend(self.yaw_rate_rad_s, raw_yaw, dt, self.tau_s)
        self._sample = (t_s, n, e, d, yaw)

    def body_velocity_m_s(self, yaw_rad: float) -> tuple[float, float]:
        """The estimated velocity in the yaw-aligned body frame ``(forward, right)``, m/s."""
        vn, ve = self.velocity_ne_m_s
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        return vn * c + ve * s, -vn * s + ve * c


@dataclass(frozen=True)
class TargetMotionEstimate:
    """Target ground velocity ``(north, east)`` m/s, the same in yaw-aligned body axes ``(forward, right)`` m/s,
    the line-of-sight rate from the relative motion, rad/s (positive = the target moves to the right), the
    target's ground acceleration in yaw-aligned body axes ``(forward, right)`` m/s^2 (zero while warming up), and
    the rate of the horizontal distance to the target from the relative motion, m/s (positive = moving apart)."""

    velocity_ne_m_s: tuple[float, float]
    velocity_body_m_s: tuple[float, float]
    line_of_sight_rate_rad_s: float
    acceleration_body_m_s2: tuple[float, float] = (0.0, 0.0)
    range_rate_m_s: float = 0.0


class TargetMotion:
    """Target ground velocity, acceleration and line-of-sight rate from successive target offsets (see the module
    doc). ``tau_s``: velocity low-pass time constant (s); ``accel_tau_s``: acceleration low-pass time constant (s)."""

    def __init__(self, tau_s: float, accel_tau_s: float = 0.3) -> None:
        self.tau_s = float(tau_s)
        self.accel_tau_s = float(accel_tau_s)
        self.reset()

    def reset(self) -> None:
        self._last: tuple[float, float, float, float, float] | None = None  # t, target n/e, offset n/e
        self._velocity_ne = (0.0, 0.0)
        self._relative_ne = (0.0, 0.0)
        self._accel_ne = (0.0, 0.0)
        self._age_s = 0.0  # time since the first sample after a reset

    def update(self, t_s: float, forward_m: float | None, right_m: float | None,
               telemetry: VehicleTelemetry) -> TargetMotionEstimate | None:
        """Take the target offset ``(forward_m, right_m)`` (yaw-aligned body axes, m) at ``t_s``; ``None``
        offsets (no distance) reset the estimate and give ``None``."""
        if forward_m is None or right_m is None or not (math.isfinite(forward_m) and math.isfinite(right_m)):
            self.reset()
            return None
        c, s = math.cos(telemetry.yaw_rad), math.sin(telemetry.yaw_rad)
        off_n, off_e = forward_m * c - right_m * s, forward_m * s + right_m * c
        tn, te = telemetry.north_m + off_n, telemetry.east_m + off_e
        if self._last is not None:
            t0, tn0, te0, on0, oe0 = self._last
            dt = t_s - t0
            if dt > MAX_SAMPLE_GAP_S:
                self.reset()
            elif dt > 0.0:
                vn, ve = self._velocity_ne
                self._velocity_ne = (_blend(vn, (tn - tn0) / dt, dt, self.tau_s),
                                     _blend(ve, (te - te0) / dt, dt, self.tau_s))
                rn, re = self._relative_ne
                self._relative_ne = (_blend(rn, (off_n - on0) / dt, dt, self.tau_s),
                                     _blend(re, (off_e - oe0) / dt, dt, self.tau_s))
                self._age_s += dt
                if self._age_s >= ACCEL_WARM_UP_TAUS * self.tau_s:
                    an, ae = self._accel_ne
                    self._accel_ne = (_blend(an, (self._velocity_ne[0] - vn) / dt, dt, self.accel_tau_s),
                                      _blend(ae, (self._velocity_ne[1] - ve) / dt, dt, self.accel_tau_s))
        self._last = (t_s, tn, te, off_n, off_e)
        vn, ve = self._velocity_ne
        rn, re = self._relative_ne
        an, ae = self._accel_ne
        d = math.hypot(off_n, off_e)
        los_rate = range_rate = 0.0
        if d > 1e-3:
            los_rate = ((off_n / d) * re - (off_e / d) * rn) / d
            range_rate = (off_n * rn + off_e * re) / d
        los_rate, range_rate = (v if math.isfinite(v) else 0.0 for v in (los_rate, range_rate))
        return TargetMotionEstimate((vn, ve), (vn * c + ve * s, -vn * s + ve * c), los_rate,
                                    (an * c + ae * s, -an * s + ae * c), range_rate)


def elevation_rate_rad_s(height_m: float, distance_m: float, climb_rate_m_s: float, range_rate_m_s: float) -> float:
    """The rate (rad/s, positive = rising towards the horizon) of the target's line-of-sight angle above the
    horizon, ``-atan2(height_m, distance_m)``, for a camera ``height_m`` (m) above the target at horizontal
    ``distance_m`` (m), climbing at ``climb_rate_m_s`` (m/s, up positive) while the distance changes at
    ``range_rate_m_s`` (m/s, positive = moving apart): ``(h r' - d h') / (h^2 + d^2)``. 0 at zero range."""
    denominator = height_m * height_m + distance_m * distance_m
    if denominator < 1e-6:
        return 0.0
    return (height_m * range_rate_m_s - distance_m * climb_rate_m_s) / denominator


def tangential_accel_m_s2(velocity_m_s: tuple[float, float], acceleration_m_s2: tuple[float, float]) -> float:
    """The part of ``acceleration_m_s2`` (m/s^2) along ``velocity_m_s`` (m/s, the same axes): positive speeding
    up, negative braking; 0 for a target at rest (no direction yet)."""
    vx, vy = velocity_m_s
    speed = math.hypot(vx, vy)
    if speed < 1e-6:
        return 0.0
    return (acceleration_m_s2[0] * vx + acceleration_m_s2[1] * vy) / speed


def normal_accel_m_s2(velocity_m_s: tuple[float, float], acceleration_m_s2: tuple[float, float]) -> float:
    """The size of the part of ``acceleration_m_s2`` (m/s^2) across ``velocity_m_s`` (m/s, the same axes): the
    target turning (``v^2 / r`` on a curve of radius ``r``); 0 for a target at rest (no direction yet)."""
    vx, vy = velocity_m_s
    speed = math.hypot(vx, vy)
    if speed < 1e-6:
        return 0.0
    return abs(acceleration_m_s2[1] * vx - acceleration_m_s2[0] * vy) / speed


def speed_lead_m_s(velocity_m_s: tuple[float, float], acceleration_m_s2: tuple[float, float],
                   lead_s: float) -> tuple[float, float]:
    """The velocity (m/s, the same axes as the inputs) a target-velocity feed-forward leads by: ``lead_s`` (s) x the
    target's *tangential* acceleration (m/s^2, its part along the velocity: speeding up or braking), no larger than
    the target's speed. The normal part (the target turning) is not led: the velocity's direction changes, not its
    size, and the yaw loop follows the turn; leading it would brake the vehicle at every corner. A target at rest
    (no direction yet) is not led either."""
    vx, vy = velocity_m_s
    speed = math.hypot(vx, vy)
    if lead_s <= 0.0 or speed < 1e-6:
        return 0.0, 0.0
    ux, uy = vx / speed, vy / speed
    along = lead_s * tangential_accel_m_s2(velocity_m_s, acceleration_m_s2)
    along = max(-speed, min(speed, along))  # a braking target is not led into reversing
    return along * ux, along * uy


#: :class:`SpeedRatio`: the smoothed command must exceed this (m/s) for a sample, and the smoothed command and
#: flown speed must each have changed by at most :data:`STEADY_ACCEL_M_S2` (m/s^2) over the last
#: :data:`RATIO_WINDOW_S` (s).
RATIO_MIN_SPEED_M_S = 2.0
STEADY_ACCEL_M_S2 = 0.6
RATIO_WINDOW_S = 1.0
#: :class:`SpeedRatio`: time constant (s) of the low-pass on the command and on the flown speed (frame-to-frame
#: noise), of the low-pass on the ratio samples, and the range the estimate is kept in.
RATIO_SMOOTH_S = 0.5
RATIO_TAU_S = 2.0
RATIO_RANGE = (0.6, 1.2)


class SpeedRatio:
    """The autopilot's steady speed gain: flown forward speed / commanded forward speed (1.0 for an autopilot
    that flies its command; PX4 SIH flies about 0.88 of it against drag, measured by `sglafollow calibrate-mock`).

    The command and the flown speed (m/s) are each low-passed with :data:`RATIO_SMOOTH_S` (the same lag on both,
    so their ratio is the gain, not the loop's noise); a sample is their ratio while both smoothed speeds have
    been steady over the last :data:`RATIO_WINDOW_S` (changed by at most :data:`STEADY_ACCEL_M_S2` per second)
    above :data:`RATIO_MIN_SPEED_M_S`. Samples are low-passed with :data:`RATIO_TAU_S` and kept within
    :data:`RATIO_RANGE`. (Testing steadiness frame by frame on the raw speeds, as before, almost never passed
    behind a moving target: the command moves by more than 0.02 m/s between frames, and PX4's estimate stayed
    near 1.0 while it flew 0.88 of its command.) The approach limit uses the estimate to turn a wanted flown
    speed into a command.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.ratio = 1.0
        # (t, smoothed command, smoothed flown) over the last RATIO_WINDOW_S; the newest entry is the smoothing's state
        self._history: deque[tuple[float, float, float]] = deque()

    def update(self, t_s: float, commanded_m_s: float, flown_m_s: float) -> float:
        """Take the forward command sent at the previous step and the forward speed flown now (m/s); returns
        the ratio estimate."""
        if not (math.isfinite(commanded_m_s) and math.isfinite(flown_m_s) and math.isfinite(t_s)):
            return self.ratio
        history = self._history
        dt = t_s - history[-1][0] if history else 0.0
        if not history or not 0.0 < dt <= MAX_SAMPLE_GAP_S:
            # first sample or a gap: restart the smoothing (not the estimate)
            history.clear()
            history.append((t_s, commanded_m_s, flown_m_s))
            return self.ratio
        _, last_command, last_flown = history[-1]
        command = _blend(last_command, commanded_m_s, dt, RATIO_SMOOTH_S)
        flown = _blend(last_flown, flown_m_s, dt, RATIO_SMOOTH_S)
        history.append((t_s, command, flown))
        while len(history) > 1 and t_s - history[1][0] >= RATIO_WINDOW_S:
            history.popleft()
        t0, c0, f0 = history[0]
        span = t_s - t0
        # (after a restart the window counts once it is 80 % full)
        steady = (span >= RATIO_WINDOW_S * 0.8 and abs(command - c0) <= STEADY_ACCEL_M_S2 * span
                  and abs(flown - f0) <= STEADY_ACCEL_M_S2 * span)
        if steady and command > RATIO_MIN_SPEED_M_S and flown > 0.0:
            lo, hi = RATIO_RANGE
            self.ratio = _blend(self.ratio, min(max(flown / command, lo), hi), dt, RATIO_TAU_S)
        return self.ratio
