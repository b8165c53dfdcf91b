"""Body-frame velocity + yaw-rate setpoints: clamping and the SET_POSITION_TARGET_LOCAL_NED encoding.

Body frame here is the heading-aligned FRD frame the autopilots use for velocity: x forward, y right,
z down (positive ``vz_m_s`` descends). ArduPilot Copter takes MAV_FRAME_BODY_OFFSET_NED (9); PX4 takes
MAV_FRAME_BODY_NED (8) (PX4 accepts only LOCAL_NED and BODY_NED for velocity in offboard). Both rotate
the velocity by the current heading. ``type_mask`` 1479 = use vx, vy, vz and yaw_rate, ignore the rest.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from app.mavlink.dialect import mav
from app.mavlink.config import SetpointLimits
from app.mavlink.modes import AutopilotKind

#: ignore position (1|2|4), acceleration (64|128|256) and yaw (1024): velocity + yaw rate.
TYPE_MASK_VELOCITY_YAW_RATE = 1479


@dataclass(frozen=True)
class VelocitySetpoint:
    """A body-frame (FRD) velocity in m/s and a yaw rate in rad/s (clockwise positive)."""

    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    yaw_rate_rad_s: float


def clamp_setpoint(sp: VelocitySetpoint, limits: SetpointLimits) -> VelocitySetpoint:
    """Clamp a setpoint to the configured limits (horizontal speed as a vector norm; up/down separately).

    Raises ``ValueError`` naming the field when a value is NaN or infinite.
    """
    for name in ("vx_m_s", "vy_m_s", "vz_m_s", "yaw_rate_rad_s"):
        value = getattr(sp, name)
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"velocity setpoint {name} = {value!r} is not a finite number")
    vx, vy = float(sp.vx_m_s), float(sp.vy_m_s)
    h = math.hypot(vx, vy)
    if h > limits.max_horizontal_speed_m_s:
        scale = limits.max_horizontal_speed_m_s / h
        vx, vy = vx * scale, vy * scale
    vz = min(max(float(sp.vz_m_s), -limits.max_up_speed_m_s), limits.max_down_speed_m_s)
    rate = min(max(float(sp.yaw_rate_rad_s), -limits.max_yaw_rate_rad_s), limits.max_yaw_rate_rad_s)
    return VelocitySetpoint(vx, vy, vz, rate)


def body_velocity_frame(kind: AutopilotKind | None) -> int:
    """MAV_FRAME used for a body-frame velocity on this autopilot."""
    return mav.MAV_FRAME_BODY_NED if kind is AutopilotKind.PX4 else mav.MAV_FRAME_BODY_OFFSET_NED


def encode_velocity_setpoint(encoder: Any, kind: AutopilotKind | None, time_boot_ms: int, target_system: int,
                             target_component: int, sp: VelocitySetpoint) -> Any:
    """The SET_POSITION_TARGET_LOCAL_NED message for a (clamped) body-frame velocity setpoint."""
    return encoder.set_position_target_local_ned_encode(
        time_boot_ms & 0xFFFFFFFF, target_system, target_component, body_velocity_frame(kind),
        TYPE_MASK_VELOCITY_YAW_RATE, 0.0, 0.0, 0.0, sp.vx_m_s, sp.vy_m_s, sp.vz_m_s, 0.0, 0.0, 0.0, 0.0,
        sp.yaw_rate_rad_s)
