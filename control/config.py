"""The one configuration of the follow logic: filter, controllers, limits and state machine.

Each key is declared with :func:`control.params.param` (unit, allowed range, meaning). Angles are
written in degrees only in keys whose name ends in ``_deg`` / ``_deg_s`` / ``_deg_s2``; the
``*_rad`` properties give the radians the code uses. Load a file with
:func:`control.config_io.load_config`; print the defaults with ``sglafollow config --defaults``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from control.params import param, section


@dataclass
class PidGains:
    """Gains of one PID block (units depend on the loop; see the parent table)."""

    kp: float = param(1.0, "{out} per {err}", "Proportional gain.", ge=0.0, le=100.0)
    ki: float = param(0.0, "{out} per ({err} s)", "Integral gain (0 disables the integrator).", ge=0.0, le=100.0)
    kd: float = param(0.0, "{out} per ({err}/s)", "Derivative gain, applied to the filtered rate of the measurement.", ge=0.0, le=100.0)
    derivative_filter_tau_s: float = param(
        0.2, "s", "Time constant of the first-order low-pass on the derivative term.", gt=0.0, le=10.0
    )


@dataclass
class FilterConfig:
    """Kalman filter over the target box in image pixels (state: centre, size and their rates)."""

    center_accel_std_px_s2: float = param(
        230.0, "px/s^2", "Process noise: std of the box centre's white acceleration.", gt=0.0, le=1e5
    )
    size_accel_std_px_s2: float = param(
        7.6, "px/s^2", "Process noise: std of the box width/height white acceleration.", gt=0.0, le=1e5
    )
    measurement_std_px: float = param(
        14.0, "px", "Measurement noise std of a box coordinate at tracker score 1 (grows as 1/score).", gt=0.0,
        le=1000.0,
    )
    score_floor: float = param(
        0.1, "-", "Lowest score used when scaling measurement noise (noise std <= measurement_std_px / score_floor).",
        gt=0.0, le=1.0,
    )
    initial_velocity_std_px_s: float = param(
        150.0, "px/s", "Initial std of the centre/size rates when the filter starts on a first box.", gt=0.0,
        le=1e5,
    )
    gate_mahalanobis_sq: float = param(
        18.5, "-", "Gate: a measurement whose squared Mahalanobis distance exceeds this is rejected "
        "(4 degrees of freedom; 18.5 is the 99.9% chi-square point).", gt=0.0, le=1000.0,
    )
    weak_gate_mahalanobis_sq: float = param(
        9.5, "-", "Gate of a weak box (score from state_machine.weak_min_score up to track_min_score): its squared "
        "Mahalanobis distance, computed with the measurement noise of a score-1 box (not its own, inflated one, which "
        "would widen the gate as the score falls), must be within this (9.5: the 95% chi-square point, 4 degrees of "
        "freedom).", gt=0.0, le=1000.0,
    )
    rotation_compensation: bool = param(
        True, "-", "Shift the predicted box by the camera's own rotation (vehicle yaw, gimbal pitch/yaw) between frames."
    )
    prediction_margin_frac: float = param(
        0.25, "-", "Bound of the prediction (coasting): the box centre stays within the image plus this fraction of "
        "its width/height on each side (its rate is zeroed at the bound), the box size within twice the image.",
        ge=0.0, le=5.0,
    )
    coast_velocity_tau_s: float = param(
        0.5, "s", "While coasting (from the second missed frame on) the box's rates decay with this time constant "
        "instead of being held (a target's image motion does not last: a car crossing the view while turning has "
        "finished its turn; a held rate makes the yaw and gimbal loops chase a box that is no longer there); "
        "0 = constant-velocity prediction.", ge=0.0, le=60.0,
    )


@dataclass
class CameraConfig:
    """Pinhole camera model used when the caller does not pass intrinsics."""

    hfov_deg: float = param(80.0, "deg", "Horizontal field of view.", gt=1.0, lt=179.0)
    vfov_deg: float = param(
        0.0, "deg", "Vertical field of view; 0 derives it from hfov_deg and the image size (square pixels).",
        ge=0.0, lt=179.0,
    )
    mount: str = param(
        "gimbal", "-", "How the camera is carried: 'gimbal' (a gimbal the app points) or 'fixed' (fixed to the body "
        "at fixed_pitch_deg: no gimbal commands, the vehicle's own tilt moves the view, and the framing guard bounds "
        "the forward speed command). The app also flies 'fixed' when the vehicle reports no gimbal.",
        choices=("gimbal", "fixed"),
    )
    fixed_pitch_deg: float = param(
        -45.0, "deg", "Fixed mount: the camera's pitch relative to the body (negative = down). Mount it so that "
        "the target is in view both at hover and at the cruise tilt (see docs/control.md, fixed camera).",
        ge=-90.0, le=30.0,
    )

    @property
    def fixed_pitch_rad(self) -> float:
        return math.radians(self.fixed_pitch_deg)


@dataclass
class FramingConfig:
    """Fixed camera: the forward speed command is bounded so that the tilt it makes keeps the target in frame.

    A multirotor tilts to accelerate and to hold speed against drag; with a camera fixed to the body that tilt
    moves the view. The guard predicts the nose-down tilt of a forward speed command ``v_sp`` at forward speed
    ``v`` as ``atan((a + drag_per_s * v) / (g + vertical_drag_per_s * w))`` with ``a = (v_sp - v) /
    velocity_response_s`` at climb rate ``w`` and keeps it within the tilt that moves the target's box to
    ``margin_deg`` inside the top or bottom image edge.
    """

    enabled: bool = param(True, "-", "Bound the forward speed command with a fixed camera (no effect with a gimbal).")
    margin_deg: float = param(
        4.0, "deg", "The predicted tilt may move the box's top (bottom) edge at most to this angle inside the top "
        "(bottom) image edge.", ge=0.0, le=45.0,
    )
    velocity_response_s: float = param(
        0.8, "s", "Response time of the autopilot's velocity loop: a speed command dv above the current speed asks "
        "for about dv / this acceleration. `sglafollow calibrate-mock` suggests how late the vehicle flies a velocity "
        "ramp plus follow.target_velocity_tau_s (ArduPilot SITL 1.15 s, PX4 SIH 1.5 s): the regime of following an "
        "accelerating target, not a step's rise time.", gt=0.0, le=10.0,
    )
    drag_per_s: float = param(
        0.45, "1/s", "Linear drag of the airframe: at steady forward speed v it holds a nose-down tilt of "
        "atan(drag_per_s * v / g) (ArduPilot Copter SITL: 0.43, measured by `sglafollow calibrate-mock`).",
        ge=0.0, le=5.0,
    )
    vertical_drag_per_s: float = param(
        0.0, "1/s", "Linear drag on the vertical speed: climbing at w m/s the airframe needs g + this * w of vertical "
        "thrust, so it holds a forward speed with less tilt than level (PX4 SIH: about 1, its drag acts on all three "
        "axes; measured by `sglafollow calibrate-mock`'s climbing cruise). 0 = the tilt model ignores the climb.",
        ge=0.0, le=5.0,
    )
    max_tilt_deg: float = param(
        35.0, "deg", "The tilt the guard plans with is bounded to this either way (the autopilot's own angle limit).",
        gt=1.0, le=80.0,
    )
    max_height_offset_m: float = param(
        0.0, "m", "Framing by height: while the box's top edge is within comfort_deg of the top margin the follow "
        "height rises (a steeper view brings a receding target down in the image), up to this much above "
        "height.desired_height_m; it comes back down while the box's bottom edge is within comfort_deg of the "
        "bottom margin. 0 = off. The height limits still apply.", ge=0.0, le=100.0,
    )
    height_offset_rate_m_s: float = param(
        1.0, "m/s", "Framing by height: how fast the height offset changes at most.", gt=0.0, le=10.0,
    )
    comfort_deg: float = param(
        6.0, "deg", "Framing by height: the band inside the margins in which the height offset moves.", gt=0.0,
        le=45.0,
    )

    @property
    def margin_rad(self) -> float:
        return math.radians(self.margin_deg)

    @property
    def max_tilt_rad(self) -> float:
        return math.radians(self.max_tilt_deg)

    @property
    def comfort_rad(self) -> float:
        return math.radians(self.comfort_deg)


class _AngularLoopRadians:
    """Radian views of the ``deadband_deg`` and ``max_accel_deg_s2`` keys of an angular loop."""

    deadband_deg: float
    max_accel_deg_s2: float

    @property
    def deadband_rad(self) -> float:
        return math.radians(self.deadband_deg)

    @property
    def max_accel_rad_s2(self) -> float:
        return math.radians(self.max_accel_deg_s2)


@dataclass
class YawConfig(_AngularLoopRadians):
    """Vehicle yaw-rate loop: turns the vehicle so the target sits on the camera's vertical centre line."""

    enabled: bool = param(True, "-", "Command a yaw rate (false: yaw rate stays 0).")
    pid: PidGains = section(
        lambda: PidGains(kp=2.1, ki=0.0, kd=0.054, derivative_filter_tau_s=0.15),
        "Yaw PID gains (error: horizontal bearing of the target, rad; output: yaw rate, rad/s).",
        err="rad", out="rad/s",
    )
    deadband_deg: float = param(0.5, "deg", "Bearing errors smaller than this are treated as zero.", ge=0.0, le=20.0)
    max_accel_deg_s2: float = param(360.0, "deg/s^2", "Slew limit of the yaw-rate command.", gt=0.0, le=3600.0)
    max_jerk_deg_s3: float = param(
        1800.0, "deg/s^3", "Jerk limit of the yaw-rate command: its rate of change (bounded by max_accel_deg_s2) "
        "changes by at most this per second (0 = off: slew limit only).", ge=0.0, le=36000.0,
    )
    target_motion_feedforward: float = param(
        0.8, "-", "Share of the line-of-sight rate caused by the target's estimated ground motion (relative to "
        "the vehicle) added to the yaw-rate command (0 = off, 1 = full); with follow.distance_source = ground_plane only.",
        ge=0.0, le=2.0,
    )

    @property
    def max_jerk_rad_s3(self) -> float:
        return math.radians(self.max_jerk_deg_s3)


