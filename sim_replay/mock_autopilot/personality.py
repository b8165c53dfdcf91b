"""What differs between the ArduPilot Copter and PX4 personalities of the mock.

HEARTBEAT fields, mode encodings (shared with the app through :mod:`app.mavlink.modes`), which modes
are simulated and what each does, the follow mode, setpoint frames accepted, versions and parameters.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

from app.mavlink.dialect import mav
from app.mavlink.modes import AutopilotKind, custom_mode_for, mode_name, px4_custom_mode, PX4_MAIN_AUTO

#: Vehicle behaviour classes a mode can map to.
HOLD = "hold"            # hold position (zero velocity target, pilot sticks centred)
EXTERNAL = "external"    # velocity setpoints from a companion computer (GUIDED / OFFBOARD)
LAND = "land"
TAKEOFF = "takeoff"
RTL = "rtl"              # return to home horizontally, then land


@dataclass(frozen=True)
class Personality:
    """Static description of one autopilot personality."""

    kind: AutopilotKind
    autopilot: int
    follow_mode: str
    hold_mode: str
    land_mode: str
    takeoff_mode: str | None
    simulated_modes: dict[str, str]
    body_frames: tuple[int, ...]
    local_frames: tuple[int, ...]
    flight_sw_version: int
    vendor_id: int
    product_id: int
    home: tuple[float, float, float]
    pilot_mode: str
    gps_loss_mode: str
    #: Standard deviation (m) of the noise on home's altitude (and its local z, in step) in each HOME_POSITION sent
    #: while armed: PX4 SITL (SIH) re-sends home every 2 s with its estimator's altitude noise, up to +-1.5 m.
    armed_home_altitude_noise_m: float = 0.0

    def custom_mode(self, name: str) -> int:
        """Encoded ``custom_mode`` of a mode name."""
        return custom_mode_for(self.kind, name)

    def name_of(self, custom_mode: int) -> str:
        """Mode name of an encoded ``custom_mode``."""
        return mode_name(self.kind, custom_mode)

    def base_mode(self, mode: str, armed: bool) -> int:
        """``HEARTBEAT.base_mode`` flags as each stack reports them."""
        flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.kind is AutopilotKind.ARDUPILOT:
            flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            if mode in ("GUIDED", "AUTO", "RTL", "LAND", "BRAKE"):
                flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        else:
            if mode in ("POSCTL", "ALTCTL", "MANUAL", "STABILIZED"):
                flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            if mode in ("POSCTL", "OFFBOARD", "HOLD", "TAKEOFF", "LAND", "MISSION", "RTL"):
                flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
            if mode in ("OFFBOARD", "HOLD", "TAKEOFF", "LAND", "MISSION", "RTL"):
                flags |= mav.MAV_MODE_FLAG_AUTO_ENABLED
        if armed:
            flags |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def decode_set_mode(self, param2: float, param3: float) -> int:
        """``custom_mode`` requested by MAV_CMD_DO_SET_MODE (param2 custom mode / PX4 main, param3 PX4 sub)."""
        if self.kind is AutopilotKind.ARDUPILOT:
            return int(param2)
        main, sub = int(param2), int(param3)
        return px4_custom_mode(main, sub if main == PX4_MAIN_AUTO else 0)


def _version(major: int, minor: int, patch: int) -> int:
    return (major << 24) | (minor << 16) | (patch << 8) | mav.FIRMWARE_VERSION_TYPE_OFFICIAL


ARDUPILOT = Personality(
    kind=AutopilotKind.ARDUPILOT,
    autopilot=mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
    follow_mode="GUIDED",
    hold_mode="LOITER",
    land_mode="LAND",
    takeoff_mode=None,
    simulated_modes={"STABILIZE": HOLD, "ALT_HOLD": HOLD, "LOITER": HOLD, "POSHOLD": HOLD, "BRAKE": HOLD,
                     "GUIDED": EXTERNAL, "LAND": LAND, "RTL": RTL},
    body_frames=(mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED),
    local_frames=(mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_OFFSET_NED),
    flight_sw_version=_version(4, 5, 7),
    vendor_id=0x1209, product_id=0x5740,
    home=(-35.363261, 149.165230, 584.0),
    pilot_mode="LOITER",
    gps_loss_mode="LAND",
)

PX4 = Personality(
    kind=AutopilotKind.PX4,
    autopilot=mav.MAV_AUTOPILOT_PX4,
    follow_mode="OFFBOARD",
    hold_mode="HOLD",
    land_mode="LAND",
    takeoff_mode="TAKEOFF",
    simulated_modes={"MANUAL": HOLD, "STABILIZED": HOLD, "ALTCTL": HOLD, "POSCTL": HOLD, "HOLD": HOLD,
                     "OFFBOARD": EXTERNAL, "TAKEOFF": TAKEOFF, "LAND": LAND, "RTL": RTL},
    body_frames=(mav.MAV_FRAME_BODY_NED,),
    local_frames=(mav.MAV_FRAME_LOCAL_NED,),
    flight_sw_version=_version(1, 15, 4),
    vendor_id=0x26AC, product_id=0x0011,
    home=(47.397742, 8.545594, 488.0),
    pilot_mode="POSCTL",
    gps_loss_mode="LAND",
    armed_home_altitude_noise_m=0.6,
)

#: PX4 COM_OBL_RC_ACT values the mock simulates -> mode entered when offboard setpoints are lost.
PX4_OBL_ACTIONS: dict[int, str] = {0: "POSCTL", 1: "ALTCTL", 2: "MANUAL", 4: "LAND", 5: "HOLD"}
#: PX4 modes that need manual control (RC or a joystick): without it PX4's mode fallback turns a failsafe into
#: them into Return (RTL; PX4 failsafe framework, measured on PX4 SITL SIH: offboard loss -> RTL).
PX4_MANUAL_MODES = ("POSCTL", "ALTCTL", "MANUAL", "STABILIZED")


def personality(name: str) -> Personality:
    """The personality called ``ardupilot`` or ``px4``."""
    return {"ardupilot": ARDUPILOT, "px4": PX4}[name]


def encode_param(kind: AutopilotKind, value: float, is_int: bool) -> tuple[float, int]:
    """(param_value, param_type) as the stack puts it on the wire: PX4 sends integers byte-wise in the
    float field (MAV_PARAM_TYPE_INT32); ArduPilot casts every value to float."""
    if not is_int:
        return float(value), mav.MAV_PARAM_TYPE_REAL32
    if kind is AutopilotKind.PX4:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0], mav.MAV_PARAM_TYPE_INT32
    return float(value), mav.MAV_PARAM_TYPE_INT32


def decode_param(kind: AutopilotKind, value: float, param_type: int) -> float:
    """Inverse of :func:`encode_param` for a PARAM_SET received from a ground station."""
    if kind is AutopilotKind.PX4 and param_type in (mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_UINT8,
                                                     mav.MAV_PARAM_TYPE_INT8, mav.MAV_PARAM_TYPE_INT16):
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return float(value)
