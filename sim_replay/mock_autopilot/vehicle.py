"""The mocked autopilot: a MAVLink vehicle (ArduPilot Copter or PX4 personality) on real sockets.

It runs in its own thread (:meth:`MockAutopilot.start`) or in the foreground (:meth:`run_forever`),
talks only through the sockets named in :attr:`MockConfig.listen`, and keeps simulated time that can
run ``speedup`` times faster than real time. Every rate, timeout and fault time is in simulated seconds.
Frames: local NED with origin at home; yaw from north, radians; gimbal angles relative to the body.

This module holds the vehicle itself: its state, the simulation tick (scheduled faults, flight behaviour per
mode, failsafes), message routing, modes and the setpoint stream. The concerns around it live in their own
modules and are mixed into :class:`MockAutopilot`: simulated time (:mod:`.clock`), command handling
(:mod:`.commands`), parameters (:mod:`.parameters`) and telemetry encoding (:mod:`.telemetry`).
"""
from __future__ import annotations

import copy
import logging
import math
import random
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

from app.mavlink.dialect import mav
from app.mavlink.geometry import body_to_ned_xy, wrap_pi
from app.mavlink.modes import AutopilotKind
from sim_replay.mock_autopilot.clock import SimClock
from sim_replay.mock_autopilot.commands import CommandHandling
from sim_replay.mock_autopilot.config import MockConfig
from sim_replay.mock_autopilot.dynamics import GimbalModel, MultirotorModel, VehicleState
from sim_replay.mock_autopilot.parameters import ParameterTable
from sim_replay.mock_autopilot.personality import (EXTERNAL, LAND, PX4_MANUAL_MODES, PX4_OBL_ACTIONS, RTL,
                                                   TAKEOFF, personality)
from sim_replay.mock_autopilot.telemetry import TelemetryEncoding
from sim_replay.mock_autopilot.transport import FaultInjector, MockLink
from sim_replay.mock_autopilot.validation import finite

log = logging.getLogger(__name__)

_VELOCITY_IGNORE = (mav.POSITION_TARGET_TYPEMASK_VX_IGNORE | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
                    | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
_POSITION_IGNORE = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
                    | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE)
#: A tick later than this (simulated s) after the last is flown in steps of CONTROL_STEP_S, each with its own update of
#: the mock's behaviour (its flight modes' velocity targets); shorter ticks are one step.
LATE_TICK_S = 0.25
CONTROL_STEP_S = 0.02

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


class MockAutopilot(CommandHandling, ParameterTable, TelemetryEncoding):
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
        #: The altitude error (m) of the last HOME_POSITION sent (see ``Personality.armed_home_altitude_noise_m``).
        self._home_altitude_error_m = 0.0
        self._home_noise = random.Random(cfg.faults.seed + 7919)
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
        self._last_heartbeat_wall_s = -math.inf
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

    def neutralise_gimbal(self) -> None:
        """As PX4's navigator does 250 ms after leaving a mission, a landing or an RTL: take gimbal control, point the
        gimbal to neutral (level, straight ahead) and release control to nobody (0/0), after which PX4 denies every
        pitch/yaw command until a controller configures itself in control again."""
        with self._lock:
            self.gimbal.set_angles(0.0, 0.0)
            self._gimbal_primary = None
            self.events.append((self.clock.now_s(), "gimbal neutralised, control released"))

    def tick(self) -> None:
        """Receive, simulate and transmit once (called by the loop every few milliseconds)."""
        with self._lock:
            for link in self.links:
                for msg in link.poll():
                    self._receive(msg, link)
            now = self.clock.now_s()
            # The autopilot's own controllers run at their rate whatever the companion does: a tick that comes late
            # (a loaded host, times the speedup) is flown in steps of CONTROL_STEP_S, each with its own behaviour
            # update. One behaviour for the whole tick had kept a take-off's climb rate for seconds past the
            # take-off altitude (fly-matrix, 2 workers: PX4 settled in Hold 2-4 m above it). A tick of the usual
            # length stays one step (sub-stepping every tick changed the flights: the stabilised gimbal's
            # camera pitch jittered by up to 1 deg between frames).
            step_s = CONTROL_STEP_S if now - self._last_step_s > LATE_TICK_S else math.inf
            while True:
                t = min(now, self._last_step_s + step_s)
                self._scheduled_faults(t)
                self._update_behaviour(t)
                dt = max(0.0, t - self._last_step_s)
                self.model.step(dt, self.armed)
                self.gimbal.step(dt, self.model.state.roll_rad, self.model.state.pitch_rad)
                self._last_step_s = t
                self._after_step(t)
                if t >= now:
                    break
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

    _HANDLERS: dict[str, Callable[["MockAutopilot", Any, MockLink], None]] = {
        "COMMAND_LONG": CommandHandling._on_command_long, "COMMAND_INT": CommandHandling._on_command_int,
        "SET_MODE": CommandHandling._on_set_mode, "SET_POSITION_TARGET_LOCAL_NED": _on_setpoint,
        "GIMBAL_MANAGER_SET_PITCHYAW": CommandHandling._on_gimbal_set_pitchyaw,
        "PARAM_REQUEST_LIST": ParameterTable._on_param_request_list,
        "PARAM_REQUEST_READ": ParameterTable._on_param_request_read, "PARAM_SET": ParameterTable._on_param_set,
    }
