"""The mocked autopilot: a MAVLink vehicle (ArduPilot Copter or PX4 personality) on real sockets.

It runs in its own thread (:meth:`MockAutopilot.start`) or in the foreground (:meth:`run_forever`),
talks only through the sockets named in :attr:`MockConfig.listen`, and keeps simulated time that can
run ``speedup`` times faster than real time. Every rate, timeout and fault time is in simulated seconds.
Frames: local NED with origin at home; yaw from north, radians; gimbal angles relative to the body.
"""
from __future__ import annotations

import copy
import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

from app.mavlink._pymavlink import mav
from app.mavlink.gimbal_attitude import GimbalAttitude, body_relative_angles
from app.mavlink.geometry import body_to_ned_xy, euler_to_quaternion, rotation_to_quaternion, wrap_pi
from app.mavlink.modes import PX4_MAIN_AUTO, AutopilotKind
from control.camera_model import ned_from_body, rot_y, rot_z
from sim_replay.mock_autopilot.config import MockConfig
from sim_replay.mock_autopilot.dynamics import GimbalModel, MultirotorModel, VehicleState
from sim_replay.mock_autopilot.personality import (EXTERNAL, LAND, PX4_MANUAL_MODES, PX4_OBL_ACTIONS, RTL,
                                                   TAKEOFF, decode_param,
                                                   encode_param, personality)
from sim_replay.mock_autopilot.transport import FaultInjector, MockLink
from sim_replay.mock_autopilot.validation import (MAX_TAKEOFF_ALT_M, MIN_MESSAGE_INTERVAL_S, as_int, finite,
                                                  param_in_range)

log = logging.getLogger(__name__)

EARTH_RADIUS_M = 6378137.0
_FORCE_DISARM_MAGIC = 21196
_VELOCITY_IGNORE = (mav.POSITION_TARGET_TYPEMASK_VX_IGNORE | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
                    | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
_POSITION_IGNORE = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
                    | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE)
_SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
            | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mav.MAV_SYS_STATUS_SENSOR_GPS
            | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_SENSOR_BATTERY | mav.MAV_SYS_STATUS_PREARM_CHECK)
_POSITION_MODES = ("GUIDED", "LOITER", "POSHOLD", "BRAKE", "OFFBOARD", "POSCTL", "HOLD", "TAKEOFF")


@dataclass(frozen=True)
class ReceivedSetpoint:
    """One SET_POSITION_TARGET_LOCAL_NED as the mock understood it (velocities NED m/s)."""

    sim_time_s: float
    mode: str
    frame: int
    type_mask: int
    velocity_ned_m_s: tuple[float, float, float]
    yaw_rate_rad_s: float
    applied: bool
    source: tuple[int, int]


class SimClock:
    """Simulated time: real elapsed time multiplied by ``speedup``.

    A harness that must not fall behind the simulation (the closed-loop replay) can *pace* it: after
    :meth:`hold_at` the simulated time never passes the given instant; it waits there until the barrier is
    moved on, then continues from it (no jump). Unpaced, the clock free-runs as before.
    """

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self._base_real = time.monotonic()
        self._base_sim = 0.0
        self._barrier_s: float | None = None
        self._lock = threading.Lock()

    def now_s(self) -> float:
        """Simulated seconds since start."""
        with self._lock:
            return self._now_locked()

    def _now_locked(self) -> float:
        t = self._base_sim + (time.monotonic() - self._base_real) * self.speedup
        if self._barrier_s is not None and t >= self._barrier_s:
            # Re-base at the barrier so that time resumes from it when the barrier moves.
            self._base_sim, self._base_real = self._barrier_s, time.monotonic()
            return self._barrier_s
        return t

    def hold_at(self, sim_time_s: float | None) -> None:
        """Let simulated time run up to ``sim_time_s`` and wait there (``None``: free-running again)."""
        with self._lock:
            now = self._now_locked()
            self._base_sim, self._base_real = now, time.monotonic()
            self._barrier_s = None if sim_time_s is None else max(float(sim_time_s), now)