@dataclass
class GimbalConfig(_AngularLoopRadians):
    """Gimbal pitch (and optional yaw) loop that keeps the target centred in the image."""

    pitch_enabled: bool = param(True, "-", "The gimbal pitch is commanded.")
    yaw_enabled: bool = param(False, "-", "The gimbal has a yaw axis that is commanded.")
    vehicle_follows_gimbal_yaw: bool = param(
        True, "-", "With gimbal yaw: true = the vehicle turns to bring the gimbal's yaw relative to the body back "
        "to zero (the vehicle follows the gimbal); false = the vehicle keeps its heading.",
    )
    mode: str = param(
        "rate", "-", "Which gimbal command the app sends: 'rate' (angular rates) or 'angle' (absolute angles).",
        choices=("rate", "angle"),
    )
    pid: PidGains = section(
        lambda: PidGains(kp=5.1, ki=0.0, kd=0.15, derivative_filter_tau_s=0.1),
        "Gimbal PID gains (error: angular error of the target in the image, rad; output: gimbal rate, rad/s).",
        err="rad", out="rad/s",
    )
    deadband_deg: float = param(0.3, "deg", "Angular errors smaller than this are treated as zero.", ge=0.0, le=20.0)
    max_accel_deg_s2: float = param(480.0, "deg/s^2", "Slew limit of the gimbal rate command.", gt=0.0, le=3600.0)
    max_gain_per_frame: float = param(
        0.6, "-", "Largest loop gain per frame, kp x frame interval: at slow frame rates (a rate command acts for a "
        "whole interval before the next measurement, and the loop lags a frame) the PID output is scaled down to "
        "this; above 1 the loop oscillates. 15 FPS with kp 5.1 is 0.34 (not scaled).", gt=0.0, le=2.0,
    )
    measurement_filter_tau_s: float = param(
        0.0, "s", "Time constant of the gimbal's measurement filter: the target's line-of-sight angles (camera "
        "attitude + angle in the image) are smoothed by a critically damped second-order filter that follows a "
        "constant angular rate without lag (0 = off: the raw filtered-box angles).", ge=0.0, le=5.0,
    )
    target_motion_feedforward: float = param(
        1.0, "-", "Share of the line-of-sight elevation rate (the target's depression below the horizon changing as "
        "the horizontal distance and the vehicle's height change, from the target's estimated ground motion "
        "relative to the vehicle) added to the gimbal pitch-rate command (0 = off, 1 = full); with "
        "follow.distance_source = ground_plane only.", ge=0.0, le=2.0,
    )


