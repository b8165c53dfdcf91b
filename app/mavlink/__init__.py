"""The app's MAVLink link to the autopilot (pymavlink, MAVLink 2 always).

``os.environ["MAVLINK20"] = "1"`` is set in :mod:`app.mavlink.dialect` before pymavlink is first
imported; every module of this package imports pymavlink only through it.
"""
from __future__ import annotations

from app.mavlink import dialect  # noqa: F401  (must come first: selects MAVLink 2)
