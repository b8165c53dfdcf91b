"""Follow controllers: target geometry, yaw rate, gimbal, forward/lateral speed and height.

Conventions: angles in radians; ``azimuth_rad`` is the target's horizontal angle in the image (right
positive), ``elevation_rad`` its vertical angle (down positive, camera frame y down). Speeds in the
body frame FRD in m/s; vertical speed down positive (NED). Yaw rate positive = turn right. Gimbal pitch
positive up, yaw positive right, relative to the body. Every controller takes ``dt_s`` (seconds since
its previous update) and a ``scale`` (0..1, soft start / coasting) that multiplies its output limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from control.boxes import BoxXYWH, xywh_to_cxcywh
from control.camera_model import CameraIntrinsics, camera_ray_ned, ground_intersection_ned
from control.config import ControlConfig
from control.pid import PidController, clamp
from control.telemetry import VehicleTelemetry


@dataclass(frozen=True)
class TargetGeometry:
    """Where the target is relative to the vehicle, from one (filtered) box.

    Attributes:
        azimuth_rad: horizontal angle of the box centre from the optical axis (rad, right positive).
        elevation_rad: vertical angle of the box centre from the optical axis (rad, down positive).
        bearing_body_rad: horizontal bearing of the target from the body x axis (rad, right positive).
        distance_m: estimated distance (m; horizontal for ground_plane), ``None`` when unavailable.
        forward_m, right_m: target offset in the yaw-aligned horizontal body frame (m), or ``None``.
        note: why the distance is unavailable (empty when it is).
        motion_forward_m, motion_right_m: the offset (m, the same axes) of the point whose motion stands for the
            target's ground motion (:class:`control.motion_estimates.TargetMotion`): for ``ground_plane`` where
            the ray through the box *centre* meets the ground (a box that grows or shrinks as the target turns
            or the tracker's confidence changes moves its bottom edge, not its centre), otherwise
            ``forward_m``, ``right_m``; ``None`` when unavailable.
    """

    azimuth_rad: float
    elevation_rad: float
    bearing_body_rad: float
    distance_m: float | None
    forward_m: float | None
    right_m: float | None
    note: str = ""
    motion_forward_m: float | None = None
    motion_right_m: float | None = None


class DistanceEstimator:
    """Distance to the target from the box size (against the size at engagement) or the ground plane.

    ``box_size``: ``d = desired_distance_m * s_ref / s`` with ``s = sqrt(w * h)`` (pixels) and ``s_ref``
    the size when follow engaged (the user engages at about the desired distance, so engaging causes
    no forward transient). ``ground_plane``: the ray through the box's bottom centre (the target's
    foot point) is intersected with flat ground ``height_agl_m`` below the camera; that nearest ground point is
    moved ``follow.ground_point_offset_m`` further along the line of sight (e.g. to the target's centre). The
    target's *motion* point (:attr:`TargetGeometry.motion_forward_m`) is where the ray through the box centre
    meets the ground: its offset from the foot point is nearly constant, so it moves as the target does, while the
    foot point also moves with every change of the box's height.
    """

    def __init__(self, config: ControlConfig) -> None:
        self.config = config
        self.reference_size_px: float | None = None

    def engage(self, box_xywh: BoxXYWH) -> None:
        """Record the box size (pixels) at engagement as the reference of ``box_size``."""
        self.reference_size_px = math.sqrt(box_xywh[2] * box_xywh[3])

    def estimate(self, box_xywh: BoxXYWH, intrinsics: CameraIntrinsics, telemetry: VehicleTelemetry) -> TargetGeometry:
        """Target geometry for ``box_xywh`` (pixels) seen with ``intrinsics`` from ``telemetry``."""
        cx, cy, w, h = xywh_to_cxcywh(box_xywh)
        az, el = intrinsics.pixel_to_angles(cx, cy)
        bearing = telemetry.gimbal_yaw_rad + az
        follow = self.config.follow
        if follow.distance_source == "ground_plane":
            foot = self._ground_offset(intrinsics, cx, box_xywh[1] + h, telemetry)
            if foot is None:
                return TargetGeometry(az, el, bearing, None, None, None,
                                      "ground_plane: target ray not below the horizon")
            forward, right = foot
            near = math.hypot(forward, right)
            if follow.ground_point_offset_m > 0.0 and near > 1e-6:  # from the nearest point to the chosen one
                stretch = (near + follow.ground_point_offset_m) / near
                forward, right = forward * stretch, right * stretch
            motion_f, motion_r = self._ground_offset(intrinsics, cx, cy, telemetry) or (None, None)
            return TargetGeometry(az, el, math.atan2(right, forward), math.hypot(forward, right), forward, right,
                                  motion_forward_m=motion_f, motion_right_m=motion_r)
        if self.reference_size_px is None:
            return TargetGeometry(az, el, bearing, None, None, None, "box_size: no reference size (not engaged)")
        distance = follow.desired_distance_m * self.reference_size_px / math.sqrt(w * h)
        forward, right = distance * math.cos(bearing), distance * math.sin(bearing)
        return TargetGeometry(az, el, bearing, distance, forward, right, motion_forward_m=forward, motion_right_m=right)


    def _ground_offset(self, intrinsics: CameraIntrinsics, u_px: float, v_px: float,
                       telemetry: VehicleTelemetry) -> tuple[float, float] | None:
        """``(forward, right)`` (m, yaw-aligned horizontal body frame) of the flat-ground point seen at pixel
        ``(u_px, v_px)``; ``None`` when its ray is not at least ``follow.min_ground_ray_rad`` below the horizon."""
        ray = camera_ray_ned(intrinsics, u_px, v_px, telemetry.roll_rad, telemetry.pitch_rad, telemetry.yaw_rad,
                             telemetry.gimbal_pitch_rad, telemetry.gimbal_yaw_rad)
        offset = ground_intersection_ned(ray, telemetry.height_agl_m, self.config.follow.min_ground_ray_rad)
        if offset is None:
            return None
        c, s = math.cos(telemetry.yaw_rad), math.sin(telemetry.yaw_rad)
        return offset[0] * c + offset[1] * s, -offset[0] * s + offset[1] * c


class YawRateController:
    """Yaw rate (rad/s) from the target's horizontal bearing relative to the body (rad): turn towards it.

    ``yaw_rate = PID(bearing)`` with deadband, slew limit ``yaw.max_accel_deg_s2`` and limit
    ``limits.max_yaw_rate_deg_s``.
    """

    def __init__(self, config: ControlConfig) -> None:
        y = config.yaw
        self.enabled = y.enabled and not (config.gimbal.yaw_enabled and not config.gimbal.vehicle_follows_gimbal_yaw)
        self.pid = PidController(y.pid, config.limits.max_yaw_rate_rad_s, deadband=y.deadband_rad,
                                 max_output_rate=y.max_accel_rad_s2)

    def reset(self) -> None:
        self.pid.reset()

    def update(self, bearing_body_rad: float, dt_s: float, scale: float = 1.0,
               feedforward_rad_s: float = 0.0) -> float:
        """Yaw rate (rad/s, positive right) for a target ``bearing_body_rad`` right of the nose, plus
        ``feedforward_rad_s`` (the line-of-sight rate share of ``yaw.target_motion_feedforward``); the sum is
        limited to the loop's limit times ``scale``."""
        if not self.enabled:
            return 0.0
        limit = self.pid.output_limit * scale
        return clamp(-self.pid.update(0.0, bearing_body_rad, dt_s, limit) + feedforward_rad_s, -limit, limit)


@dataclass(frozen=True)
class GimbalOutput:
    """Gimbal command: rates (rad/s) and the matching angle setpoints relative to the body (rad)."""

    pitch_rate_rad_s: float
    yaw_rate_rad_s: float
    pitch_rad: float
    yaw_rad: float


class GimbalController:
    """Gimbal pitch (and yaw) rate from the target's angular error in the image.

    ``pitch_rate = -PID(elevation)`` (target below centre -> pitch down), ``yaw_rate = PID(azimuth)``;
    rates limited to ``limits.gimbal_max_rate_deg_s`` and set to 0 when they would push past an angle
    limit; the angle setpoint is ``current + rate * dt`` clamped to the angle limits. When frames come slowly
    (``kp * dt > gimbal.max_gain_per_frame``) the rates are scaled down so the sampled loop stays damped.
    """

    def __init__(self, config: ControlConfig) -> None:
        g, lim = config.gimbal, config.limits
        self.config = config
        kwargs = dict(deadband=g.deadband_rad, max_output_rate=g.max_accel_rad_s2)
        self.pitch_pid = PidController(g.pid, lim.gimbal_max_rate_rad_s, **kwargs)
        self.yaw_pid = PidController(g.pid, lim.gimbal_max_rate_rad_s, **kwargs)
        self.pitch_range_rad = (math.radians(lim.gimbal_pitch_min_deg), math.radians(lim.gimbal_pitch_max_deg))
        self.yaw_range_rad = (math.radians(lim.gimbal_yaw_min_deg), math.radians(lim.gimbal_yaw_max_deg))

    def reset(self) -> None:
        self.pitch_pid.reset()
        self.yaw_pid.reset()

    def update(self, azimuth_rad: float, elevation_rad: float, gimbal_pitch_rad: float, gimbal_yaw_rad: float,
               dt_s: float, scale: float = 1.0, pitch_feedforward_rad_s: float = 0.0) -> GimbalOutput:
        """Rates and angle setpoints for the current gimbal angles (rad, relative to the body).
        ``pitch_feedforward_rad_s`` (rad/s, up positive: the ``gimbal.target_motion_feedforward`` share of the
        line-of-sight elevation rate) is added to the pitch PID's output; the sum is limited like the PID's."""
        g = self.config.gimbal
        pitch_rate = yaw_rate = 0.0
        # kp x dt above max_gain_per_frame: scale the output down (slow frames; see GimbalConfig)
        frame_gain = g.pid.kp * dt_s
        gain_scale = min(1.0, g.max_gain_per_frame / frame_gain) if frame_gain > 0.0 else 1.0
        if g.pitch_enabled:
            limit = self.pitch_pid.output_limit * scale
            pitch_rate = gain_scale * self.pitch_pid.update(0.0, elevation_rad, dt_s, limit)
            pitch_rate = clamp(pitch_rate + pitch_feedforward_rad_s, -limit, limit)
            pitch_rate = _stop_at_limit(pitch_rate, gimbal_pitch_rad, self.pitch_range_rad)
        if g.yaw_enabled:
            yaw_rate = -gain_scale * self.yaw_pid.update(0.0, azimuth_rad, dt_s, self.yaw_pid.output_limit * scale)
            yaw_rate = _stop_at_limit(yaw_rate, gimbal_yaw_rad, self.yaw_range_rad)
        return GimbalOutput(
            pitch_rate, yaw_rate,
            clamp(gimbal_pitch_rad + pitch_rate * dt_s, *self.pitch_range_rad),
            clamp(gimbal_yaw_rad + yaw_rate * dt_s, *self.yaw_range_rad),
        )


def _stop_at_limit(rate: float, angle: float, angle_range: tuple[float, float]) -> float:
    lo, hi = angle_range
    if (angle <= lo and rate < 0.0) or (angle >= hi and rate > 0.0):
        return 0.0
    return rate


class SpeedController:
    """Forward and lateral speed (m/s, body FRD) holding ``follow.desired_distance_m``.

    ``vx = PID(distance - desired) * max(0, cos(bearing))`` (no running forward at a target beside
    the vehicle); with ``follow.lateral_enabled`` also ``vy = PID(right offset)``. The norm of
    ``(vx, vy)`` is limited to ``follow.max_speed_m_s``; slew ``follow.max_accel_m_s2``.
    """

    def __init__(self, config: ControlConfig) -> None:
        f = config.follow
        self.config = config
        kwargs = dict(deadband=f.deadband_m, max_output_rate=f.max_accel_m_s2)
        self.forward_pid = PidController(f.forward_pid, f.max_speed_m_s, **kwargs)
        self.lateral_pid = PidController(f.lateral_pid, f.max_speed_m_s, **kwargs)

    def reset(self) -> None:
        self.forward_pid.reset()
        self.lateral_pid.reset()

    def update(self, geometry: TargetGeometry, dt_s: float, scale: float = 1.0,
               feedforward_m_s: tuple[float, float] = (0.0, 0.0),
               desired_distance_m: float | None = None,
               target_forward_m_s: float | None = None, speed_ratio: float = 1.0) -> tuple[float, float]:
        """``(vx_body_m_s, vy_body_m_s)``; ``(0, 0)`` when the distance is unknown. ``feedforward_m_s``
        ``(forward, right)`` (m/s) is added to the PID outputs (the right part only with lateral_enabled);
        ``desired_distance_m`` overrides the follow distance for this step (the soft engagement's ramp);
        ``target_forward_m_s`` is the target's estimated ground speed along the vehicle's forward axis (m/s), the
        reference of ``follow.approach_limit`` (None: no bound this step); ``speed_ratio`` is the autopilot's
        flown / commanded speed (:class:`control.motion_estimates.SpeedRatio`): the bound is on the flown speed."""
        if geometry.distance_m is None or geometry.right_m is None:
            self.reset()
            return 0.0, 0.0
        desired = self.config.follow.desired_distance_m if desired_distance_m is None else desired_distance_m
        limit = self.forward_pid.output_limit * scale
        cos_bearing = max(0.0, math.cos(geometry.bearing_body_rad))
        bound = None
        if target_forward_m_s is not None and self.config.follow.approach_limit and cos_bearing > 0.1:
            bound = self._approach_range(geometry.distance_m - desired, target_forward_m_s, feedforward_m_s[0],
                                         cos_bearing, speed_ratio)
        vx = -self.forward_pid.update(desired, geometry.distance_m, dt_s, limit, bound)
        vx *= cos_bearing
        vx += feedforward_m_s[0]
        vy = 0.0
        if self.config.follow.lateral_enabled:
            vy = -self.lateral_pid.update(0.0, geometry.right_m, dt_s, limit) + feedforward_m_s[1]
        speed = math.hypot(vx, vy)
        if speed > limit:  # the norm, not each component, is bounded by follow.max_speed_m_s
            vx, vy = vx * limit / speed, vy * limit / speed
        return vx, vy

    def approach_speed_m_s(self, error_m: float) -> float:
        """``follow.approach_limit``'s braking curve: the largest speed (m/s) relative to the target from which the
        vehicle still stops within ``|error_m|`` (m, less the deadband) with the acceleration limit, the jerk
        limiter's ramp and ``braking_lag_s`` of response lag."""
        f = self.config.follow
        a = f.max_accel_m_s2
        lag = f.braking_lag_s + (a / (2.0 * f.max_jerk_m_s3) if f.max_jerk_m_s3 > 0.0 else 0.0)
        room = max(0.0, abs(error_m) - f.deadband_m)
        return a * (math.sqrt(lag * lag + 2.0 * room / a) - lag)

    def _approach_range(self, error_m: float, target_forward_m_s: float, feedforward_m_s: float,
                        cos_bearing: float, speed_ratio: float) -> tuple[float, float]:
        """The forward PID's output range (its output is minus the speed) that keeps the flown speed relative to
        the target on the braking curve: too far (``error_m`` > 0) -> ``vx <= (target + curve) / ratio``; too
        close -> ``vx >= (target - curve) / ratio``."""
        curve = self.approach_speed_m_s(error_m)
        ratio = speed_ratio if speed_ratio > 0.0 and math.isfinite(speed_ratio) else 1.0
        if error_m > 0.0:
            return -((target_forward_m_s + curve) / ratio - feedforward_m_s) / cos_bearing, math.inf
        return -math.inf, (feedforward_m_s - (target_forward_m_s - curve) / ratio) / cos_bearing


class HeightController:
    """Vertical speed (m/s, down positive) holding ``height.desired_height_m`` above ground.

    ``climb = PID(desired - height)``, ``vz_down = -climb``; limit ``limits.max_vertical_speed_m_s``,
    slew ``height.max_accel_m_s2``.
    """

    def __init__(self, config: ControlConfig) -> None:
        h = config.height
        self.config = config
        self.pid = PidController(h.pid, config.limits.max_vertical_speed_m_s, deadband=h.deadband_m,
                                 max_output_rate=h.max_accel_m_s2)

    def reset(self) -> None:
        self.pid.reset()

    def update(self, height_agl_m: float, dt_s: float, scale: float = 1.0, offset_m: float = 0.0) -> float:
        """Down speed (m/s, NED convention: negative = climb) holding ``desired_height_m + offset_m`` (m)."""
        if not self.config.height.enabled:
            return 0.0
        desired = self.config.height.desired_height_m + offset_m
        climb = self.pid.update(desired, height_agl_m, dt_s, self.pid.output_limit * scale)
        return -climb
