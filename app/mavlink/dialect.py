"""The one place that imports pymavlink, always in MAVLink 2 mode: for the ``app`` package and for the code that
speaks MAVLink beside it (the mocked autopilot, the fuzzers, the tests), which import ``mav`` / ``mavutil`` from here.

pymavlink picks MAVLink 1 or 2 framing when ``pymavlink.mavutil`` is first imported, from the
``MAVLINK20`` environment variable. The camera-tracking and gimbal-v2 messages exist only in MAVLink 2,
so this module sets ``MAVLINK20=1`` *before* the import and, should some other code have imported
mavutil earlier in MAVLink 1 mode, re-selects the dialect so that ``mavutil.mavlink`` is the v2.0 one.
"""
from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402  (must follow the environment variable)
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

if getattr(mavutil.mavlink, "WIRE_PROTOCOL_VERSION", "1.0") != "2.0":  # pragma: no cover - import order
    mavutil.set_dialect("ardupilotmega")

#: The MAVLink 2 message module (constants, message classes) used throughout ``app.mavlink``.
mav = mavlink2

__all__ = ["mavutil", "mav"]
