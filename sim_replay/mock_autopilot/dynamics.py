"""Multirotor and gimbal models of the mock autopilot.

Frames: local NED with the origin at home (z = 0 is the ground, altitude is -z); velocities in m/s NED;
yaw in radians from north, clockwise positive. Gimbal angles are relative to the vehicle body, radians.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from app.mavlink.geometry import ned_to_body_xy, wrap_pi
from sim_replay.mock_autopilot.config import DynamicsConfig, GimbalModelConfig

GRAVITY_M_S2 = 9.80665


def _clamp(value: float, low: float, high: float) -> float:
    return max(low, min(high, value))


@dataclass
class VehicleState:
    """Kinematic state in local NED (metres, m/s, radians)."""

    position_ned_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    velocity_ned_m_s: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    on_ground: bool = True

    @property
    def altitude_m(self) -> float:
        """Height above home in metres (up positive)."""
        return -self.position_ned_m[2]


class MultirotorModel:
    """Horizontal velocity tracking (first-order, shaped or PI: see :class:`DynamicsConfig`), first-order vertical
    velocity and yaw-rate lags, and ground contact.

    ``step`` moves toward ``target_velocity_ned_m_s`` / ``target_yaw_rate_rad_s``; when ``armed`` is
    False the vehicle cannot leave the ground. Roll and pitch are the tilt that would produce the
    horizontal acceleration (small-angle multirotor approximation).
    """

    def __init__(self, cfg: DynamicsConfig, state: VehicleState | None = None) -> None:
        self.cfg = cfg
        self.state = state or VehicleState()
        self.target_velocity_ned_m_s = [0.0, 0.0, 0.0]
        self.target_yaw_rate_rad_s = 0.0
        #: ``shaped``: the kinematic path's horizontal velocity (m/s) and acceleration (m/s^2), north and east.
        self.path_velocity_ne_m_s = [0.0, 0.0]
        self.path_accel_ne_m_s2 = [0.0, 0.0]
        #: ``pi``: the velocity error's integral term and the airframe's thrust acceleration (m/s^2, north, east).
        self.integral_accel_ne_m_s2 = [0.0, 0.0]
        self.thrust_accel_ne_m_s2 = [0.0, 0.0]
        #: ``pi``: the vehicle's horizontal acceleration at the last step (m/s^2, north, east), the D term's input.
        self.accel_ne_m_s2 = [0.0, 0.0]

    def set_target(self, velocity_ned_m_s: tuple[float, float, float], yaw_rate_rad_s: float) -> None:
        """Set the velocity (NED, m/s) and yaw rate (rad/s) to track; clamped to the airframe limits."""
        vn, ve, vd = velocity_ned_m_s
        h = math.hypot(vn, ve)
        if h > self.cfg.max_horizontal_speed_m_s:
            scale = self.cfg.max_horizontal_speed_m_s / h
            vn, ve = vn * scale, ve * scale
        vd = _clamp(vd, -self.cfg.max_vertical_speed_m_s, self.cfg.max_vertical_speed_m_s)
        self.target_velocity_ned_m_s = [vn, ve, vd]
        self.target_yaw_rate_rad_s = _clamp(yaw_rate_rad_s, -self.cfg.max_yaw_rate_rad_s, self.cfg.max_yaw_rate_rad_s)

    def step(self, dt_s: float, armed: bool) -> None:
        """Advance the model by ``dt_s`` simulated seconds (sub-stepped at most 20 ms)."""
        while dt_s > 1e-9:
            h = min(dt_s, 0.02)
            self._substep(h, armed)
            dt_s -= h

    def _substep(self, dt: float, armed: bool) -> None:
        s, c = self.state, self.cfg
        v = s.velocity_ned_m_s
        tv = list(self.target_velocity_ned_m_s)
        if c.velocity_model == "first_order":
            tv[0] *= c.steady_speed_ratio
            tv[1] *= c.steady_speed_ratio
        if not armed:
            tv = [0.0, 0.0, max(tv[2], 0.0)]
        tau_v = max(c.vertical_velocity_time_constant_s, dt)
        if c.velocity_model == "shaped":
            an, ae = self._shaped_accel(tv, dt, armed)
        elif c.velocity_model == "pi":
            an, ae = self._pi_accel(tv, dt, armed)
        else:
            tau = c.velocity_time_constant_s
            if c.braking_time_constant_s is not None and math.hypot(tv[0], tv[1]) < math.hypot(v[0], v[1]):
                tau = c.braking_time_constant_s  # slowing down: autopilots brake at their own rate
            tau = max(tau, dt)
            an, ae = ((tv[i] - v[i]) / tau for i in range(2))
            ah = math.hypot(an, ae)
            if ah > c.max_horizontal_accel_m_s2:
                an, ae = an * c.max_horizontal_accel_m_s2 / ah, ae * c.max_horizontal_accel_m_s2 / ah
        ad = (tv[2] - v[2]) / tau_v
        ad = _clamp(ad, -c.max_vertical_accel_m_s2, c.max_vertical_accel_m_s2)
        v[0] += an * dt
        v[1] += ae * dt
        v[2] += ad * dt
        tau_yaw = max(c.yaw_rate_time_constant_s, dt)
        target_rate = self.target_yaw_rate_rad_s if armed and not s.on_ground else 0.0
        s.yaw_rate_rad_s += (target_rate - s.yaw_rate_rad_s) * dt / tau_yaw
        s.yaw_rad = wrap_pi(s.yaw_rad + s.yaw_rate_rad_s * dt)
        for i in range(3):
            s.position_ned_m[i] += v[i] * dt
        if s.position_ned_m[2] >= 0.0:  # ground contact
            s.position_ned_m[2] = 0.0
            if v[2] > 0.0:
                v[2] = 0.0
            s.on_ground = True
        elif s.position_ned_m[2] < -0.05:
            s.on_ground = False
        if s.on_ground and (not armed or v[2] >= 0.0):
            v[0] = v[1] = 0.0
            s.yaw_rate_rad_s = 0.0
            an = ae = 0.0
            self.path_velocity_ne_m_s = [0.0, 0.0]
            self.path_accel_ne_m_s2 = [0.0, 0.0]
            self.integral_accel_ne_m_s2 = [0.0, 0.0]
            self.thrust_accel_ne_m_s2 = [0.0, 0.0]
            self.accel_ne_m_s2 = [0.0, 0.0]
        # tilt = the thrust direction that gives the acceleration plus the drag at the current velocity; climbing
        # against a vertical drag takes more vertical thrust, so the same horizontal force comes with less tilt
        fwd, right = ned_to_body_xy(an + c.drag_per_s * v[0], ae + c.drag_per_s * v[1], s.yaw_rad)
        up = max(0.5 * GRAVITY_M_S2, GRAVITY_M_S2 - c.vertical_drag_per_s * v[2])
        s.pitch_rad = -math.atan2(fwd, up)
        s.roll_rad = math.atan2(right, up)

    def _shaped_accel(self, target: list[float], dt: float, armed: bool) -> tuple[float, float]:
        """Advance the shaped model's path toward the horizontal ``target`` (NED m/s) by ``dt`` s and return the
        vehicle's acceleration (m/s^2, north, east) following it."""
        c = self.cfg
        a_max, jerk = c.max_horizontal_accel_m_s2, c.velocity_shaping_jerk_m_s3
        pv, pa = self.path_velocity_ne_m_s, self.path_accel_ne_m_s2
        err = (target[0] - pv[0], target[1] - pv[1])
        size = math.hypot(*err)
        want = 0.0
        if size > 1e-9 and jerk > 0.0 and a_max > 0.0:
            gain = jerk / a_max  # 1/s: the linear region's time constant is a_max / jerk
            linear = jerk / (gain * gain)  # m/s of error where the linear and square-root laws meet
            want = size * gain if size <= linear else math.sqrt(2.0 * jerk * (size - linear / 2.0))
            want = min(want, a_max, size / dt)  # never past the command within one step
        wanted = (err[0] / size * want, err[1] / size * want) if size > 1e-9 else (0.0, 0.0)
        change = (wanted[0] - pa[0], wanted[1] - pa[1])
        step = math.hypot(*change)
        if jerk > 0.0 and step > jerk * dt:
            change = (change[0] * jerk * dt / step, change[1] * jerk * dt / step)
        for i in range(2):
            pa[i] += change[i]
            pv[i] += pa[i] * dt
        if not armed:
            pv[0] = pv[1] = pa[0] = pa[1] = 0.0
        tau = max(c.velocity_time_constant_s, dt)
        v = self.state.velocity_ned_m_s
        return (pv[0] - v[0]) / tau, (pv[1] - v[1]) / tau  # the airframe tilts into the path's acceleration late

    def _pi_accel(self, target: list[float], dt: float, armed: bool) -> tuple[float, float]:
        """Advance the ``pi`` model's velocity loop toward the horizontal ``target`` (NED m/s) by ``dt`` s and
        return the vehicle's acceleration (m/s^2, north, east): thrust less drag."""
        c = self.cfg
        v = self.state.velocity_ned_m_s
        integral, thrust, accel = self.integral_accel_ne_m_s2, self.thrust_accel_ne_m_s2, self.accel_ne_m_s2
        if not armed:
            integral[0] = integral[1] = thrust[0] = thrust[1] = accel[0] = accel[1] = 0.0
            return 0.0, 0.0
        err = (target[0] - v[0], target[1] - v[1])
        want = [c.velocity_p_gain_per_s * err[i] + integral[i] - c.velocity_d_gain_s * accel[i] for i in range(2)]
        size = math.hypot(*want)
        if size > c.max_horizontal_accel_m_s2:  # the tilt limit; the integral stops growing against it
            want = [w * c.max_horizontal_accel_m_s2 / size for w in want]
        else:
            for i in range(2):
                integral[i] += c.velocity_i_gain_per_s2 * err[i] * dt
        tau = max(c.velocity_time_constant_s, dt)
        for i in range(2):
            thrust[i] += (want[i] - thrust[i]) * dt / tau
            accel[i] = thrust[i] - c.drag_per_s * v[i]
        return accel[0], accel[1]


