"""The follow logic's output: a pure data object the app turns into MAVLink.

Velocities are in the vehicle body frame FRD (x forward, y right, z down) in m/s, to be sent as
SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_OFFSET_NED; the yaw rate is rad/s, positive clockwise
seen from above (turn right). Gimbal angles are relative to the body (pitch positive up, yaw positive
right, radians) and rates in rad/s.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields, replace


class CommandMode(str, enum.Enum):
    """What the app must do with a :class:`FollowCommand`."""

    #: Do not send setpoints at all (idle, or aborted: the pilot / autopilot is in charge).
    NONE = "none"
    #: Brake and hold position: zero velocities (a bounded search yaw rate may be present).
    HOLD = "hold"
    #: Follow: send the velocities, yaw rate and gimbal commands.
    FOLLOW = "follow"


@dataclass(frozen=True)
class FollowCommand:
    """One setpoint set; every number is finite and within the configured limits.

    Attributes:
        mode: see :class:`CommandMode`.
        vx_body_m_s: forward speed (m/s, body FRD x).
        vy_body_m_s: right speed (m/s, body FRD y).
        vz_body_m_s: down speed (m/s, body FRD z: positive = descend, NED convention).
        yaw_rate_rad_s: vehicle yaw rate (rad/s, positive = turn right).
        gimbal_mode: ``"rate"``, ``"angle"`` or ``"none"`` (do not command the gimbal).
        gimbal_pitch_rate_rad_s, gimbal_yaw_rate_rad_s: gimbal rates (rad/s; pitch up / yaw right positive).
        gimbal_pitch_rad, gimbal_yaw_rad: gimbal angle setpoints relative to the body (rad).
        reason: why this command (sent to the ground station with state changes).
    """

    mode: CommandMode
    vx_body_m_s: float = 0.0
    vy_body_m_s: float = 0.0
    vz_body_m_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    gimbal_mode: str = "none"
    gimbal_pitch_rate_rad_s: float = 0.0
    gimbal_yaw_rate_rad_s: float = 0.0
    gimbal_pitch_rad: float = 0.0
    gimbal_yaw_rad: float = 0.0
    reason: str = ""

    @property
    def valid(self) -> bool:
        """True when the command carries follow velocities."""
        return self.mode is CommandMode.FOLLOW

    @property
    def hold(self) -> bool:
        """True when the app must brake and hold position."""
        return self.mode is CommandMode.HOLD

    @classmethod
    def hold_command(cls, reason: str, gimbal_pitch_rad: float | None = None, gimbal_yaw_rad: float | None = None,
                     yaw_rate_rad_s: float = 0.0) -> "FollowCommand":
        """Brake: zero velocities; the gimbal holds the given angles (not commanded when unknown)."""
        gimbal_known = gimbal_pitch_rad is not None and gimbal_yaw_rad is not None and math.isfinite(
            gimbal_pitch_rad) and math.isfinite(gimbal_yaw_rad)
        return cls(
            CommandMode.HOLD,
            yaw_rate_rad_s=yaw_rate_rad_s if math.isfinite(yaw_rate_rad_s) else 0.0,
            gimbal_mode="angle" if gimbal_known else "none",
            gimbal_pitch_rad=gimbal_pitch_rad if gimbal_known else 0.0,
            gimbal_yaw_rad=gimbal_yaw_rad if gimbal_known else 0.0,
            reason=reason,
        )

    @classmethod
    def no_command(cls, reason: str) -> "FollowCommand":
        """Send nothing (idle / aborted)."""
        return cls(CommandMode.NONE, reason=reason)

    def numbers(self) -> dict[str, float]:
        """All numeric fields by name."""
        return {f.name: getattr(self, f.name) for f in fields(self) if isinstance(getattr(self, f.name), float)}

    def all_finite(self) -> bool:
        """True when no numeric field is NaN or infinite."""
        return all(math.isfinite(v) for v in self.numbers().values())

    def with_reason(self, reason: str) -> "FollowCommand":
        """A copy with another reason."""
        return replace(self, reason=reason)