@dataclass
class FollowConfig:
    """Forward (and optional lateral) velocity loop holding a follow distance to the target."""

    distance_source: str = param(
        "box_size", "-", "Distance estimate: 'box_size' (apparent box size against the size at engagement, "
        "assumed to be desired_distance_m) or 'ground_plane' (camera ray and height above flat ground).",
        choices=("box_size", "ground_plane"),
    )
    desired_distance_m: float = param(10.0, "m", "Follow distance to hold (horizontal for ground_plane).", gt=0.5,
                                      le=1000.0)
    max_speed_m_s: float = param(5.0, "m/s", "Largest forward/lateral speed the follow loop asks for.", gt=0.0, le=30.0)
    forward_pid: PidGains = section(
        lambda: PidGains(kp=0.9, ki=0.34, kd=0.28, derivative_filter_tau_s=0.3),
        "Forward PID gains (error: distance minus desired distance, m; output: forward speed, m/s).",
        err="m", out="m/s",
    )
    lateral_enabled: bool = param(False, "-", "Also command a sideways speed that centres the target laterally.")
    lateral_pid: PidGains = section(
        lambda: PidGains(kp=0.4, ki=0.0, kd=0.0, derivative_filter_tau_s=0.3),
        "Lateral PID gains (error: target's lateral offset, m, right positive; output: right speed, m/s).",
        err="m", out="m/s",
    )
    deadband_m: float = param(0.3, "m", "Distance/offset errors smaller than this are treated as zero.", ge=0.0, le=10.0)
    max_accel_m_s2: float = param(3.5, "m/s^2", "Slew limit of the forward/lateral speed command.", gt=0.0, le=20.0)
    max_jerk_m_s3: float = param(
        4.0, "m/s^3", "Jerk limit of the forward/lateral speed command: its acceleration (bounded by "
        "max_accel_m_s2) changes by at most this per second (0 = off: slew limit only).", ge=0.0, le=500.0,
    )
    manoeuvre_accel_m_s2: float = param(
        5.0, "m/s^2", "Slew limit of the forward/lateral speed command while the target manoeuvres (its estimated "
        "tangential ground acceleration, speeding up or braking, at or above manoeuvre_threshold_m_s2; between "
        "the threshold and twice it the limits move linearly from max_accel_m_s2 / max_jerk_m_s3 to these): the "
        "command stays quiet behind a steady target and keeps up with one that brakes or starts. 0 = off (always "
        "max_accel_m_s2).", ge=0.0, le=20.0,
    )
    manoeuvre_jerk_m_s3: float = param(
        10.0, "m/s^3", "Jerk limit of the forward/lateral speed command while the target manoeuvres (see "
        "manoeuvre_accel_m_s2). 0 = off (always max_jerk_m_s3).", ge=0.0, le=500.0,
    )
    manoeuvre_threshold_m_s2: float = param(
        0.8, "m/s^2", "manoeuvre_accel_m_s2: the target's estimated tangential ground acceleration (its "
        "magnitude) from which the manoeuvre limits start to apply (fully from twice it).", gt=0.0, le=20.0,
    )
    manoeuvre_turn_threshold_m_s2: float = param(
        0.8, "m/s^2", "manoeuvre_accel_m_s2 for a turning target: its estimated normal ground acceleration (across "
        "its velocity: v^2 / turn radius) from which the manoeuvre limits start to apply (fully from twice it; the "
        "larger of this weight and the tangential one counts). At a corner the target's speed along the vehicle's "
        "forward axis falls as fast as it turns, and the vehicle must brake as fast as that. 0 = off (turning never "
        "counts).", ge=0.0, le=20.0,
    )
    target_velocity_feedforward: float = param(
        0.8, "-", "Share of the target's estimated ground velocity (along the vehicle's forward and, with "
        "lateral_enabled, right axis) added to the speed command (0 = off, 1 = full); ground_plane only (box_size "
        "gives no metric ground offset).", ge=0.0, le=2.0,
    )
    target_velocity_tau_s: float = param(
        0.5, "s", "Time constant of the low-pass on the estimated target and vehicle ground velocities used by "
        "the feed-forward terms.", gt=0.0, le=10.0,
    )
    target_accel_feedforward_s: float = param(
        1.3, "s", "Lead on the target-velocity feed-forward: the tangential part of the target's estimated ground "
        "acceleration (along its velocity: speeding up or braking, not turning) times this is added to it (with the "
        "same share, target_velocity_feedforward), so the vehicle, whose flown speed lags its command, speeds up or "
        "brakes with the target instead of after it; the lead is at most the estimated target speed (a braking "
        "target is never led into reversing). About how late the autopilot flies a velocity ramp plus "
        "target_velocity_tau_s, the estimate's own lag (`sglafollow calibrate-mock`: ArduPilot 0.65 + 0.5 s, PX4 "
        "SIH 1.0 + 0.5 s; 1.3 s serves both). 0 = off; ground_plane only.",
        ge=0.0, le=5.0,
    )
    target_accel_tau_s: float = param(
        0.8, "s", "target_accel_feedforward_s: time constant of the low-pass on the target's acceleration (the "
        "derivative of its low-passed ground velocity).", gt=0.0, le=10.0,
    )
    approach_limit: bool = param(
        True, "-", "Bound the speed towards (and away from) the follow distance by a braking curve, relative to "
        "the target's estimated ground speed (ground_plane only): the relative speed is at most "
        "max_accel x (sqrt(T^2 + 2 |error| / max_accel) - T) with T = braking_lag_s + max_accel / (2 max_jerk) "
        "(the jerk limiter's share only with max_jerk_m_s3 > 0), so the vehicle can stop at the follow distance "
        "without overshoot (as ArduPilot's square-root controller).",
    )
    braking_lag_s: float = param(
        0.8, "s", "approach_limit: the vehicle's velocity response lag the braking curve allows for (a command "
        "change shows in the flown speed after about this long).", ge=0.0, le=10.0,
    )
    ground_point_offset_m: float = param(
        0.0, "m", "ground_plane: the distance is measured to a point this far beyond the target's nearest ground "
        "point (the ray through the box's bottom edge), along the line of sight; e.g. half the target's length to "
        "hold the distance to its centre (0 = to the nearest point).", ge=0.0, le=50.0,
    )
    min_ground_ray_deg: float = param(
        3.0, "deg", "ground_plane: the camera ray must point at least this far below the horizon.", gt=0.0, lt=90.0
    )

    @property
    def min_ground_ray_rad(self) -> float:
        return math.radians(self.min_ground_ray_deg)


