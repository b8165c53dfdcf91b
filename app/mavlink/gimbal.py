"""Gimbal control: MAVLink gimbal protocol v2 with the legacy MAV_CMD_DO_MOUNT_CONTROL as fallback.

Discovery (``protocol = "auto"``): v2 when the autopilot answers GIMBAL_MANAGER_INFORMATION, legacy when a
mount reports MOUNT_STATUS (or a gimbal device its attitude), else ``none``: a fixed camera.

Angles are radians relative to the vehicle body (pitch negative = down, yaw positive = right); rates are
rad/s. v2: the link takes control with MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE and streams
GIMBAL_MANAGER_SET_PITCHYAW (angles or rates, NaN for the unused pair); angles go on the wire in the
protocol's frame (pitch relative to the horizon, yaw relative to the heading), converted with the vehicle's
reported roll and pitch. PX4's gimbal manager does not take that message (its MAVLink receiver handles
GIMBAL_MANAGER_SET_ATTITUDE and GIMBAL_MANAGER_SET_MANUAL_CONTROL only): to PX4 the same angles and rates go as
MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW (degrees, deg/s; not waited for), with ROLL_LOCK | PITCH_LOCK, without which
PX4 takes the pitch relative to the body. Legacy mounts take angles only
(in degrees on the wire), so rates are integrated into angle targets; so they are for PX4, whose gimbal module
integrates rates only a little on a servo gimbal.
"""
from __future__ import annotations

import logging
import math
import time
from typing import TYPE_CHECKING, Any

from app.mavlink.dialect import mav
from app.mavlink.config import GimbalConfig
from app.mavlink.errors import LinkError
from app.mavlink.gimbal_attitude import horizon_angles
from app.mavlink.modes import AutopilotKind

if TYPE_CHECKING:  # pragma: no cover
    from app.mavlink.link import AutopilotLink

log = logging.getLogger(__name__)
_NAN = float("nan")

#: PX4: pitch (and roll) relative to the horizon, yaw relative to the vehicle's heading, as the protocol's
#: GIMBAL_MANAGER_SET_PITCHYAW defines them without flags.
PX4_PITCHYAW_FLAGS = mav.GIMBAL_MANAGER_FLAGS_ROLL_LOCK | mav.GIMBAL_MANAGER_FLAGS_PITCH_LOCK

#: Least time between two attempts to take gimbal control back (s, ``time.monotonic()``).
RETAKE_INTERVAL_S = 1.0


def _clamp(value: float, low: float, high: float) -> float:
    return max(low, min(high, value))


def _first(*values: float | None) -> float:
    """The first of ``values`` that is not None (0.0 if all are)."""
    return next((v for v in values if v is not None), 0.0)


