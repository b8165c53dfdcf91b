"""The telemetry snapshot the link keeps from the autopilot's messages.

Frames and units: attitude in radians (roll, pitch, yaw from north, clockwise positive); local
position/velocity NED in metres and m/s; global position in degrees and metres AMSL; relative altitude in
metres above home (up positive; ``height_above_home_m`` prefers the local position's); gimbal pitch/yaw in
radians relative to the vehicle body (from
GIMBAL_DEVICE_ATTITUDE_STATUS decoded per its flags, see :mod:`app.mavlink.gimbal_attitude`, and rotated into
the body with the latest attitude; ``gimbal_pitch_horizon_rad`` / ``gimbal_yaw_heading_rad`` keep the
reported pitch relative to the horizon and yaw relative to the heading). Every group
has the companion computer's receive time (``time.monotonic()`` seconds) in a ``*_time_s`` field,
``None`` until the first message of that group arrived.
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, fields, replace
from typing import Any

from app.mavlink.geometry import quaternion_to_euler
from app.mavlink.gimbal_attitude import GimbalAttitude, body_relative_angles, decode_attitude_status, horizon_angles
from app.mavlink.modes import AutopilotKind, decode_heartbeat

#: A HOME_POSITION this far (m, horizontally) from the last one is a new home (its height reference is taken).
HOME_MOVED_M = 1.0


def _within_m(lat0: float | None, lon0: float | None, lat1: float, lon1: float, distance_m: float) -> bool:
    """Whether two positions (degrees) lie within ``distance_m`` of each other horizontally (equirectangular)."""
    if lat0 is None or lon0 is None:
        return False
    north = math.radians(lat1 - lat0) * 6371000.0
    east = math.radians(lon1 - lon0) * 6371000.0 * math.cos(math.radians(lat0))
    return math.hypot(north, east) <= distance_m


LANDED_STATE_NAMES = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}


@dataclass(frozen=True)
class Telemetry:
    """Immutable snapshot of the vehicle's state as last reported (see module docstring for units)."""

    snapshot_time_s: float = 0.0
    autopilot: AutopilotKind | None = None
    vehicle_type: int | None = None
    mode: str = "UNKNOWN"
    custom_mode: int | None = None
    armed: bool = False
    system_status: int | None = None
    heartbeat_time_s: float | None = None
    roll_rad: float | None = None
    pitch_rad: float | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None
    attitude_time_s: float | None = None
    position_ned_m: tuple[float, float, float] | None = None
    velocity_ned_m_s: tuple[float, float, float] | None = None
    local_position_time_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    relative_alt_m: float | None = None
    heading_rad: float | None = None
    global_position_time_s: float | None = None
    home_lat_deg: float | None = None
    home_lon_deg: float | None = None
    home_alt_amsl_m: float | None = None
    home_down_m: float | None = None
    home_time_s: float | None = None
    landed_state: int | None = None
    extended_state_time_s: float | None = None
    gps_fix_type: int | None = None
    gps_satellites: int | None = None
    gps_time_s: float | None = None
    sensors_health: int | None = None
    battery_remaining_pct: int | None = None
    sys_status_time_s: float | None = None
    gimbal_pitch_rad: float | None = None
    gimbal_yaw_rad: float | None = None
    gimbal_roll_horizon_rad: float | None = None
    gimbal_pitch_horizon_rad: float | None = None
    gimbal_yaw_heading_rad: float | None = None
    gimbal_yaw_frame: str | None = None
    gimbal_source: str | None = None
    gimbal_time_s: float | None = None
    flight_sw_version: int | None = None

    @property
    def heartbeat_age_s(self) -> float:
        """Seconds between the last autopilot HEARTBEAT and this snapshot (``inf`` if none yet)."""
        if self.heartbeat_time_s is None:
            return math.inf
        return max(0.0, self.snapshot_time_s - self.heartbeat_time_s)

    @property
    def height_above_home_m(self) -> float | None:
        """Height above home (m, up positive): home's local down (HOME_POSITION.z) less the local position's down
        where both are known, else GLOBAL_POSITION_INT's ``relative_alt_m``, else the local position's up (None
        without any of them).

        The local position is the estimator's smooth one; PX4 SIH's relative_alt steps by up to 1.6 m between
        messages (46 of the 600 frames of a flight) while its local z moves by centimetres: at 25 m and 45 deg of
        depression every step moved the target 18 px in the image and the ground-plane distance by 6 %. Home's
        down is the one it had when the vehicle armed (see :func:`update_telemetry`): PX4 re-sends it with the
        same noise while armed."""
        pos = self.position_ned_m
        if pos is not None and self.home_down_m is not None:
            return self.home_down_m - pos[2]
        if self.relative_alt_m is not None:
            return self.relative_alt_m
        return -pos[2] if pos is not None else None

    @property
    def landed_state_name(self) -> str:
        """MAV_LANDED_STATE name, ``UNKNOWN`` before the first EXTENDED_SYS_STATE."""
        return "UNKNOWN" if self.landed_state is None else LANDED_STATE_NAMES.get(self.landed_state, "UNKNOWN")


