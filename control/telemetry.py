"""Vehicle telemetry snapshot consumed by one control step (filled in by the app from MAVLink)."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class VehicleTelemetry:
    """What the follow logic needs to know about the vehicle at one instant.

    Attributes:
        roll_rad, pitch_rad, yaw_rad: vehicle attitude (ZYX Euler, radians; yaw clockwise from north).
        height_agl_m: height above ground (m, positive up).
        north_m, east_m, down_m: position in NED relative to home (m).
        gimbal_pitch_rad: camera pitch relative to the body (rad, positive up, ``-pi/2`` straight down).
        gimbal_yaw_rad: camera yaw relative to the body (rad, positive right).
        pilot_mode_ok: the autopilot is in the mode that lets us command it (GUIDED / OFFBOARD) and the
            pilot has not taken over.
        link_ok: the link to the autopilot is alive (recent heartbeats).
        camera_ok: frames are arriving from the camera.
    """

    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    height_agl_m: float = 10.0
    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = -10.0
    gimbal_pitch_rad: float = 0.0
    gimbal_yaw_rad: float = 0.0
    pilot_mode_ok: bool = True
    link_ok: bool = True
    camera_ok: bool = True

    def invalid_fields(self) -> list[str]:
        """Names of numeric fields that are not finite numbers (NaN, inf, wrong type)."""
        bad = []
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("bool", bool):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                bad.append(f"{f.name}={value!r}")
        return bad

    @property
    def distance_from_home_m(self) -> float:
        """Horizontal distance from home (m)."""
        return math.hypot(self.north_m, self.east_m)
