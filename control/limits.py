"""Safety envelope applied to every command: speed, yaw-rate and gimbal clamps, height band, geofence.

Speeds are body FRD (m/s, vertical down positive); the geofence works in NED relative to home using
the vehicle yaw (rad) to rotate body velocities. Near a boundary (within ``boundary_margin_m``) the
speed *towards* it shrinks linearly to zero, so the vehicle glides to a stop instead of hitting it.
"""
from __future__ import annotations

import math
from dataclasses import replace

from control.command import FollowCommand
from control.config import LimitsConfig
from control.pid import clamp
from control.telemetry import VehicleTelemetry


class SafetyLimits:
    """Clamp a :class:`FollowCommand` to the configured limits (returns a new command and notes)."""

    def __init__(self, config: LimitsConfig) -> None:
        self.config = config
        self.gimbal_pitch_range_rad = (math.radians(config.gimbal_pitch_min_deg), math.radians(config.gimbal_pitch_max_deg))
        self.gimbal_yaw_range_rad = (math.radians(config.gimbal_yaw_min_deg), math.radians(config.gimbal_yaw_max_deg))

    def geofence_breach(self, telemetry: VehicleTelemetry) -> str | None:
        """A reason string when the vehicle is outside the geofence, else ``None``."""
        r = telemetry.distance_from_home_m
        if r > self.config.max_distance_from_home_m:
            return f"outside geofence: {r:.1f} m from home > limits.max_distance_from_home_m {self.config.max_distance_from_home_m:g} m"
        return None

    def _toward_boundary_allowance(self, distance_to_boundary_m: float, max_speed: float) -> float:
        margin = self.config.boundary_margin_m
        if distance_to_boundary_m <= 0.0:
            return 0.0
        if margin == 0.0:
            return max_speed
        return max_speed * clamp(distance_to_boundary_m / margin, 0.0, 1.0)

    def apply(self, command: FollowCommand, telemetry: VehicleTelemetry, scale: float = 1.0) -> tuple[FollowCommand, list[str]]:
        """``command`` within the limits (times ``scale`` in 0..1) for the vehicle state ``telemetry``.

        Non-finite numbers become a hold command. Returns the command and notes of what was limited.
        """
        lim = self.config
        if not command.all_finite():
            return FollowCommand.hold_command("non-finite command replaced by hold"), ["non-finite command"]
        scale = clamp(scale, 0.0, 1.0) if math.isfinite(scale) else 0.0
        notes: list[str] = []
        vx, vy, vz = command.vx_body_m_s, command.vy_body_m_s, command.vz_body_m_s

        max_h = lim.max_horizontal_speed_m_s * scale
        speed = math.hypot(vx, vy)
        if speed > max_h:
            k = max_h / speed
            vx, vy = vx * k, vy * k
            notes.append("horizontal speed limited")

        vx, vy = self._geofence(vx, vy, telemetry, notes)

        max_v = lim.max_vertical_speed_m_s * scale
        h = telemetry.height_agl_m
        max_descent = self._toward_boundary_allowance(h - lim.min_height_m, max_v)
        max_climb = self._toward_boundary_allowance(lim.max_height_m - h, max_v)
        limited_vz = clamp(vz, -max_climb, max_descent)
        if limited_vz != vz:
            notes.append("vertical speed limited (height band)")
        vz = limited_vz

        max_yaw = lim.max_yaw_rate_rad_s * scale
        yaw_rate = clamp(command.yaw_rate_rad_s, -max_yaw, max_yaw)
        max_g = lim.gimbal_max_rate_rad_s * scale
        limited = replace(
            command,
            vx_body_m_s=vx, vy_body_m_s=vy, vz_body_m_s=vz, yaw_rate_rad_s=yaw_rate,
            gimbal_pitch_rate_rad_s=clamp(command.gimbal_pitch_rate_rad_s, -max_g, max_g),
            gimbal_yaw_rate_rad_s=clamp(command.gimbal_yaw_rate_rad_s, -max_g, max_g),
            gimbal_pitch_rad=clamp(command.gimbal_pitch_rad, *self.gimbal_pitch_range_rad),
            gimbal_yaw_rad=clamp(command.gimbal_yaw_rad, *self.gimbal_yaw_range_rad),
        )
        return limited, notes

    def _geofence(self, vx: float, vy: float, telemetry: VehicleTelemetry, notes: list[str]) -> tuple[float, float]:
        """Remove the part of the body velocity that points away from home beyond the allowance."""
        n, e = telemetry.north_m, telemetry.east_m
        r = math.hypot(n, e)
        if r < 1e-6:
            return vx, vy
        c, s = math.cos(telemetry.yaw_rad), math.sin(telemetry.yaw_rad)
        vn, ve = vx * c - vy * s, vx * s + vy * c
        un, ue = n / r, e / r
        outward = vn * un + ve * ue
        allowed = self._toward_boundary_allowance(self.config.max_distance_from_home_m - r, self.config.max_horizontal_speed_m_s)
        if outward <= allowed:
            return vx, vy
        excess = outward - allowed
        vn, ve = vn - excess * un, ve - excess * ue
        notes.append("geofence: outward speed limited")
        return vn * c + ve * s, -vn * s + ve * c
