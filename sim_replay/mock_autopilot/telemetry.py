"""Telemetry encoding of the mocked autopilot: one builder per streamed message (``_BUILDERS``: HEARTBEAT,
attitude, positions, home, SYS_STATUS, GPS, EXTENDED_SYS_STATE, gimbal v2 / legacy mount status,
AUTOPILOT_VERSION), sent at the configured rates in simulated time (HEARTBEAT also at least once per its interval of real
time, see :meth:`TelemetryEncoding._heartbeat_wall_due`), and STATUSTEXT.

Frames and units as on the wire: local NED (m, m/s) with origin at home, WGS84 degrees x 1e7, altitudes in mm,
yaw from north in radians, times in simulated ms / us since start.
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable

from app.mavlink.dialect import mav
from app.mavlink.geometry import euler_to_quaternion, rotation_to_quaternion, wrap_pi
from app.mavlink.modes import AutopilotKind
from control.camera_model import ned_from_body, rot_y, rot_z
from sim_replay.mock_autopilot.personality import LAND

EARTH_RADIUS_M = 6378137.0
_SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
            | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mav.MAV_SYS_STATUS_SENSOR_GPS
            | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_SENSOR_BATTERY | mav.MAV_SYS_STATUS_PREARM_CHECK)


class TelemetryEncoding:
    """The mock's telemetry: message builders, the rate scheduler and STATUSTEXT.

    Mixed into :class:`sim_replay.mock_autopilot.vehicle.MockAutopilot`: the methods read and change the
    vehicle's state (``cfg``, ``p``, ``clock``, ``model``, ``mode``, ``armed``, ...) set by its constructor.
    """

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
        wall = time.monotonic()
        for name, interval in self._intervals.items():
            if interval is None:
                continue
            due = self._next_due.get(name)
            if due is not None and now < due:
                if not self._heartbeat_wall_due(name, interval, wall):
                    continue
            else:
                self._next_due[name] = now + interval if due is None or now - due > interval else due + interval
            if name == "HEARTBEAT":
                self._last_heartbeat_wall_s = wall
            out = self._BUILDERS[name](self, now)
            if out is not None:
                self._broadcast(out)

    def _heartbeat_wall_due(self, name: str, interval_s: float, wall_s: float) -> bool:
        """HEARTBEAT is also due after ``interval_s`` of real time: it is the process's liveness signal, and a
        paced simulation (:meth:`SimClock.hold_at`) can stand still for seconds of real time while the app's
        loop works on a frame on a loaded host; the app judges the link by real time, as it must on a real
        autopilot. Free-running at ``speedup`` >= 1 the simulated schedule always comes first."""
        return name == "HEARTBEAT" and wall_s - self._last_heartbeat_wall_s >= interval_s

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
            int((s.altitude_m - self._home_altitude_error_m) * 1000), int(vn * 100), int(ve * 100), int(vd * 100), hdg)

    def _home_position(self, now: float) -> Any:
        lat, lon, alt = self.home
        noise = self.p.armed_home_altitude_noise_m
        # PX4 re-sends home with its estimator's altitude noise once armed; home's local z moves with it (z +
        # altitude stays the origin's altitude) and so does GLOBAL_POSITION_INT's relative_alt
        self._home_altitude_error_m = (max(-2.5 * noise, min(2.5 * noise, self._home_noise.gauss(0.0, noise)))
                                       if self.armed and noise > 0.0 else 0.0)
        err = self._home_altitude_error_m
        return self._encoder.home_position_encode(int(lat * 1e7), int(lon * 1e7), int((alt + err) * 1000), 0.0, 0.0,
                                                  -err, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(now * 1e6))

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

    _BUILDERS: dict[str, Callable[["TelemetryEncoding", float], Any]] = {
        "HEARTBEAT": _heartbeat, "ATTITUDE": _attitude, "ATTITUDE_QUATERNION": _attitude_quaternion,
        "LOCAL_POSITION_NED": _local_position, "GLOBAL_POSITION_INT": _global_position,
        "HOME_POSITION": _home_position, "SYS_STATUS": _sys_status, "GPS_RAW_INT": _gps_raw,
        "EXTENDED_SYS_STATE": _extended_sys_state, "GIMBAL_DEVICE_ATTITUDE_STATUS": _gimbal_device_attitude,
        "GIMBAL_MANAGER_STATUS": _gimbal_manager_status, "GIMBAL_MANAGER_INFORMATION": _gimbal_manager_information,
        "MOUNT_STATUS": _mount_status, "AUTOPILOT_VERSION": _autopilot_version,
    }