#: Fields that must be finite for a message to be used (a NaN or infinite attitude, position or gimbal
#: quaternion is dropped as a whole, like an autopilot drops a non-finite setpoint; the previous values stay).
_FINITE_FIELDS = {"ATTITUDE": ("roll", "pitch", "yaw", "yawspeed"),
                  "ATTITUDE_QUATERNION": ("q1", "q2", "q3", "q4", "yawspeed"),
                  "LOCAL_POSITION_NED": ("x", "y", "z", "vx", "vy", "vz"),
                  "GIMBAL_DEVICE_ATTITUDE_STATUS": ("q",)}


def _finite_fields(msg: Any, names: tuple[str, ...]) -> bool:
    for name in names:
        value = getattr(msg, name)
        values = value if isinstance(value, (list, tuple)) else (value,)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            return False
    return True


def update_telemetry(t: Telemetry, msg: Any, now_s: float | None = None) -> Telemetry | None:
    """A new snapshot with ``msg`` (from the autopilot) applied, or ``None`` if the message is not telemetry
    (or carries a non-finite value in a field that is used, see ``_FINITE_FIELDS``)."""
    now = time.monotonic() if now_s is None else now_s
    kind = msg.get_type()
    if kind in _FINITE_FIELDS and not _finite_fields(msg, _FINITE_FIELDS[kind]):
        return None
    if kind == "HEARTBEAT":
        hb = decode_heartbeat(msg)
        return replace(t, autopilot=hb.kind, vehicle_type=hb.vehicle_type, mode=hb.mode, custom_mode=hb.custom_mode,
                       armed=hb.armed, system_status=hb.system_status, heartbeat_time_s=now)
    if kind == "ATTITUDE":
        return _with_body_gimbal(replace(t, roll_rad=msg.roll, pitch_rad=msg.pitch, yaw_rad=msg.yaw,
                                         yaw_rate_rad_s=msg.yawspeed, attitude_time_s=now))
    if kind == "ATTITUDE_QUATERNION" and (t.attitude_time_s is None or now - t.attitude_time_s > 0.5):
        roll, pitch, yaw = quaternion_to_euler((msg.q1, msg.q2, msg.q3, msg.q4))
        return _with_body_gimbal(replace(t, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, yaw_rate_rad_s=msg.yawspeed,
                                         attitude_time_s=now))
    if kind == "LOCAL_POSITION_NED":
        return replace(t, position_ned_m=(msg.x, msg.y, msg.z), velocity_ned_m_s=(msg.vx, msg.vy, msg.vz),
                       local_position_time_s=now)
    if kind == "GLOBAL_POSITION_INT":
        heading = None if msg.hdg == 65535 else math.radians(msg.hdg / 100.0)
        return replace(t, lat_deg=msg.lat / 1e7, lon_deg=msg.lon / 1e7, alt_amsl_m=msg.alt / 1000.0,
                       relative_alt_m=msg.relative_alt / 1000.0, heading_rad=heading, global_position_time_s=now)
    if kind == "HOME_POSITION":
        # z: home's down in the local frame (NaN from ArduPilot while it has no origin)
        home_down = float(msg.z) if math.isfinite(msg.z) else None
        home_alt = msg.altitude / 1000.0
        lat, lon = msg.latitude / 1e7, msg.longitude / 1e7
        if t.armed and _within_m(t.home_lat_deg, t.home_lon_deg, lat, lon, HOME_MOVED_M):
            # Armed, and home has not moved: keep its height. PX4 re-sends home's altitude (and its local z with it)
            # with the estimator's altitude noise once armed: +-1 m every 2 s on SIH, which stepped the height above
            # home, the synthetic camera and the ground-plane distance with it.
            if home_down is not None and t.home_down_m is not None:
                home_down = t.home_down_m
            if t.home_alt_amsl_m is not None:
                home_alt = t.home_alt_amsl_m
        return replace(t, home_lat_deg=lat, home_lon_deg=lon,
                       home_alt_amsl_m=home_alt, home_down_m=home_down, home_time_s=now)
    if kind == "EXTENDED_SYS_STATE":
        return replace(t, landed_state=msg.landed_state, extended_state_time_s=now)
    if kind == "GPS_RAW_INT":
        return replace(t, gps_fix_type=msg.fix_type, gps_satellites=msg.satellites_visible, gps_time_s=now)
    if kind == "SYS_STATUS":
        return replace(t, sensors_health=msg.onboard_control_sensors_health,
                       battery_remaining_pct=msg.battery_remaining, sys_status_time_s=now)
    if kind == "GIMBAL_DEVICE_ATTITUDE_STATUS":
        if t.autopilot is AutopilotKind.ARDUPILOT:
            # ArduPilot 4.7 mounts put body-frame angles in q (servo demands; Siyi its own angles) whatever the
            # flags say: measured on SITL, where decoding them per the flags made the camera lean opposite to
            # the vehicle. The body-frame angles are turned into the protocol's frame with the vehicle's attitude.
            roll_b, pitch_b, yaw_b = quaternion_to_euler(list(msg.q))
            if not all(math.isfinite(v) for v in (pitch_b, yaw_b)):
                return None
            ph, yh = horizon_angles(pitch_b, yaw_b, t.roll_rad or 0.0, t.pitch_rad or 0.0)
            att = GimbalAttitude(0.0, ph, yh, "body")
        else:
            att = decode_attitude_status(list(msg.q), int(msg.flags), t.yaw_rad)
        if att is None:  # earth-frame yaw before the vehicle's yaw is known, or a NaN quaternion
            return None
        return _with_body_gimbal(replace(t, gimbal_roll_horizon_rad=att.roll_rad, gimbal_pitch_horizon_rad=att.pitch_rad,
                                         gimbal_yaw_heading_rad=att.yaw_heading_rad, gimbal_yaw_frame=att.yaw_frame,
                                         gimbal_source="v2", gimbal_time_s=now))
    if kind == "MOUNT_STATUS" and (t.gimbal_source != "v2" or t.gimbal_time_s is None or now - t.gimbal_time_s > 1.0):
        return replace(t, gimbal_pitch_rad=math.radians(msg.pointing_a / 100.0),
                       gimbal_yaw_rad=math.radians(msg.pointing_c / 100.0), gimbal_source="mount", gimbal_time_s=now)
    if kind == "AUTOPILOT_VERSION":
        return replace(t, flight_sw_version=msg.flight_sw_version)
    return None


