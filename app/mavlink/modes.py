"""Flight-mode tables and HEARTBEAT decoding for ArduPilot Copter and PX4.

ArduPilot puts the Copter mode number straight into ``HEARTBEAT.custom_mode``. PX4 packs a main mode
and a sub mode into it: ``custom_mode = (main_mode << 16) | (sub_mode << 24)`` (the ``px4_custom_mode``
union: byte 0 reserved, byte 1 reserved, byte 2 main mode, byte 3 sub mode). Mode names here are the
ones shown by ground stations (ArduPilot's upper-case names; PX4's commander names with AUTO_LOITER
reported as ``HOLD``).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from app.mavlink.dialect import mav


class AutopilotKind(str, Enum):
    """Which flight stack a vehicle runs, decided from ``HEARTBEAT.autopilot``."""

    ARDUPILOT = "ardupilot"
    PX4 = "px4"
    OTHER = "other"


def autopilot_kind(heartbeat_autopilot: int) -> AutopilotKind:
    """Map ``HEARTBEAT.autopilot`` (MAV_AUTOPILOT) to :class:`AutopilotKind`."""
    if heartbeat_autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return AutopilotKind.ARDUPILOT
    if heartbeat_autopilot == mav.MAV_AUTOPILOT_PX4:
        return AutopilotKind.PX4
    return AutopilotKind.OTHER


#: ArduPilot Copter mode numbers (``HEARTBEAT.custom_mode``), from ArduCopter's ``Mode::Number``.
ARDUCOPTER_MODES: dict[int, str] = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD",
    17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD",
    23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL",
}

# PX4 main modes (px4_custom_mode.h) and AUTO sub modes.
PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_AUTO_READY = 1
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6
PX4_AUTO_FOLLOW_TARGET = 8
PX4_AUTO_PRECLAND = 9

#: PX4 (main_mode, sub_mode) -> name. Non-AUTO main modes use sub mode 0.
PX4_MODES: dict[tuple[int, int], str] = {
    (PX4_MAIN_MANUAL, 0): "MANUAL",
    (PX4_MAIN_ALTCTL, 0): "ALTCTL",
    (PX4_MAIN_POSCTL, 0): "POSCTL",
    (PX4_MAIN_ACRO, 0): "ACRO",
    (PX4_MAIN_OFFBOARD, 0): "OFFBOARD",
    (PX4_MAIN_STABILIZED, 0): "STABILIZED",
    (PX4_MAIN_AUTO, PX4_AUTO_READY): "READY",
    (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF): "TAKEOFF",
    (PX4_MAIN_AUTO, PX4_AUTO_LOITER): "HOLD",
    (PX4_MAIN_AUTO, PX4_AUTO_MISSION): "MISSION",
    (PX4_MAIN_AUTO, PX4_AUTO_RTL): "RTL",
    (PX4_MAIN_AUTO, PX4_AUTO_LAND): "LAND",
    (PX4_MAIN_AUTO, PX4_AUTO_FOLLOW_TARGET): "FOLLOW_TARGET",
    (PX4_MAIN_AUTO, PX4_AUTO_PRECLAND): "PRECLAND",
}


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """Pack a PX4 main/sub mode into ``HEARTBEAT.custom_mode``."""
    return ((main_mode & 0xFF) << 16) | ((sub_mode & 0xFF) << 24)


def px4_split_custom_mode(custom_mode: int) -> tuple[int, int]:
    """Unpack PX4 ``custom_mode`` into (main_mode, sub_mode)."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(kind: AutopilotKind, custom_mode: int) -> str:
    """Human-readable mode name for a HEARTBEAT ``custom_mode``; ``UNKNOWN(<n>)`` when not in the table."""
    if kind is AutopilotKind.ARDUPILOT:
        return ARDUCOPTER_MODES.get(custom_mode, f"UNKNOWN({custom_mode})")
    if kind is AutopilotKind.PX4:
        main, sub = px4_split_custom_mode(custom_mode)
        name = PX4_MODES.get((main, sub if main == PX4_MAIN_AUTO else 0))
        return name if name is not None else f"UNKNOWN({main}.{sub})"
    return f"UNKNOWN({custom_mode})"


def custom_mode_for(kind: AutopilotKind, name: str) -> int:
    """Inverse of :func:`mode_name`: the ``custom_mode`` for a mode name (case-insensitive).

    Raises ``KeyError`` with the known names when the name is not a mode of that autopilot.
    """
    wanted = name.strip().upper()
    if kind is AutopilotKind.ARDUPILOT:
        for number, mode in ARDUCOPTER_MODES.items():
            if mode == wanted:
                return number
        raise KeyError(f"{name!r} is not an ArduPilot Copter mode; known: {sorted(ARDUCOPTER_MODES.values())}")
    if kind is AutopilotKind.PX4:
        for (main, sub), mode in PX4_MODES.items():
            if mode == wanted:
                return px4_custom_mode(main, sub)
        raise KeyError(f"{name!r} is not a PX4 mode; known: {sorted(PX4_MODES.values())}")
    raise KeyError(f"cannot encode mode {name!r} for autopilot kind {kind.value}")


#: The flight mode in which the app may command the vehicle, per autopilot.
FOLLOW_MODE: dict[AutopilotKind, str] = {AutopilotKind.ARDUPILOT: "GUIDED", AutopilotKind.PX4: "OFFBOARD"}


@dataclass(frozen=True)
class HeartbeatState:
    """What one autopilot HEARTBEAT says: stack, mode name, armed, system status."""

    kind: AutopilotKind
    vehicle_type: int
    custom_mode: int
    mode: str
    armed: bool
    system_status: int


def decode_heartbeat(msg: object) -> HeartbeatState:
    """Decode a pymavlink HEARTBEAT message into a :class:`HeartbeatState`."""
    kind = autopilot_kind(int(getattr(msg, "autopilot")))
    custom = int(getattr(msg, "custom_mode"))
    base_mode = int(getattr(msg, "base_mode"))
    return HeartbeatState(
        kind=kind,
        vehicle_type=int(getattr(msg, "type")),
        custom_mode=custom,
        mode=mode_name(kind, custom),
        armed=bool(base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED),
        system_status=int(getattr(msg, "system_status")),
    )