@dataclass
class HeightConfig:
    """Height-above-ground loop (vertical speed, NED down positive in the command)."""

    enabled: bool = param(True, "-", "Command a vertical speed that holds desired_height_m.")
    desired_height_m: float = param(10.0, "m", "Height above ground to hold while following.", gt=0.0, le=1000.0)
    pid: PidGains = section(
        lambda: PidGains(kp=0.6, ki=0.02, kd=0.0, derivative_filter_tau_s=0.3),
        "Height PID gains (error: desired minus measured height, m; output: climb speed, m/s).",
        err="m", out="m/s",
    )
    deadband_m: float = param(0.2, "m", "Height errors smaller than this are treated as zero.", ge=0.0, le=10.0)
    max_accel_m_s2: float = param(1.0, "m/s^2", "Slew limit of the vertical speed command.", gt=0.0, le=20.0)


@dataclass
class LimitsConfig:
    """Safety envelope applied to every command after the controllers (hard clamps and geofence)."""

    max_horizontal_speed_m_s: float = param(8.0, "m/s", "Largest horizontal speed (norm of forward and right).", gt=0.0,
                                            le=30.0)
    max_vertical_speed_m_s: float = param(2.0, "m/s", "Largest climb or descent speed.", gt=0.0, le=10.0)
    max_yaw_rate_deg_s: float = param(60.0, "deg/s", "Largest vehicle yaw rate.", gt=0.0, le=360.0)
    min_height_m: float = param(3.0, "m", "Lowest height above ground: no descent below it.", ge=0.0, le=1000.0)
    max_height_m: float = param(100.0, "m", "Highest height above ground: no climb above it.", gt=0.0, le=1000.0)
    max_distance_from_home_m: float = param(
        300.0, "m", "Geofence radius around home (horizontal): no motion further out.", gt=0.0, le=10000.0
    )
    boundary_margin_m: float = param(
        5.0, "m", "Within this distance of a height or geofence boundary the speed towards it shrinks linearly to 0.",
        ge=0.0, le=100.0,
    )
    geofence_action: str = param(
        "hold", "-", "Outside the geofence: 'hold' (brake and hold until back inside) or 'abort' (stop following).",
        choices=("hold", "abort"),
    )
    gimbal_pitch_min_deg: float = param(-90.0, "deg", "Lowest gimbal pitch relative to the body (negative = down).", ge=-180.0, le=180.0)
    gimbal_pitch_max_deg: float = param(20.0, "deg", "Highest gimbal pitch relative to the body.", ge=-180.0, le=180.0)
    gimbal_yaw_min_deg: float = param(-160.0, "deg", "Lowest gimbal yaw relative to the body (negative = left).", ge=-180.0, le=180.0)
    gimbal_yaw_max_deg: float = param(160.0, "deg", "Highest gimbal yaw relative to the body.", ge=-180.0, le=180.0)
    gimbal_max_rate_deg_s: float = param(90.0, "deg/s", "Largest gimbal pitch or yaw rate.", gt=0.0, le=720.0)

    @property
    def max_yaw_rate_rad_s(self) -> float:
        return math.radians(self.max_yaw_rate_deg_s)

    @property
    def gimbal_max_rate_rad_s(self) -> float:
        return math.radians(self.gimbal_max_rate_deg_s)


