"""Arm, take off and change mode through the app's link: for simulation harnesses ONLY.

The production link (:class:`app.mavlink.link.AutopilotLink`) never arms, takes off or changes mode, and does
not import this module; the closed-loop flights, the mock calibration, the SITL tests and the tools build a
``SimulationCommands(link)`` around a connected link to do it. Every command goes through the link's generic
:meth:`~app.mavlink.link.AutopilotLink.command` (COMMAND_LONG with ACK wait and retries).
"""
from __future__ import annotations

import math
import time
from typing import Callable

from app.mavlink.dialect import mav
from app.mavlink.commands import CommandAck
from app.mavlink.errors import CommandRejected, LinkError
from app.mavlink.link import AutopilotLink
from app.mavlink.modes import PX4_MAIN_AUTO, AutopilotKind, custom_mode_for, px4_split_custom_mode
from app.mavlink.telemetry import Telemetry


class SimulationCommands:
    """Arm, take off and change mode of the vehicle behind ``link``: for simulation harnesses ONLY.

    The follow loop never calls these; the link never arms, takes off or changes mode by itself.
    """

    def __init__(self, link: AutopilotLink) -> None:
        self._link = link

    def set_mode(self, name: str) -> CommandAck:
        """MAV_CMD_DO_SET_MODE with the autopilot's encoding of ``name``."""
        kind = self._link.autopilot
        if kind not in (AutopilotKind.ARDUPILOT, AutopilotKind.PX4):
            raise LinkError(f"cannot set mode {name!r}: autopilot kind unknown")
        try:
            custom = custom_mode_for(kind, name)
        except KeyError as exc:
            raise LinkError(str(exc.args[0])) from None
        if kind is AutopilotKind.ARDUPILOT:
            params = [mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom, 0]
        else:
            main, sub = px4_split_custom_mode(custom)
            params = [mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub if main == PX4_MAIN_AUTO else 0]
        return self._link.command(mav.MAV_CMD_DO_SET_MODE, params)

    def arm(self, retry_for_s: float = 0.0, armed_timeout_s: float = 10.0) -> CommandAck:
        """Arm; keeps retrying a refused arm for ``retry_for_s`` seconds (autopilots refuse until ready), then waits
        up to ``armed_timeout_s`` seconds for a HEARTBEAT that shows the vehicle armed (:class:`LinkError` if none).

        The wait matters for what follows: the link keeps home's height from the moment it sees the vehicle armed
        (PX4 re-sends home with altitude noise once armed, see :func:`app.mavlink.telemetry.update_telemetry`), and
        a PX4 take-off altitude (AMSL) computed from a home sent between the ACK and that HEARTBEAT took the
        vehicle to a height the link then read up to 3 m off."""
        deadline = time.monotonic() + retry_for_s
        while True:
            try:
                ack = self._link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [1])
                break
            except CommandRejected:
                if time.monotonic() >= deadline:
                    raise
                time.sleep(1.0)
        try:
            self.wait_until(lambda t: t.armed, armed_timeout_s)
        except LinkError as exc:
            raise LinkError(f"{exc}: the arm command was accepted but no HEARTBEAT showed the vehicle armed") from None
        return ack

    def disarm(self) -> CommandAck:
        """Disarm (refused by the autopilot while flying)."""
        return self._link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [0])

    def takeoff(self, altitude_m: float, home_timeout_s: float = 30.0) -> CommandAck:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above home (ArduPilot: relative; PX4: converted to AMSL).

        PX4 reads param 7 as an AMSL altitude and climbs to MIS_TAKEOFF_ALT (2.5 m) when it is NaN, so the
        home altitude must be known: it is requested (HOME_POSITION) and awaited for ``home_timeout_s``
        seconds; :class:`LinkError` if it never comes (nothing is sent then).
        """
        if not (math.isfinite(altitude_m) and altitude_m > 0):
            raise ValueError(f"takeoff altitude {altitude_m!r} m must be > 0")
        if self._link.autopilot is AutopilotKind.PX4:
            alt = self.home_alt_amsl_m(home_timeout_s) + altitude_m
        else:
            alt = altitude_m
        return self._link.command(mav.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, float("nan"), float("nan"), float("nan"), alt])

    def home_alt_amsl_m(self, timeout_s: float) -> float:
        """The home altitude (m AMSL) from HOME_POSITION, requested every 2 s until it arrives or ``timeout_s``
        passes (:class:`LinkError`)."""
        deadline = time.monotonic() + timeout_s
        while True:
            home = self._link.telemetry.home_alt_amsl_m
            if home is not None and math.isfinite(home):
                return home
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkError(f"no HOME_POSITION within {timeout_s:.0f} s: the takeoff altitude (AMSL) "
                                "cannot be computed; is the vehicle's position estimate ready?")
            self._link.request_message("HOME_POSITION", timeout_s=min(2.0, left))

    def enter_offboard(self, stream_s: float = 1.5) -> CommandAck:
        """PX4: stream zero setpoints for ``stream_s`` real seconds (PX4 accepts OFFBOARD only after setpoints have
        streamed at > 2 Hz for about 1 s), then switch to OFFBOARD."""
        end = time.monotonic() + stream_s
        while time.monotonic() < end:
            self._link.offer_offboard()
            time.sleep(0.05)
        return self.set_mode("OFFBOARD")

    def wait_until(self, predicate: Callable[[Telemetry], bool], timeout_s: float) -> Telemetry:
        """Poll telemetry until ``predicate`` holds; raises :class:`LinkError` after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            t = self._link.telemetry
            if predicate(t):
                return t
            time.sleep(0.02)
        raise LinkError(f"condition not reached within {timeout_s} s (mode {self._link.telemetry.mode})")


def retry_refused(action: Callable[[], object], timeout_s: float, what: str) -> None:
    """Run ``action`` until it stops raising :class:`CommandRejected` (every second, for ``timeout_s``); then a
    :class:`LinkError` naming ``what``."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            action()
            return
        except CommandRejected as exc:
            if time.monotonic() >= deadline:
                raise LinkError(f"simulation setup: {what} refused for {timeout_s:.0f} s: {exc}") from None
            time.sleep(1.0)
