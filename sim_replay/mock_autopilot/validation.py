"""Checks the mocked autopilot applies to values from the wire, as ArduPilot and PX4 do.

Every COMMAND_LONG / COMMAND_INT parameter and every setpoint field is a float that a peer may set to NaN,
infinity, a huge number or a value outside an enum. Real autopilots answer such commands MAV_RESULT_DENIED,
ignore non-finite setpoints and refuse a PARAM_SET outside the parameter's range (replying with the
unchanged value); the mock does the same instead of crashing on ``int(nan)``.
"""
from __future__ import annotations

import math
from typing import Optional

#: Allowed (min, max) of each simulated parameter, in the parameter's own units (ArduPilot / PX4 docs).
PARAM_RANGES: dict[str, tuple[float, float]] = {
    "GUID_TIMEOUT": (0.1, 5.0),  # s
    "SYSID_THISMAV": (1.0, 255.0),
    "SYSID_MYGCS": (1.0, 255.0),
    "FS_GCS_ENABLE": (0.0, 7.0),
    "WPNAV_SPEED_UP": (10.0, 1000.0),  # cm/s
    "COM_OF_LOSS_T": (0.0, 60.0),  # s
    "COM_OBL_RC_ACT": (0.0, 7.0),
    "MIS_TAKEOFF_ALT": (0.0, 1000.0),  # m
    "MAV_SYS_ID": (1.0, 255.0),
    "MPC_TKO_SPEED": (1.0, 5.0),  # m/s
}

#: Highest take-off altitude the mock accepts (metres above home).
MAX_TAKEOFF_ALT_M = 1000.0
#: Shortest telemetry interval a peer may ask for (simulated seconds, 200 Hz).
MIN_MESSAGE_INTERVAL_S = 0.005


def finite(*values: float) -> bool:
    """True when every value is a finite number."""
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def as_int(value: float, low: int, high: int) -> Optional[int]:
    """``value`` as an int when it is finite, whole and within ``[low, high]``; otherwise None."""
    if not finite(value) or value != math.floor(value) or not low <= value <= high:
        return None
    return int(value)


def param_in_range(name: str, value: float, is_int: bool) -> bool:
    """Whether a PARAM_SET of ``name`` to ``value`` is acceptable (finite, in range, whole for integers;
    a negative zero counts as out of range for parameters whose minimum is positive)."""
    if not finite(value):
        return False
    low, high = PARAM_RANGES.get(name, (-math.inf, math.inf))
    if math.copysign(1.0, value) < 0 and low >= 0:  # includes -0.0
        return False
    if is_int and value != math.floor(value):
        return False
    return low <= value <= high
