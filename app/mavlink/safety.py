"""The safety gate: may the app command the vehicle right now?

The app commands only while the link is alive, the vehicle is armed and airborne, and it is in the
follow mode the pilot selected (GUIDED for ArduPilot, OFFBOARD for PX4). Once following has started,
losing any of these ends following (it stays ended until the app explicitly starts again).
"""
from __future__ import annotations

from dataclasses import dataclass

from app.mavlink.dialect import mav
from app.mavlink.modes import FOLLOW_MODE, AutopilotKind
from app.mavlink.telemetry import Telemetry


@dataclass(frozen=True)
class GateStatus:
    """``ok`` is True when commanding is allowed; otherwise ``reason`` says why not."""

    ok: bool
    reason: str

    def __bool__(self) -> bool:
        return self.ok


def follow_mode_for(t: Telemetry, configured: str | None) -> str | None:
    """The follow mode name: the configured one, or GUIDED / OFFBOARD by autopilot."""
    if configured:
        return configured.strip().upper()
    if t.autopilot is None or t.autopilot is AutopilotKind.OTHER:
        return None
    return FOLLOW_MODE[t.autopilot]


def is_airborne(t: Telemetry, min_relative_alt_m: float) -> bool:
    """IN_AIR from EXTENDED_SYS_STATE when the autopilot sends it, else relative altitude above a threshold."""
    if t.landed_state is not None and t.landed_state != mav.MAV_LANDED_STATE_UNDEFINED:
        return t.landed_state == mav.MAV_LANDED_STATE_IN_AIR
    return t.relative_alt_m is not None and t.relative_alt_m > min_relative_alt_m


def evaluate_gate(t: Telemetry, follow_mode: str | None, link_timeout_s: float, min_relative_alt_m: float) -> GateStatus:
    """Check link, arming, airborne and mode on a telemetry snapshot."""
    if t.heartbeat_time_s is None:
        return GateStatus(False, "no HEARTBEAT from the autopilot yet")
    if t.heartbeat_age_s > link_timeout_s:
        return GateStatus(False, f"link lost: no HEARTBEAT for {t.heartbeat_age_s:.1f} s (timeout {link_timeout_s} s)")
    mode = follow_mode_for(t, follow_mode)
    if mode is None:
        return GateStatus(False, "autopilot is neither ArduPilot nor PX4 and no follow_mode is configured")
    if not t.armed:
        return GateStatus(False, "vehicle is disarmed")
    if not is_airborne(t, min_relative_alt_m):
        return GateStatus(False, f"vehicle is not airborne (landed state {t.landed_state_name})")
    if t.mode != mode:
        return GateStatus(False, f"flight mode is {t.mode}, following needs {mode}")
    return GateStatus(True, "armed, airborne and in " + mode)