class MockAutopilot:
    """A simulated ArduPilot Copter or PX4 multirotor speaking MAVLink 2 on 127.0.0.1 sockets."""

    def __init__(self, cfg: MockConfig) -> None:
        self.cfg = cfg
        self.p = personality(cfg.personality)
        self.clock = SimClock(cfg.speedup)
        self.faults = FaultInjector(cfg.faults, cfg.speedup)
        lat, lon, alt = self.p.home
        self.home = (cfg.home_lat_deg if cfg.home_lat_deg is not None else lat,
                     cfg.home_lon_deg if cfg.home_lon_deg is not None else lon,
                     cfg.home_alt_amsl_m if cfg.home_alt_amsl_m is not None else alt)
        self.model = MultirotorModel(copy.deepcopy(cfg.dynamics), VehicleState())
        self.gimbal = GimbalModel(cfg.gimbal)
        self.mode = cfg.start_mode or (self.p.hold_mode if cfg.personality == "ardupilot" else "POSCTL")
        if self.mode not in self.p.simulated_modes:
            raise ValueError(f"mock autopilot: start_mode {self.mode!r} is not simulated for {cfg.personality}")
        self.armed = False
        self.gps_ok = True
        if cfg.start_armed_in_air_alt_m is not None:
            self.armed = True
            self.model.state.position_ned_m[2] = -float(cfg.start_armed_in_air_alt_m)
            self.model.state.on_ground = False
        self.setpoint_log: deque[ReceivedSetpoint] = deque(maxlen=20000)
        self.statustexts: deque[tuple[float, str]] = deque(maxlen=500)
        self.commands_seen: deque[tuple[float, int, int]] = deque(maxlen=2000)
        self.events: deque[tuple[float, str]] = deque(maxlen=1000)
        self.unsupported_messages = 0
        self.tick_errors = 0
        self.rejected_inputs = 0
        self._ext_velocity_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._ext_yaw_rate = 0.0
        self._ext_yaw_target: float | None = None
        self._ext_time: float | None = None
        self._offboard_signal_start: float | None = None
        self._offboard_last: float | None = None
        self._takeoff_alt_m: float | None = None
        self._gimbal_primary: tuple[int, int] | None = None
        self._pilot_change_done = False
        self._gps_lost_by_schedule = False
        self._params = self._initial_params()
        self._intervals: dict[str, float | None] = {}
        for name, rate in cfg.telemetry_rates_hz.items():
            self._intervals[name] = (1.0 / rate) if rate > 0 else None
        self._next_due: dict[str, float] = {}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_step_s = 0.0
        self._encoder = mav.MAVLink(None, srcSystem=cfg.system_id, srcComponent=cfg.component_id)
        self.links: list[MockLink] = []
        try:
            for url in cfg.listen:
                link = MockLink(url, cfg.system_id, cfg.component_id, self.faults, self.clock.now_s)
                if cfg.signing_key is not None:
                    link.setup_signing(cfg.signing_key, cfg.accept_unsigned)
                self.links.append(link)
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "MockAutopilot":
        """Run the simulation loop in a daemon thread; returns self."""
        self._thread = threading.Thread(target=self._loop, name=f"mock-{self.cfg.personality}", daemon=True)
        self._thread.start()
        return self

    def run_forever(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        """Run the loop in the calling thread until :meth:`stop` or ``should_stop()``."""
        try:
            while not self._stop.is_set() and not should_stop():
                self.tick()
                time.sleep(0.002)
        finally:
            self.close()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.tick()
            except Exception:  # keep the vehicle alive whatever a peer sends
                self.tick_errors += 1
                log.exception("mock autopilot: error in simulation loop")
            time.sleep(0.002)

    def stop(self) -> None:
        """Stop the loop and close the sockets."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self.close()

    def close(self) -> None:
        """Close all sockets."""
        for link in self.links:
            link.close()

    def __enter__(self) -> "MockAutopilot":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ inspection / manual faults
    def run_until(self, sim_time_s: float | None) -> None:
        """Pace the simulation: let it run (at ``speedup``) up to ``sim_time_s`` and wait there; ``None``
        lets it free-run. Used by the closed-loop replay so the vehicle never outruns the app's loop."""
        self.clock.hold_at(sim_time_s)

    @property
    def sim_time_s(self) -> float:
        """Simulated seconds since start."""
        return self.clock.now_s()

    def snapshot(self) -> tuple[str, bool, VehicleState]:
        """(mode, armed, copy of the vehicle state) taken atomically."""
        with self._lock:
            return self.mode, self.armed, copy.deepcopy(self.model.state)

    def gimbal_attitude(self) -> tuple[float, float]:
        """Gimbal (pitch, yaw) relative to the body, radians."""
        with self._lock:
            return self.gimbal.state.pitch_rad, self.gimbal.state.yaw_rad

    def setpoints_since(self, sim_time_s: float) -> list[ReceivedSetpoint]:
        """Setpoints received at or after a simulated time."""
        with self._lock:
            return [s for s in self.setpoint_log if s.sim_time_s >= sim_time_s]

    def pilot_set_mode(self, name: str) -> None:
        """Change mode as a pilot would with the RC mode switch (no command, no ACK)."""
        with self._lock:
            self._set_mode(name, source="pilot")

    def cut_link(self) -> None:
        """Drop every packet in both directions until :meth:`restore_link`."""
        self.faults.manual_cut = True

    def restore_link(self) -> None:
        """End a manual link cut."""
        self.faults.manual_cut = False

    def set_gps(self, ok: bool) -> None:
        """Lose (``False``) or restore (``True``) the GPS fix."""
        with self._lock:
            self._apply_gps(ok)

    # ------------------------------------------------------------------ main tick
    def tick(self) -> None:
        """Receive, simulate and transmit once (called by the loop every few milliseconds)."""
        with self._lock:
            for link in self.links:
                for msg in link.poll():
                    self._receive(msg, link)
            now = self.clock.now_s()
            self._scheduled_faults(now)
            self._update_behaviour(now)
            self.model.step(max(0.0, now - self._last_step_s), self.armed)
            self.gimbal.step(max(0.0, now - self._last_step_s))
            self._last_step_s = now
            self._after_step(now)
            self._telemetry(now)

    def _scheduled_faults(self, now: float) -> None:
        f = self.cfg.faults
        if f.pilot_mode_change_at_s is not None and not self._pilot_change_done and now >= f.pilot_mode_change_at_s:
            self._pilot_change_done = True
            self._set_mode(f.pilot_mode or self.p.pilot_mode, source="pilot")
        if f.gps_loss_at_s is not None and now >= f.gps_loss_at_s and not self._gps_lost_by_schedule:
            if f.gps_restore_at_s is None or now < f.gps_restore_at_s:
                self._gps_lost_by_schedule = True
                self._apply_gps(False)
        if self._gps_lost_by_schedule and f.gps_restore_at_s is not None and now >= f.gps_restore_at_s:
            self._gps_lost_by_schedule = False
            self._apply_gps(True)

    def _apply_gps(self, ok: bool) -> None:
        if ok == self.gps_ok:
            return
        self.gps_ok = ok
        self.events.append((self.clock.now_s(), "gps " + ("restored" if ok else "lost")))
        if not ok:
            self._statustext("GPS lost: position estimate invalid", mav.MAV_SEVERITY_CRITICAL)
            if self.mode in _POSITION_MODES and self.armed and not self.model.state.on_ground:
                self._set_mode(self.p.gps_loss_mode, source="failsafe")

    def _behaviour(self) -> str:
        return self.p.simulated_modes[self.mode]

    def _update_behaviour(self, now: float) -> None:
        b = self._behaviour()
        st = self.model.state
        vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        yaw_rate = 0.0
        if self.p.kind is AutopilotKind.PX4 and self.mode == "OFFBOARD":
            if self._offboard_last is None or now - self._offboard_last > self._param("COM_OF_LOSS_T"):
                action = PX4_OBL_ACTIONS.get(int(self._param("COM_OBL_RC_ACT")), "HOLD")
                if action in PX4_MANUAL_MODES and not self.cfg.manual_control:
                    action = "RTL"  # PX4's mode fallback: no manual control to fly the position mode
                self._statustext("Failsafe: offboard control lost", mav.MAV_SEVERITY_WARNING)
                self._set_mode(action, source="failsafe")
                b = self._behaviour()
        if b == EXTERNAL:
            if self._takeoff_alt_m is not None:
                vel = (0.0, 0.0, -self._takeoff_climb_m_s())
            elif self._ext_time is not None and now - self._ext_time <= self._command_timeout_s():
                vel = self._ext_velocity_ned
                yaw_rate = self._ext_yaw_rate
                if self._ext_yaw_target is not None:
                    yaw_rate = max(-1.0, min(1.0, 2.0 * wrap_pi(self._ext_yaw_target - st.yaw_rad)))
        elif b == TAKEOFF and self._takeoff_alt_m is not None:
            vel = (0.0, 0.0, -self._takeoff_climb_m_s())
        elif b == LAND:
            vel = (0.0, 0.0, self.model.cfg.land_speed_m_s)
        elif b == RTL:
            vel = self._rtl_velocity()
        self.model.set_target(vel, yaw_rate)

    def _rtl_velocity(self) -> tuple[float, float, float]:
        """Return: fly to home horizontally (at most 5 m/s, slowing within 10 m), then land (NED, m/s)."""
        n, e, _ = self.model.state.position_ned_m
        d = math.hypot(n, e)
        if d < 1.0:
            return (0.0, 0.0, self.model.cfg.land_speed_m_s)
        speed = min(5.0, 0.5 * d)
        return (-n / d * speed, -e / d * speed, 0.0)

    def _takeoff_climb_m_s(self) -> float:
        remaining = (self._takeoff_alt_m or 0.0) - self.model.state.altitude_m
        return max(0.3, min(self.model.cfg.takeoff_speed_m_s, 0.8 * remaining))

    def _command_timeout_s(self) -> float:
        if self.p.kind is AutopilotKind.ARDUPILOT:
            return self._param("GUID_TIMEOUT")
        return math.inf  # PX4 leaves OFFBOARD on COM_OF_LOSS_T instead (handled above)

    def _after_step(self, now: float) -> None:
        st = self.model.state
        if self._takeoff_alt_m is not None and st.altitude_m >= self._takeoff_alt_m - 0.05:
            self._takeoff_alt_m = None
            self.events.append((now, "takeoff complete"))
            if self.mode == "TAKEOFF":
                self._set_mode("HOLD", source="autopilot")
        if self._behaviour() == LAND and st.on_ground and self.armed:
            self.armed = False
            self.events.append((now, "landed, disarmed"))
            self._statustext("Landed: disarmed", mav.MAV_SEVERITY_INFO)

    # ------------------------------------------------------------------ receive / routing
    def _receive(self, msg: Any, link: MockLink) -> None:
        sysid, compid = self.cfg.system_id, self.cfg.component_id
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (sysid, compid):
            return
        tsys = getattr(msg, "target_system", 0)
        tcomp = getattr(msg, "target_component", 0)
        if len(self.links) > 1 and not (tsys == sysid and tcomp == compid):
            raw = bytes(msg.get_msgbuf())
            for other in self.links:
                if other is not link:
                    other.send_raw(raw)
        if tsys not in (0, sysid) or tcomp not in (0, compid):
            return
        handler = self._HANDLERS.get(msg.get_type())
        if handler is None:
            return
        try:
            handler(self, msg, link)
        except Exception:  # one bad message must not stop the others of this tick (counted: tests expect 0)
            self.tick_errors += 1
            log.exception("mock autopilot: error handling %s", msg.get_type())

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

    # ------------------------------------------------------------------ commands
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
        if sysid == -3:
            self._gimbal_primary = None
        elif sysid == -2:
            self._gimbal_primary = (msg.get_srcSystem(), msg.get_srcComponent())
        elif sysid >= 0:
            self._gimbal_primary = (sysid, compid)
        return mav.MAV_RESULT_ACCEPTED

    def _gimbal_allowed(self, msg: Any) -> bool:
        return self._gimbal_primary is None or self._gimbal_primary == (msg.get_srcSystem(), msg.get_srcComponent())

    def _gimbal_pitchyaw(self, pitch: float, yaw: float, pitch_rate: float, yaw_rate: float, flags: int) -> None:
        if math.isfinite(pitch) or math.isfinite(yaw):
            cur_p, cur_y = self.gimbal.state.pitch_rad, self.gimbal.state.yaw_rad
            if math.isfinite(yaw) and flags & mav.GIMBAL_MANAGER_FLAGS_YAW_LOCK:
                yaw = wrap_pi(yaw - self.model.state.yaw_rad)
            st = self.model.state
            if math.isfinite(pitch) and math.isfinite(yaw):
                # protocol angles (pitch from the horizon, yaw from the heading) -> this body-mounted gimbal's
                # angles at the vehicle's current attitude
                pitch, yaw = body_relative_angles(GimbalAttitude(0.0, pitch, yaw, "vehicle"), st.roll_rad, st.pitch_rad)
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

    # ------------------------------------------------------------------ modes
    def _set_mode(self, name: str, source: str) -> int:
        if name not in self.p.simulated_modes:
            self._statustext(f"Mode {name} not available", mav.MAV_SEVERITY_WARNING)
            return mav.MAV_RESULT_DENIED if name.startswith("UNKNOWN") else mav.MAV_RESULT_UNSUPPORTED
        if name == self.mode:
            return mav.MAV_RESULT_ACCEPTED
        now = self.clock.now_s()
        if source == "command" and not self.gps_ok and name in _POSITION_MODES:
            self._statustext(f"Mode change to {name} failed: requires position", mav.MAV_SEVERITY_WARNING)
            return mav.MAV_RESULT_FAILED
        if name == "OFFBOARD" and source == "command" and not self._offboard_signal_ok(now):
            self._statustext("Switching to Offboard is currently not available", mav.MAV_SEVERITY_CRITICAL)
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        old = self.mode
        self.mode = name
        self.events.append((now, f"mode {old} -> {name} ({source})"))
        if self._behaviour() != EXTERNAL:
            self._ext_time = None
        if name == "GUIDED":
            self._ext_time = None
        if self._behaviour() not in (EXTERNAL, TAKEOFF):
            self._takeoff_alt_m = None
        return mav.MAV_RESULT_ACCEPTED

    def _offboard_signal_ok(self, now: float) -> bool:
        """PX4: a setpoint stream (gaps <= 0.5 s) must have run for >= 1 s and still be running."""
        if self._offboard_last is None or self._offboard_signal_start is None:
            return False
        return now - self._offboard_last <= 0.5 and self._offboard_last - self._offboard_signal_start >= 1.0

    # ------------------------------------------------------------------ setpoints
    def _on_setpoint(self, msg: Any, link: MockLink) -> None:
        now = self.clock.now_s()
        mask = int(msg.type_mask)
        frame = int(msg.coordinate_frame)
        yaw = self.model.state.yaw_rad
        uses_velocity = not (mask & _VELOCITY_IGNORE) and (mask & _POSITION_IGNORE) == _POSITION_IGNORE
        if frame in self.p.body_frames:
            vn, ve = body_to_ned_xy(msg.vx, msg.vy, yaw)
        elif frame in self.p.local_frames:
            vn, ve = msg.vx, msg.vy
        else:
            uses_velocity = False  # e.g. MAV_FRAME_GLOBAL: silently ignored, as ArduPilot does
            vn, ve = msg.vx, msg.vy
        yaw_rate = 0.0 if mask & mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else float(msg.yaw_rate)
        yaw_target = None if mask & mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
        if uses_velocity and not finite(vn, ve, msg.vz, yaw_rate, 0.0 if yaw_target is None else yaw_target):
            # ArduPilot and PX4 ignore a setpoint with a non-finite field in use: it is logged, not applied
            uses_velocity = False
            self.rejected_inputs += 1
        if self.p.kind is AutopilotKind.PX4 and uses_velocity:
            if self._offboard_last is None or now - self._offboard_last > 0.5:
                self._offboard_signal_start = now
            self._offboard_last = now
        applied = uses_velocity and self._behaviour() == EXTERNAL and (
            self.armed or self.p.kind is AutopilotKind.PX4)
        if applied:
            self._ext_velocity_ned = (float(vn), float(ve), float(msg.vz))
            self._ext_yaw_rate = yaw_rate
            self._ext_yaw_target = yaw_target if frame in self.p.local_frames else None
            self._ext_time = now
        self.setpoint_log.append(ReceivedSetpoint(now, self.mode, frame, mask, (float(vn), float(ve), float(msg.vz)),
                                                  yaw_rate, applied, (msg.get_srcSystem(), msg.get_srcComponent())))

    # ------------------------------------------------------------------ parameters
    def _initial_params(self) -> dict[str, tuple[float, bool]]:
        if self.p.kind is AutopilotKind.ARDUPILOT:
            return {"GUID_TIMEOUT": (self.cfg.guid_timeout_s, False), "SYSID_THISMAV": (self.cfg.system_id, True),
                    "SYSID_MYGCS": (255.0, True), "FS_GCS_ENABLE": (0.0, True),
                    "WPNAV_SPEED_UP": (self.cfg.dynamics.takeoff_speed_m_s * 100.0, False)}
        return {"COM_OF_LOSS_T": (self.cfg.com_of_loss_t_s, False), "COM_OBL_RC_ACT": (self.cfg.com_obl_rc_act, True),
                "MIS_TAKEOFF_ALT": (self.cfg.dynamics.default_takeoff_alt_m, False),
                "MAV_SYS_ID": (self.cfg.system_id, True), "MPC_TKO_SPEED": (self.cfg.dynamics.takeoff_speed_m_s, False)}

    def _param(self, name: str) -> float:
        return float(self._params[name][0])

    def _param_value(self, name: str) -> Any:
        names = list(self._params)
        value, is_int = self._params[name]
        wire, ptype = encode_param(self.p.kind, value, is_int)
        return self._encoder.param_value_encode(name.encode(), wire, ptype, len(names), names.index(name))

    def _on_param_request_list(self, msg: Any, link: MockLink) -> None:
        for name in self._params:
            link.send(self._param_value(name))

    def _on_param_request_read(self, msg: Any, link: MockLink) -> None:
        names = list(self._params)
        name = msg.param_id if msg.param_index < 0 else (names[msg.param_index] if msg.param_index < len(names) else "")
        if name in self._params:
            link.send(self._param_value(name))

    def _on_param_set(self, msg: Any, link: MockLink) -> None:
        if msg.param_id in self._params:
            is_int = self._params[msg.param_id][1]
            value = decode_param(self.p.kind, msg.param_value, msg.param_type)
            if param_in_range(msg.param_id, value, is_int):
                self._params[msg.param_id] = (value, is_int)
            else:  # refused: the reply carries the unchanged value, as ArduPilot and PX4 do
                self.rejected_inputs += 1
                self._statustext(f"Param {msg.param_id} = {value!r} out of range", mav.MAV_SEVERITY_WARNING)
            link.send(self._param_value(msg.param_id))

    # ------------------------------------------------------------------ telemetry
    @staticmethod
    def _message_name(msg_id: int) -> str | None:
        cls = mav.mavlink_map.get(msg_id)
        return None if cls is None else cls.msgname

    def _statustext(self, text: str, severity: int) -> None:
        self.statustexts.append((self.clock.now_s(), text))
        self._broadcast(self._encoder.statustext_encode(severity, text.encode()[:50], 0, 0))

    def _broadcast(self, msg: Any) -> None:
        for link in self.links:
            link.send(msg)

    def _telemetry(self, now: float) -> None:
        for name, interval in self._intervals.items():
            if interval is None:
                continue
            due = self._next_due.get(name)
            if due is not None and now < due:
                continue
            self._next_due[name] = now + interval if due is None or now - due > interval else due + interval
            out = self._BUILDERS[name](self, now)
            if out is not None:
                self._broadcast(out)

    def _heartbeat(self, now: float) -> Any:
        status = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        return self._encoder.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, self.p.autopilot,
                                              self.p.base_mode(self.mode, self.armed), self.p.custom_mode(self.mode),
                                              status, 3)

    def _attitude(self, now: float) -> Any:
        s = self.model.state
        return self._encoder.attitude_encode(int(now * 1000), s.roll_rad, s.pitch_rad, s.yaw_rad, 0.0, 0.0,
                                             s.yaw_rate_rad_s)

    def _attitude_quaternion(self, now: float) -> Any:
        s = self.model.state
        q = euler_to_quaternion(s.roll_rad, s.pitch_rad, s.yaw_rad)
        return self._encoder.attitude_quaternion_encode(int(now * 1000), *q, 0.0, 0.0, s.yaw_rate_rad_s, [0.0] * 4)

    def _local_position(self, now: float) -> Any:
        s = self.model.state
        return self._encoder.local_position_ned_encode(int(now * 1000), *s.position_ned_m, *s.velocity_ned_m_s)

    def _lat_lon(self) -> tuple[float, float]:
        n, e, _ = self.model.state.position_ned_m
        lat0, lon0, _ = self.home
        lat = lat0 + math.degrees(n / EARTH_RADIUS_M)
        lon = lon0 + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
        return lat, lon

    def _global_position(self, now: float) -> Any:
        s = self.model.state
        lat, lon = self._lat_lon()
        hdg = int((math.degrees(s.yaw_rad) % 360.0) * 100)
        vn, ve, vd = s.velocity_ned_m_s
        return self._encoder.global_position_int_encode(
            int(now * 1000), int(lat * 1e7), int(lon * 1e7), int((self.home[2] + s.altitude_m) * 1000),
            int(s.altitude_m * 1000), int(vn * 100), int(ve * 100), int(vd * 100), hdg)

    def _home_position(self, now: float) -> Any:
        lat, lon, alt = self.home
        return self._encoder.home_position_encode(int(lat * 1e7), int(lon * 1e7), int(alt * 1000), 0.0, 0.0, 0.0,
                                                  [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(now * 1e6))

    def _sys_status(self, now: float) -> Any:
        health = _SENSORS if self.gps_ok else _SENSORS & ~(mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_PREARM_CHECK)
        return self._encoder.sys_status_encode(_SENSORS, _SENSORS, health, 250, 16000, 1200, 87, 0, 0, 0, 0, 0, 0)

    def _gps_raw(self, now: float) -> Any:
        lat, lon = self._lat_lon()
        fix, sats = (mav.GPS_FIX_TYPE_3D_FIX, 14) if self.gps_ok else (mav.GPS_FIX_TYPE_NO_FIX, 0)
        speed = math.hypot(*self.model.state.velocity_ned_m_s[:2])
        return self._encoder.gps_raw_int_encode(int(now * 1e6), fix, int(lat * 1e7), int(lon * 1e7),
                                                int((self.home[2] + self.model.state.altitude_m) * 1000), 80, 120,
                                                int(speed * 100), 0, sats)

    def _extended_sys_state(self, now: float) -> Any:
        s = self.model.state
        if s.on_ground:
            landed = mav.MAV_LANDED_STATE_ON_GROUND
        elif self._takeoff_alt_m is not None:
            landed = mav.MAV_LANDED_STATE_TAKEOFF
        elif self._behaviour() == LAND:
            landed = mav.MAV_LANDED_STATE_LANDING
        else:
            landed = mav.MAV_LANDED_STATE_IN_AIR
        return self._encoder.extended_sys_state_encode(mav.MAV_VTOL_STATE_UNDEFINED, landed)

    def _gimbal_device_attitude(self, now: float) -> Any:
        if self.cfg.gimbal.protocol != "v2":
            return None
        g = self.gimbal.state
        # The simulated gimbal is body-mounted (angles relative to the body). The protocol reports the attitude
        # with roll/pitch relative to the horizon and yaw relative to the heading (YAW_IN_VEHICLE_FRAME): the
        # camera's attitude in the heading-aligned frame, i.e. body roll/pitch then the gimbal's yaw/pitch (PX4).
        if self.p.kind is AutopilotKind.ARDUPILOT:
            # as ArduPilot 4.7's mounts do: the body-frame angles in q, whatever the flags say
            q = euler_to_quaternion(0.0, g.pitch_rad, g.yaw_rad)
        else:
            st = self.model.state
            q = rotation_to_quaternion(ned_from_body(st.roll_rad, st.pitch_rad, 0.0) @ rot_z(g.yaw_rad) @ rot_y(g.pitch_rad))
        flags = mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME | mav.GIMBAL_DEVICE_FLAGS_ROLL_LOCK | \
            mav.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
        return self._encoder.gimbal_device_attitude_status_encode(
            0, 0, int(now * 1000), flags, list(q), 0.0, g.pitch_rate_rad_s, g.yaw_rate_rad_s, 0,
            wrap_pi(g.yaw_rad + self.model.state.yaw_rad), float("nan"), 1)

    def _gimbal_manager_status(self, now: float) -> Any:
        if self.cfg.gimbal.protocol != "v2":
            return None
        ps, pc = self._gimbal_primary or (0, 0)
        return self._encoder.gimbal_manager_status_encode(int(now * 1000), 0, 1, ps, pc, 0, 0)

    def _gimbal_manager_information(self, now: float) -> Any:
        if self.cfg.gimbal.protocol != "v2":
            return None
        c = self.cfg.gimbal
        caps = (mav.GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_AXIS | mav.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_AXIS
                | mav.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_FOLLOW | mav.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_LOCK)
        return self._encoder.gimbal_manager_information_encode(int(now * 1000), caps, 1, 0.0, 0.0, c.pitch_min_rad,
                                                               c.pitch_max_rad, c.yaw_min_rad, c.yaw_max_rad)

    def _mount_status(self, now: float) -> Any:
        if self.cfg.gimbal.protocol != "legacy":
            return None
        g = self.gimbal.state
        return self._encoder.mount_status_encode(0, 0, int(math.degrees(g.pitch_rad) * 100), 0,
                                                 int(math.degrees(g.yaw_rad) * 100), mav.MAV_MOUNT_MODE_MAVLINK_TARGETING)

    def _autopilot_version(self, now: float) -> Any:
        caps = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)
        caps |= (mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if self.p.kind is AutopilotKind.PX4
                 else mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        return self._encoder.autopilot_version_encode(caps, self.p.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8,
                                                      [0] * 8, self.p.vendor_id, self.p.product_id,
                                                      0x5347_4C41_0000_0000 | self.cfg.system_id, [0] * 18)

    _BUILDERS: dict[str, Callable[["MockAutopilot", float], Any]] = {
        "HEARTBEAT": _heartbeat, "ATTITUDE": _attitude, "ATTITUDE_QUATERNION": _attitude_quaternion,
        "LOCAL_POSITION_NED": _local_position, "GLOBAL_POSITION_INT": _global_position,
        "HOME_POSITION": _home_position, "SYS_STATUS": _sys_status, "GPS_RAW_INT": _gps_raw,
        "EXTENDED_SYS_STATE": _extended_sys_state, "GIMBAL_DEVICE_ATTITUDE_STATUS": _gimbal_device_attitude,
        "GIMBAL_MANAGER_STATUS": _gimbal_manager_status, "GIMBAL_MANAGER_INFORMATION": _gimbal_manager_information,
        "MOUNT_STATUS": _mount_status, "AUTOPILOT_VERSION": _autopilot_version,
    }
    _COMMANDS: dict[int, Callable[["MockAutopilot", list[float], Any, MockLink], int]] = {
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
    _HANDLERS: dict[str, Callable[["MockAutopilot", Any, MockLink], None]] = {
        "COMMAND_LONG": _on_command_long, "COMMAND_INT": _on_command_int, "SET_MODE": _on_set_mode,
        "SET_POSITION_TARGET_LOCAL_NED": _on_setpoint, "GIMBAL_MANAGER_SET_PITCHYAW": _on_gimbal_set_pitchyaw,
        "PARAM_REQUEST_LIST": _on_param_request_list, "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
    }