def _with_body_gimbal(t: Telemetry) -> Telemetry:
    """``t`` with the body-relative gimbal angles recomputed from the decoded v2 gimbal attitude and the latest
    vehicle attitude (unchanged when either is missing, or the gimbal source is the legacy MOUNT_STATUS)."""
    if t.gimbal_source != "v2" or t.gimbal_pitch_horizon_rad is None or t.gimbal_yaw_heading_rad is None:
        return t
    att = GimbalAttitude(t.gimbal_roll_horizon_rad or 0.0, t.gimbal_pitch_horizon_rad, t.gimbal_yaw_heading_rad,
                         t.gimbal_yaw_frame or "vehicle")
    pitch, yaw = body_relative_angles(att, t.roll_rad or 0.0, t.pitch_rad or 0.0)
    return replace(t, gimbal_pitch_rad=pitch, gimbal_yaw_rad=yaw)


#: The snapshot fields that describe where the vehicle and its camera were (attitude, position, velocity, gimbal):
#: :meth:`TelemetryHistory.at` takes these from the moment asked for and every other field (mode, arming, heartbeat,
#: home, health) from the latest snapshot.
POSE_FIELDS: tuple[str, ...] = (
    "roll_rad", "pitch_rad", "yaw_rad", "yaw_rate_rad_s", "attitude_time_s",
    "position_ned_m", "velocity_ned_m_s", "local_position_time_s",
    "lat_deg", "lon_deg", "alt_amsl_m", "relative_alt_m", "heading_rad", "global_position_time_s",
    "gimbal_pitch_rad", "gimbal_yaw_rad", "gimbal_roll_horizon_rad", "gimbal_pitch_horizon_rad",
    "gimbal_yaw_heading_rad", "gimbal_yaw_frame", "gimbal_source", "gimbal_time_s",
)
assert set(POSE_FIELDS) <= {f.name for f in fields(Telemetry)}


class TelemetryHistory:
    """The snapshots of the last ``span_s`` seconds (receive times, ``time.monotonic()`` seconds), so that a camera
    frame is paired with the vehicle's pose when it was captured, not when the tracker has finished with it.

    A camera fixed to the body pitches with the vehicle at up to 20-40 deg/s while it accelerates; the 60-100 ms a
    frame spends in the tracker then put the target 1-4 deg off where the latest attitude says it is (about 1-3 m of
    ground distance at 25 m height and 45 deg depression), every time the vehicle changed its tilt. Not thread-safe:
    the link calls it under its state lock.
    """

    def __init__(self, span_s: float = 2.0) -> None:
        if not span_s > 0.0:
            raise ValueError(f"TelemetryHistory needs span_s > 0, got {span_s!r}")
        self.span_s = float(span_s)
        self._entries: deque[tuple[float, Telemetry]] = deque()

    def add(self, time_s: float, snapshot: Telemetry) -> None:
        """Keep ``snapshot``, received at ``time_s``; drop those older than ``span_s`` before it."""
        self._entries.append((time_s, snapshot))
        while self._entries and self._entries[0][0] < time_s - self.span_s:
            self._entries.popleft()

    def at(self, time_s: float, latest: Telemetry) -> Telemetry:
        """``latest`` with its pose fields (:data:`POSE_FIELDS`) as they were at ``time_s``: from the last snapshot
        received at or before it. Before the oldest snapshot kept, the oldest one's; with none kept, ``latest``
        unchanged."""
        past = None
        for received_s, snapshot in reversed(self._entries):
            past = snapshot
            if received_s <= time_s:
                break
        if past is None or past is latest:
            return latest
        return replace(latest, **{name: getattr(past, name) for name in POSE_FIELDS})