@dataclass
class GimbalState:
    """Gimbal attitude relative to the vehicle body (radians) and its current rates (rad/s)."""

    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    pitch_rate_rad_s: float = 0.0
    yaw_rate_rad_s: float = 0.0


class GimbalModel:
    """Two-axis gimbal: follows an angle target or a rate target, with rate and angle limits.

    The state is the servo position relative to the body. With ``cfg.stabilised`` (the default, as ArduPilot's
    servo mount and self-stabilising gimbals) the pitch target is relative to the horizon: each step the servo
    is driven to that pitch minus the vehicle's lean about the gimbal's pitch axis (ArduPilot's
    ``AP_Mount_Servo::update_angle_outputs``: roll and pitch rotated by the gimbal's yaw), so the camera holds
    its pitch while the vehicle tilts to accelerate or brake. Yaw is body-relative in both kinds."""

    def __init__(self, cfg: GimbalModelConfig) -> None:
        self.cfg = cfg
        self.state = GimbalState()
        self._angle_target: tuple[float, float] | None = (0.0, 0.0)  # (pitch, yaw); pitch horizon-frame if stabilised
        self._rate_target: tuple[float, float] = (0.0, 0.0)
        self._lean_pitch_rad = 0.0  # the vehicle's lean about the gimbal's pitch axis at the last step
        self._rate_pitch_rad: float | None = None  # stabilised rate mode: the integrated horizon-frame pitch

    @property
    def horizon_pitch_rad(self) -> float:
        """The camera's pitch relative to the horizon now (servo angle plus the vehicle's lean; a body-fixed servo:
        its angle), radians."""
        return self.state.pitch_rad + self._lean_pitch_rad

    def set_angles(self, pitch_rad: float, yaw_rad: float) -> None:
        """Point at ``pitch_rad`` (relative to the horizon when stabilised, else to the body) and body-relative
        ``yaw_rad``; clamped to the gimbal's limits."""
        self._rate_pitch_rad = None
        self._angle_target = (_clamp(pitch_rad, self.cfg.pitch_min_rad, self.cfg.pitch_max_rad),
                              _clamp(wrap_pi(yaw_rad), self.cfg.yaw_min_rad, self.cfg.yaw_max_rad))

    def set_rates(self, pitch_rate_rad_s: float, yaw_rate_rad_s: float) -> None:
        """Move at the given rates (clamped to the rate limit; pitch horizon-frame when stabilised) until the
        next command."""
        lim = self.cfg.max_rate_rad_s
        if self.cfg.stabilised and self._rate_pitch_rad is None:
            self._rate_pitch_rad = self.horizon_pitch_rad
        self._angle_target = None
        self._rate_target = (_clamp(pitch_rate_rad_s, -lim, lim), _clamp(yaw_rate_rad_s, -lim, lim))

    def step(self, dt_s: float, vehicle_roll_rad: float = 0.0, vehicle_pitch_rad: float = 0.0) -> None:
        """Advance by ``dt_s`` simulated seconds; the vehicle's roll and pitch (rad) matter when stabilised."""
        s, c = self.state, self.cfg
        lim = c.max_rate_rad_s
        target: tuple[float, float] | None = self._angle_target  # body-relative (pitch, yaw) to slew to
        if c.stabilised:
            self._lean_pitch_rad = (vehicle_pitch_rad * math.cos(s.yaw_rad)
                                    - vehicle_roll_rad * math.sin(s.yaw_rad))
            if target is not None:
                pitch_h, yaw_target = target
            else:
                assert self._rate_pitch_rad is not None
                self._rate_pitch_rad = _clamp(self._rate_pitch_rad + self._rate_target[0] * dt_s,
                                              c.pitch_min_rad, c.pitch_max_rad)
                pitch_h, yaw_target = self._rate_pitch_rad, s.yaw_rad + self._rate_target[1] * dt_s
            # the servo demand that holds the horizon-frame pitch
            target = (_clamp(pitch_h - self._lean_pitch_rad, c.pitch_min_rad, c.pitch_max_rad), yaw_target)
        if target is not None:  # slew at the rate limit
            dp, dy = target[0] - s.pitch_rad, wrap_pi(target[1] - s.yaw_rad)
            rp = _clamp(dp / max(dt_s, 1e-6), -lim, lim) if dt_s > 0 else 0.0
            ry = _clamp(dy / max(dt_s, 1e-6), -lim, lim) if dt_s > 0 else 0.0
        else:
            rp, ry = self._rate_target
        new_pitch = _clamp(s.pitch_rad + rp * dt_s, c.pitch_min_rad, c.pitch_max_rad)
        new_yaw = _clamp(s.yaw_rad + ry * dt_s, c.yaw_min_rad, c.yaw_max_rad)
        if dt_s > 0:
            s.pitch_rate_rad_s = (new_pitch - s.pitch_rad) / dt_s
            s.yaw_rate_rad_s = (new_yaw - s.yaw_rad) / dt_s
        s.pitch_rad, s.yaw_rad = new_pitch, new_yaw
