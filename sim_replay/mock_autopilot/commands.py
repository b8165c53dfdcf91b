"""Command handling of the mocked autopilot: COMMAND_LONG / COMMAND_INT (arm, take off, land, set mode, message
intervals and requests, gimbal manager and mount control) and SET_MODE, each answered with a COMMAND_ACK.

As ArduPilot and PX4 do, a command whose parameters it reads are NaN, infinite, fractional where an integer is
meant or outside their enum is DENIED (:mod:`.validation`). Angles on the wire in degrees (COMMAND_*) or radians
(GIMBAL_MANAGER_SET_PITCHYAW); gimbal angles stored relative to the body. As PX4 does, the PX4 personality ignores
the GIMBAL_MANAGER_SET_PITCHYAW message (PX4's receiver does not handle it; MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW does)
and takes a pitch without GIMBAL_MANAGER_FLAGS_PITCH_LOCK relative to the body.
"""
from __future__ import annotations

import math
from typing import Any, Callable

from app.mavlink.dialect import mav
from app.mavlink.gimbal_attitude import GimbalAttitude, body_relative_angles, horizon_angles
from app.mavlink.geometry import wrap_pi
from app.mavlink.modes import PX4_MAIN_AUTO, AutopilotKind
from sim_replay.mock_autopilot.personality import LAND
from sim_replay.mock_autopilot.transport import MockLink
from sim_replay.mock_autopilot.validation import MAX_TAKEOFF_ALT_M, MIN_MESSAGE_INTERVAL_S, as_int, finite

_FORCE_DISARM_MAGIC = 21196


