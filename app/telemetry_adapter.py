"""MAVLink telemetry (:class:`app.mavlink.telemetry.Telemetry`) -> the control step's
:class:`control.telemetry.VehicleTelemetry`.

Units pass through unchanged: radians, metres, NED relative to home. Missing values become NaN so that the
follow logic holds (it never guesses attitude or position).
"""
from __future__ import annotations

from typing import Optional

from app.mavlink.telemetry import Telemetry
from control.telemetry import VehicleTelemetry

_NAN = float("nan")


def _num(v: Optional[float]) -> float:
    return _NAN if v is None else float(v)


def vehicle_telemetry(t: Telemetry, follow_mode: Optional[str], link_timeout_s: float, camera_ok: bool,
                      fixed_gimbal_pitch_rad: float, fixed_gimbal_yaw_rad: float = 0.0,
                      fixed_camera: bool = False) -> VehicleTelemetry:
    """Build the control snapshot.

    ``pilot_mode_ok`` is true when armed and in ``follow_mode`` (GUIDED / OFFBOARD); ``link_ok`` while
    heartbeats arrive within ``link_timeout_s``. Without gimbal telemetry the camera is taken as fixed at
    ``fixed_gimbal_pitch_rad`` / ``fixed_gimbal_yaw_rad`` (body-relative, radians); with ``fixed_camera`` (the
    camera is not on the vehicle's gimbal) those angles are used whatever gimbal the vehicle reports.
    """
    pos = t.position_ned_m
    north, east, down = (pos if pos is not None else (_NAN, _NAN, _NAN))
    height = t.height_above_home_m
    return VehicleTelemetry(
        roll_rad=_num(t.roll_rad), pitch_rad=_num(t.pitch_rad), yaw_rad=_num(t.yaw_rad),
        height_agl_m=_num(height), north_m=_num(north), east_m=_num(east), down_m=_num(down),
        gimbal_pitch_rad=fixed_gimbal_pitch_rad if fixed_camera or t.gimbal_pitch_rad is None else float(t.gimbal_pitch_rad),
        gimbal_yaw_rad=fixed_gimbal_yaw_rad if fixed_camera or t.gimbal_yaw_rad is None else float(t.gimbal_yaw_rad),
        pilot_mode_ok=bool(t.armed and follow_mode is not None and t.mode == follow_mode),
        link_ok=t.heartbeat_age_s <= link_timeout_s,
        camera_ok=camera_ok,
    )