class GimbalControl:
    """``link.gimbal``: point the camera gimbal through the autopilot (its gimbal manager)."""

    def __init__(self, link: "AutopilotLink", cfg: GimbalConfig) -> None:
        self._link = link
        self.cfg = cfg
        self.protocol: str = "none" if cfg.protocol == "none" else "unknown"
        self.pitch_limits_rad = (cfg.pitch_min_rad, cfg.pitch_max_rad)
        self.yaw_limits_rad = (cfg.yaw_min_rad, cfg.yaw_max_rad)
        self.in_control = False
        self._angle_target: tuple[float, float] | None = None
        self._angle_time: float | None = None
        # Who the gimbal manager says is in control (GIMBAL_MANAGER_STATUS; None: not reported since we took it)
        # and whether it denied a pitch/yaw command since; both written by the link's receive thread.
        self._primary: tuple[int, int] | None = None
        self._denied = False
        self._last_retake_s = -math.inf
        self._warned_other: tuple[int, int] | None = None
        #: Times control was taken back after the autopilot took it or gave it to nobody (PX4's navigator does both
        #: when it neutralises the gimbal), and pitch/yaw commands the gimbal manager denied.
        self.retakes = 0
        self.denied_commands = 0

    def discover(self) -> str:
        """Choose the protocol (config or discovery) and take control for v2. Returns ``v2``/``legacy``/``none``."""
        if self.cfg.protocol == "none":
            self.protocol = "none"
            return self.protocol
        info = None
        if self.cfg.protocol in ("auto", "v2"):
            info = self._link.request_message("GIMBAL_MANAGER_INFORMATION", timeout_s=self.cfg.discovery_timeout_s)
        if info is not None:
            self.protocol = "v2"
            if all(math.isfinite(v) for v in (info.pitch_min, info.pitch_max)) and info.pitch_min < info.pitch_max:
                self.pitch_limits_rad = (info.pitch_min, info.pitch_max)
            if all(math.isfinite(v) for v in (info.yaw_min, info.yaw_max)) and info.yaw_min < info.yaw_max:
                self.yaw_limits_rad = (info.yaw_min, info.yaw_max)
            self.take_control()
        elif self.cfg.protocol == "v2":
            raise LinkError("gimbal.protocol is v2 but the autopilot did not answer GIMBAL_MANAGER_INFORMATION "
                            f"within {self.cfg.discovery_timeout_s} s")
        elif self.cfg.protocol == "legacy" or self._mount_reports():
            self.protocol = "legacy"
        else:
            # No gimbal manager and no mount telemetry: a fixed camera (e.g. ArduPilot without MNTn_TYPE,
            # PX4 SIH). The follow logic then uses its fixed-camera model; nothing is sent to a gimbal.
            self.protocol = "none"
            log.warning("gimbal: none found (no GIMBAL_MANAGER_INFORMATION, no MOUNT_STATUS or "
                        "GIMBAL_DEVICE_ATTITUDE_STATUS within %.1f s): flying with a fixed camera",
                        self.cfg.discovery_timeout_s)
        log.info("gimbal: using %s protocol", self.protocol)
        return self.protocol

    def _mount_reports(self) -> bool:
        """True if a mount reports its attitude (MOUNT_STATUS or GIMBAL_DEVICE_ATTITUDE_STATUS seen, or
        MOUNT_STATUS answered when requested)."""
        if self._link.telemetry.gimbal_time_s is not None:
            return True
        msg = self._link.request_message("MOUNT_STATUS", timeout_s=self.cfg.discovery_timeout_s)
        return msg is not None or self._link.telemetry.gimbal_time_s is not None

    @property
    def present(self) -> bool:
        """True when a gimbal was found (protocol ``v2`` or ``legacy``); False for a fixed camera."""
        return self.protocol in ("v2", "legacy")

    def take_control(self) -> None:
        """v2: become primary controller of the gimbal (MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE with this link's own
        system and component id: the "-2 = set itself" of the protocol puts the sender in control on ArduPilot but
        the autopilot itself on PX4, which then denies the link's pitch/yaw commands)."""
        self._link.command(mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, self._configure_params())
        self._primary, self._denied = None, False
        self.in_control = True

    def _configure_params(self) -> list[float]:
        cfg = self._link.cfg
        return [cfg.system_id, cfg.component_id, -1, -1, 0, 0, self.cfg.gimbal_device_id]

    # ------------------------------------------------------------ keeping control (receive thread -> sender)
    def on_manager_status(self, msg: Any) -> None:
        """GIMBAL_MANAGER_STATUS from the autopilot (receive thread): who is the primary controller now."""
        self._primary = (int(msg.primary_control_sysid), int(msg.primary_control_compid))

    def on_pitchyaw_ack(self, result: int) -> None:
        """COMMAND_ACK of MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW (receive thread): DENIED means another is in control."""
        if result == mav.MAV_RESULT_DENIED:
            self.denied_commands += 1
            self._denied = True

    def _keep_control(self) -> None:
        """Take gimbal control back (at most every :data:`RETAKE_INTERVAL_S`) when the autopilot took it or left
        it to nobody: PX4's navigator takes control to neutralise the gimbal after some mode changes and then
        releases it to 0/0, after which every pitch/yaw command of the link is DENIED. Control that another
        controller took (a ground station's operator, by its own ids) is left to it, with one warning."""
        if not self.in_control:
            return
        mine = (self._link.cfg.system_id, self._link.cfg.component_id)
        primary = self._primary
        if not self._denied and (primary is None or primary == mine):
            return
        autopilot = (self._link.cfg.target_system, self._link.cfg.target_component)
        if primary is not None and primary not in ((0, 0), autopilot, mine):
            if self._warned_other != primary:
                self._warned_other = primary
                log.warning("gimbal: system %d component %d took gimbal control; the link leaves it to them "
                            "(the follow loop's gimbal commands are denied meanwhile)", *primary)
            return
        now = time.monotonic()
        if now - self._last_retake_s < RETAKE_INTERVAL_S:
            return
        self._last_retake_s = now
        log.info("gimbal: control %s; taking it back",
                 "denied" if primary is None else f"with system {primary[0]} component {primary[1]}")
        self._link.command_no_wait(mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, self._configure_params())
        self._primary, self._denied = None, False
        self._warned_other = None
        self.retakes += 1

    def release(self) -> None:
        """v2: give up control (-3 = release); no-op for legacy mounts."""
        if self.protocol == "v2" and self.in_control:
            self._link.command(mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
                               [-3, -3, -1, -1, 0, 0, self.cfg.gimbal_device_id])
            self.in_control = False

    def _require(self) -> None:
        if self.protocol not in ("v2", "legacy"):
            raise LinkError(f"gimbal: no usable gimbal protocol (state {self.protocol!r}); call discover() first "
                            "or set gimbal.protocol")

    def set_angles(self, pitch_rad: float, yaw_rad: float) -> tuple[float, float]:
        """Point at body-relative angles (clamped to the limits). Returns the clamped (pitch, yaw)."""
        self._require()
        if not (math.isfinite(pitch_rad) and math.isfinite(yaw_rad)):
            raise ValueError(f"gimbal angles must be finite, got pitch={pitch_rad!r} yaw={yaw_rad!r}")
        pitch = _clamp(pitch_rad, *self.pitch_limits_rad)
        yaw = _clamp(yaw_rad, *self.yaw_limits_rad)
        if self.protocol == "v2":
            # The protocol's angles: pitch relative to the horizon, yaw relative to the heading (no YAW_LOCK).
            t = self._link.telemetry
            wire_pitch, wire_yaw = horizon_angles(pitch, yaw, t.roll_rad or 0.0, t.pitch_rad or 0.0)
            self._pitchyaw(wire_pitch, wire_yaw, _NAN, _NAN)
            self._angle_target, self._angle_time = (wire_pitch, wire_yaw), None  # rates (PX4) move on from here
        else:
            self._mount_control(pitch, yaw)
        return pitch, yaw

    def set_rates(self, pitch_rate_rad_s: float, yaw_rate_rad_s: float,
                  time_s: float | None = None) -> tuple[float, float]:
        """Move at body-relative rates (clamped). Returns the clamped (pitch_rate, yaw_rate). ``time_s``: the
        caller's clock (s; the frame's timestamp, simulated seconds in a simulation) by which rates are integrated
        into angle targets where the gimbal gets angles (legacy mounts, PX4); None: ``time.monotonic()``."""
        self._require()
        if not (math.isfinite(pitch_rate_rad_s) and math.isfinite(yaw_rate_rad_s)):
            raise ValueError(f"gimbal rates must be finite, got {pitch_rate_rad_s!r}, {yaw_rate_rad_s!r}")
        pr = _clamp(pitch_rate_rad_s, -self.cfg.max_pitch_rate_rad_s, self.cfg.max_pitch_rate_rad_s)
        yr = _clamp(yaw_rate_rad_s, -self.cfg.max_yaw_rate_rad_s, self.cfg.max_yaw_rate_rad_s)
        if self.protocol == "v2" and not self._px4:
            self._pitchyaw(_NAN, _NAN, pr, yr)
            return pr, yr
        # Legacy mounts, and PX4's gimbal manager (rates it barely integrates on a servo gimbal: 10 deg/s for 2 s
        # moved PX4 SITL's by 1.6 deg), get angle targets the rates move: PX4's in the protocol's frame (pitch from
        # the horizon, yaw from the heading, the frame its stabilised gimbal holds and the rates are given in), a
        # legacy mount's relative to the body (MOUNT_STATUS's angles).
        v2 = self.protocol == "v2"
        now = time.monotonic() if time_s is None else float(time_s)
        if self._angle_target is None:  # start from where the gimbal reports itself
            t = self._link.telemetry
            if v2:
                self._angle_target = (_first(t.gimbal_pitch_horizon_rad, t.gimbal_pitch_rad),
                                      _first(t.gimbal_yaw_heading_rad, t.gimbal_yaw_rad))
            else:
                self._angle_target = (t.gimbal_pitch_rad or 0.0, t.gimbal_yaw_rad or 0.0)
        dt = 0.0 if self._angle_time is None or now < self._angle_time else min(now - self._angle_time, 0.2)
        self._angle_time = now
        pitch = _clamp(self._angle_target[0] + pr * dt, *self.pitch_limits_rad)
        yaw = _clamp(self._angle_target[1] + yr * dt, *self.yaw_limits_rad)
        if v2:
            self._pitchyaw(pitch, yaw, _NAN, _NAN)
            self._angle_target = (pitch, yaw)
        else:
            self._mount_control(pitch, yaw)
        return pr, yr

    @property
    def _px4(self) -> bool:
        """PX4's gimbal manager: pitch/yaw as MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, rate commands as angle targets."""
        return self._link.autopilot is AutopilotKind.PX4

    def _pitchyaw(self, pitch_rad: float, yaw_rad: float, pitch_rate_rad_s: float, yaw_rate_rad_s: float) -> None:
        """v2: angles in the protocol's frame (rad) or rates (rad/s), NaN for the unused pair."""
        self._keep_control()
        if self._px4:
            self._link.command_no_wait(mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                                       [math.degrees(pitch_rad), math.degrees(yaw_rad), math.degrees(pitch_rate_rad_s),
                                        math.degrees(yaw_rate_rad_s), PX4_PITCHYAW_FLAGS, 0, self.cfg.gimbal_device_id])
            return
        self._link.send_message(self._link.encoder.gimbal_manager_set_pitchyaw_encode(
            self._link.cfg.target_system, self._link.cfg.target_component, 0, self.cfg.gimbal_device_id,
            pitch_rad, yaw_rad, pitch_rate_rad_s, yaw_rate_rad_s))

    def _mount_control(self, pitch_rad: float, yaw_rad: float) -> None:
        self._angle_target = (pitch_rad, yaw_rad)
        self._link.command_no_wait(mav.MAV_CMD_DO_MOUNT_CONTROL,
                                   [math.degrees(pitch_rad), 0.0, math.degrees(yaw_rad), 0, 0, 0,
                                    mav.MAV_MOUNT_MODE_MAVLINK_TARGETING])

    def status(self) -> dict[str, Any]:
        """Protocol, control and limits, for logs."""
        return {"protocol": self.protocol, "in_control": self.in_control, "pitch_limits_rad": self.pitch_limits_rad,
                "yaw_limits_rad": self.yaw_limits_rad}