class CommandHandling:
    """The mock's answers to MAVLink commands (``_COMMANDS``: MAV_CMD -> handler returning a MAV_RESULT).

    Mixed into :class:`sim_replay.mock_autopilot.vehicle.MockAutopilot`: the methods read and change the
    vehicle's state (``cfg``, ``p``, ``clock``, ``model``, ``mode``, ``armed``, ...) set by its constructor.
    """

    def _on_command_long(self, msg: Any, link: MockLink) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(msg.command, params, msg, link)

    def _on_command_int(self, msg: Any, link: MockLink) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
        self._command(msg.command, params, msg, link)

    def _command(self, command: int, p: list[float], msg: Any, link: MockLink) -> None:
        self.commands_seen.append((self.clock.now_s(), command, msg.get_srcSystem()))
        handler = self._COMMANDS.get(command)
        result = mav.MAV_RESULT_UNSUPPORTED if handler is None else handler(self, p, msg, link)
        if result == mav.MAV_RESULT_DENIED:
            self.rejected_inputs += 1
        ack = self._encoder.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        link.send(ack)

    def _cmd_arm(self, p: list[float], msg: Any, link: MockLink) -> int:
        arm = as_int(p[0], 0, 1)
        if arm is None:  # ArduPilot and PX4 take exactly 1 (arm) or 0 (disarm)
            return mav.MAV_RESULT_DENIED
        if arm == 0:
            if not self.model.state.on_ground and as_int(p[1], 0, 65535) != _FORCE_DISARM_MAGIC:
                self._statustext("Disarm refused: vehicle is flying", mav.MAV_SEVERITY_WARNING)
                return mav.MAV_RESULT_FAILED
            self.armed = False
            return mav.MAV_RESULT_ACCEPTED
        if self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if self.cfg.require_gps_to_arm and not self.gps_ok:
            text = ("PreArm: Need Position Estimate" if self.p.kind is AutopilotKind.ARDUPILOT
                    else "Arming denied: no valid global position")
            self._statustext(text, mav.MAV_SEVERITY_CRITICAL)
            return mav.MAV_RESULT_FAILED
        if self._behaviour() in (LAND,):
            self._statustext(f"Arming denied in {self.mode}", mav.MAV_SEVERITY_CRITICAL)
            return mav.MAV_RESULT_DENIED
        self.armed = True
        self._statustext("Arming motors" if self.p.kind is AutopilotKind.ARDUPILOT else "Armed by external command",
                         mav.MAV_SEVERITY_INFO)
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_takeoff(self, p: list[float], msg: Any, link: MockLink) -> int:
        px4 = self.p.kind is AutopilotKind.PX4
        # PX4 takes NAV_TAKEOFF as a mode intention (Takeoff), armed or not: arming in Takeoff mode then takes off
        # (Commander.cpp; measured on PX4 SITL). ArduPilot refuses a take-off while disarmed.
        if not self.armed and not px4:
            return mav.MAV_RESULT_FAILED
        if not self.model.state.on_ground and not (px4 and self.mode == "TAKEOFF"):
            return mav.MAV_RESULT_FAILED
        dflt = self._param("MIS_TAKEOFF_ALT") if self.p.kind is AutopilotKind.PX4 else self.model.cfg.default_takeoff_alt_m
        if self.p.kind is AutopilotKind.ARDUPILOT:
            if self.mode != "GUIDED":
                self._statustext("Takeoff needs GUIDED mode", mav.MAV_SEVERITY_WARNING)
                return mav.MAV_RESULT_FAILED
            alt = p[6] if math.isfinite(p[6]) and p[6] > 0 else dflt
        else:
            alt = (p[6] - self.home[2]) if math.isfinite(p[6]) else dflt
            if alt <= 0.5:
                alt = dflt
        if not finite(alt) or alt > MAX_TAKEOFF_ALT_M:
            self._statustext(f"Takeoff altitude {alt:g} m refused", mav.MAV_SEVERITY_WARNING)
            return mav.MAV_RESULT_DENIED
        if self.p.kind is AutopilotKind.PX4:
            self._set_mode("TAKEOFF", source="command")
        self._takeoff_alt_m = float(alt)
        self.events.append((self.clock.now_s(), f"takeoff to {alt:.1f} m"))
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_land(self, p: list[float], msg: Any, link: MockLink) -> int:
        return self._set_mode(self.p.land_mode, source="command")

    def _cmd_set_mode(self, p: list[float], msg: Any, link: MockLink) -> int:
        main = as_int(p[1], 0, 2 ** 32 - 1 if self.p.kind is AutopilotKind.ARDUPILOT else 255)
        if main is None:
            return mav.MAV_RESULT_DENIED
        if self.p.kind is AutopilotKind.PX4 and main == PX4_MAIN_AUTO and as_int(p[2], 0, 255) is None:
            return mav.MAV_RESULT_DENIED  # param3 (the AUTO sub-mode) is read only then
        custom = self.p.decode_set_mode(main, p[2] if main == PX4_MAIN_AUTO else 0.0)
        return self._set_mode(self.p.name_of(custom), source="command")

    def _on_set_mode(self, msg: Any, link: MockLink) -> None:
        self._set_mode(self.p.name_of(int(msg.custom_mode)), source="command")

    def _cmd_message_interval(self, p: list[float], msg: Any, link: MockLink) -> int:
        msg_id = as_int(p[0], 0, 2 ** 24 - 1)
        if msg_id is None or not finite(p[1]):
            return mav.MAV_RESULT_DENIED
        name = self._message_name(msg_id)
        if name is None or name not in self.cfg.telemetry_rates_hz:
            return mav.MAV_RESULT_DENIED if name is None else mav.MAV_RESULT_UNSUPPORTED
        if p[1] < 0:
            self._intervals[name] = None
        elif p[1] == 0:
            rate = self.cfg.telemetry_rates_hz[name]
            self._intervals[name] = 1.0 / rate if rate > 0 else None
        else:
            self._intervals[name] = max(p[1] / 1e6, MIN_MESSAGE_INTERVAL_S)
        self._next_due.pop(name, None)
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_request_message(self, p: list[float], msg: Any, link: MockLink) -> int:
        msg_id = as_int(p[0], 0, 2 ** 24 - 1)
        if msg_id is None:
            return mav.MAV_RESULT_DENIED
        name = self._message_name(msg_id)
        if name == "PARAM_VALUE":
            return mav.MAV_RESULT_UNSUPPORTED
        builder = self._BUILDERS.get(name or "")
        if builder is None:
            return mav.MAV_RESULT_UNSUPPORTED
        out = builder(self, self.clock.now_s())
        if out is None:
            return mav.MAV_RESULT_UNSUPPORTED
        link.send(out)
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_autopilot_capabilities(self, p: list[float], msg: Any, link: MockLink) -> int:
        link.send(self._autopilot_version(self.clock.now_s()))
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_get_home(self, p: list[float], msg: Any, link: MockLink) -> int:
        link.send(self._home_position(self.clock.now_s()))
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_gimbal_configure(self, p: list[float], msg: Any, link: MockLink) -> int:
        if self.cfg.gimbal.protocol != "v2":
            return mav.MAV_RESULT_UNSUPPORTED
        sysid, compid = as_int(p[0], -3, 255), as_int(p[1], -3, 255)
        if sysid is None or compid is None or (sysid >= 0 and compid < 0):
            return mav.MAV_RESULT_DENIED
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if sysid == -3:
            # release: PX4 only if the sender is the one in control (ArduPilot whoever asks)
            if self.p.kind is not AutopilotKind.PX4 or self._gimbal_primary == src:
                self._gimbal_primary = None
        elif sysid == -2:
            # "set itself in control": ArduPilot puts the sender in control, PX4 the autopilot itself (its MAV_SYS_ID
            # and MAV_COMP_ID, for missions), so a companion computer that sends -2 to PX4 is then DENIED
            self._gimbal_primary = ((self.cfg.system_id, self.cfg.component_id) if self.p.kind is AutopilotKind.PX4
                                    else src)
        elif sysid >= 0:
            self._gimbal_primary = (sysid, compid)
        return mav.MAV_RESULT_ACCEPTED

    def _gimbal_allowed(self, msg: Any) -> bool:
        """ArduPilot takes gimbal commands from anyone; PX4 only from the primary controller (none at boot or
        after a release: then every pitch/yaw command is DENIED until someone configures themselves in control)."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.p.kind is AutopilotKind.PX4:
            return self._gimbal_primary == src
        return self._gimbal_primary is None or self._gimbal_primary == src

    def _gimbal_pitchyaw(self, pitch: float, yaw: float, pitch_rate: float, yaw_rate: float, flags: int) -> None:
        if (self.p.kind is AutopilotKind.PX4 and math.isfinite(pitch)
                and not flags & mav.GIMBAL_MANAGER_FLAGS_PITCH_LOCK):
            # PX4 (gimbal module): a pitch without PITCH_LOCK is relative to the body; to the protocol's horizon frame
            st = self.model.state
            pitch = horizon_angles(pitch, yaw if math.isfinite(yaw) else 0.0, st.roll_rad, st.pitch_rad)[0]
        if math.isfinite(pitch) or math.isfinite(yaw):
            stabilised = self.cfg.gimbal.stabilised
            cur_p, cur_y = self.gimbal.state.pitch_rad, self.gimbal.state.yaw_rad
            if stabilised:
                cur_p = self.gimbal.horizon_pitch_rad
            if math.isfinite(yaw) and flags & mav.GIMBAL_MANAGER_FLAGS_YAW_LOCK:
                yaw = wrap_pi(yaw - self.model.state.yaw_rad)
            st = self.model.state
            if math.isfinite(pitch) and math.isfinite(yaw):
                # protocol angles (pitch from the horizon, yaw from the heading) -> this gimbal's angles at the
                # vehicle's current attitude (a stabilised gimbal keeps the horizon-frame pitch as it is)
                body_pitch, yaw = body_relative_angles(GimbalAttitude(0.0, pitch, yaw, "vehicle"), st.roll_rad,
                                                       st.pitch_rad)
                pitch = pitch if stabilised else body_pitch
            self.gimbal.set_angles(pitch if math.isfinite(pitch) else cur_p, yaw if math.isfinite(yaw) else cur_y)
        elif math.isfinite(pitch_rate) or math.isfinite(yaw_rate):
            self.gimbal.set_rates(pitch_rate if math.isfinite(pitch_rate) else 0.0,
                                  yaw_rate if math.isfinite(yaw_rate) else 0.0)

    def _cmd_gimbal_pitchyaw(self, p: list[float], msg: Any, link: MockLink) -> int:
        if self.cfg.gimbal.protocol != "v2":
            return mav.MAV_RESULT_UNSUPPORTED
        if not self._gimbal_allowed(msg):
            return mav.MAV_RESULT_DENIED
        flags = as_int(p[4], 0, 2 ** 32 - 1)
        if flags is None or any(math.isinf(v) for v in p[:4]):  # NaN means "no change"; infinity is an error
            return mav.MAV_RESULT_DENIED
        self._gimbal_pitchyaw(math.radians(p[0]), math.radians(p[1]), math.radians(p[2]), math.radians(p[3]), flags)
        return mav.MAV_RESULT_ACCEPTED

    def _on_gimbal_set_pitchyaw(self, msg: Any, link: MockLink) -> None:
        if any(math.isinf(v) for v in (msg.pitch, msg.yaw, msg.pitch_rate, msg.yaw_rate)):
            self.rejected_inputs += 1
            return
        if self.p.kind is AutopilotKind.PX4:  # PX4's MAVLink receiver has no handler for this message
            return
        if self.cfg.gimbal.protocol == "v2" and self._gimbal_allowed(msg):
            self._gimbal_pitchyaw(msg.pitch, msg.yaw, msg.pitch_rate, msg.yaw_rate, int(msg.flags))

    def _cmd_mount_control(self, p: list[float], msg: Any, link: MockLink) -> int:
        if self.cfg.gimbal.protocol == "none":
            return mav.MAV_RESULT_UNSUPPORTED
        mode = as_int(p[6], 0, 255)
        if mode is None or not finite(p[0], p[2]):
            return mav.MAV_RESULT_DENIED
        if mode not in (0, mav.MAV_MOUNT_MODE_MAVLINK_TARGETING):
            return mav.MAV_RESULT_UNSUPPORTED
        self.gimbal.set_angles(math.radians(p[0]), math.radians(p[2]))
        return mav.MAV_RESULT_ACCEPTED

    _COMMANDS: dict[int, Callable[["CommandHandling", list[float], Any, MockLink], int]] = {
        mav.MAV_CMD_COMPONENT_ARM_DISARM: _cmd_arm,
        mav.MAV_CMD_NAV_TAKEOFF: _cmd_takeoff,
        mav.MAV_CMD_NAV_LAND: _cmd_land,
        mav.MAV_CMD_DO_SET_MODE: _cmd_set_mode,
        mav.MAV_CMD_SET_MESSAGE_INTERVAL: _cmd_message_interval,
        mav.MAV_CMD_REQUEST_MESSAGE: _cmd_request_message,
        mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _cmd_autopilot_capabilities,
        mav.MAV_CMD_GET_HOME_POSITION: _cmd_get_home,
        mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE: _cmd_gimbal_configure,
        mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: _cmd_gimbal_pitchyaw,
        mav.MAV_CMD_DO_MOUNT_CONTROL: _cmd_mount_control,
    }