@dataclass
class StateMachineConfig:
    """Follow state machine thresholds and times (states: idle, acquiring, following, coasting, lost, aborted)."""

    acquire_frames: int = param(5, "frames", "Consecutive confident frames needed to start following.", ge=1, le=1000)
    acquire_min_score: float = param(0.5, "-", "Tracker score a frame needs to count as confident while acquiring.", gt=0.0, le=1.0)
    track_min_score: float = param(
        0.3, "-", "While following, a frame below this score counts as a miss (target not seen).", gt=0.0, le=1.0
    )
    weak_min_score: float = param(
        0.15, "-", "While following or coasting, a box scored from this up to track_min_score is a weak box: within "
        "the filter's weak gate (filter.weak_gate_mahalanobis_sq) of the prediction, and for at most weak_max_s "
        "after the last box scored track_min_score or more, it updates the filter (with its score's noise), and so "
        "the tracker's search region and the loops; it is no sighting: the track coasts on it, slowing down, and is "
        "lost coast_timeout_s after its last strong box (a car turning at a corner changes its look at once: the "
        "tracker stayed on it at scores of 0.13-0.26 for a second, and dropping those boxes froze the prediction "
        "until the car left the search region); 0 = off, and no box is weak when it is at or above "
        "track_min_score.", ge=0.0, le=1.0,
    )
    weak_max_s: float = param(
        1.5, "s", "Weak boxes alone keep a track for at most this long after its last box scored track_min_score "
        "or more; then they are misses (coasting, then lost).", ge=0.0, le=60.0,
    )
    acquire_timeout_s: float = param(10.0, "s", "Acquiring without a lock for this long goes to lost.", gt=0.0,
                                     le=600.0)
    coast_timeout_s: float = param(
        2.0, "s", "Coasting (predicting, slowing down linearly to a stop) lasts at most this long, then lost.", gt=0.0,
        le=60.0,
    )
    soft_start_s: float = param(
        1.0, "s", "After follow engages, every command limit ramps linearly from 0 to full over this time.", ge=0.0,
        le=60.0,
    )
    engage_blend_s: float = param(
        2.0, "s", "Direction-correct engagement: over this time after follow engages the horizontal, vertical and "
        "yaw commands blend linearly from the vehicle's own motion (from its telemetry) into the controllers' "
        "(instead of starting from zero); 0 = off.", ge=0.0, le=60.0,
    )
    max_step_gap_s: float = param(
        0.5, "s", "A gap between two control steps longer than this restarts the controllers with a soft start.",
        gt=0.0, le=10.0,
    )
    search_enabled: bool = param(False, "-", "When lost, sweep the yaw (bounded) to look for the target.")
    search_max_angle_deg: float = param(
        90.0, "deg", "Lost yaw search sweeps at most this far either side of the heading at loss.", gt=0.0, le=180.0
    )
    search_yaw_rate_deg_s: float = param(15.0, "deg/s", "Yaw rate of the lost search sweep.", gt=0.0, le=360.0)

    @property
    def search_max_angle_rad(self) -> float:
        return math.radians(self.search_max_angle_deg)

    @property
    def search_yaw_rate_rad_s(self) -> float:
        return math.radians(self.search_yaw_rate_deg_s)


@dataclass
class ControlConfig:
    """Top level: one table per concern."""

    filter: FilterConfig = section(FilterConfig, "Box Kalman filter.")
    camera: CameraConfig = section(CameraConfig, "Camera model and mount.")
    framing: FramingConfig = section(FramingConfig, "Fixed-camera framing guard (forward speed bounded by tilt).")
    yaw: YawConfig = section(YawConfig, "Vehicle yaw-rate loop.")
    gimbal: GimbalConfig = section(GimbalConfig, "Gimbal loop.")
    follow: FollowConfig = section(FollowConfig, "Follow distance loop (forward/lateral speed).")
    height: HeightConfig = section(HeightConfig, "Height loop.")
    limits: LimitsConfig = section(LimitsConfig, "Safety limits and geofence.")
    state_machine: StateMachineConfig = section(StateMachineConfig, "Follow state machine.")
