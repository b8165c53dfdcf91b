"""Issue 16 behaviours of the follow logic: jerk-limited setpoints, the line-of-sight gimbal filter,
target-velocity feed-forward and the direction-correct engagement. Each test compares the feature on and off
in the same closed loop (``test_control_closed_loop``'s simulated vehicle), so it fails without the feature."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from control.config import ControlConfig
from control.motion_estimates import TargetMotion, VehicleMotion, elevation_rate_rad_s, speed_lead_m_s
from control.setpoint_shaping import JerkLimiter, LineOfSightFilter
from control.state_machine import FollowState
from control.telemetry import VehicleTelemetry
from test_control_closed_loop import World, run_loop, window


def _second_difference(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    dt = np.diff(t)
    rate = np.diff(v) / dt
    return np.diff(rate) / ((dt[1:] + dt[:-1]) / 2.0)


def test_jerk_limiter_bounds_acceleration_and_jerk_and_lands_on_the_target() -> None:
    limiter = JerkLimiter(max_rate=2.0, max_jerk=4.0)
    limiter.reset(0.0)
    dt = 1.0 / 15.0
    t = np.arange(0, 6.0, dt)
    v = np.array([limiter.update(3.0, dt) for _ in t])
    assert v[-1] == 3.0 and v.max() <= 3.0 + 1e-12  # reaches the step without overshoot
    assert np.max(np.abs(np.diff(v) / dt)) <= 2.0 + 1e-9
    assert np.max(np.abs(_second_difference(t, v))) <= 4.0 * 1.05  # the jerk limit (up to the landing step)


def test_jerk_limiter_keeps_the_jerk_limit_when_the_target_jumps_towards_the_value() -> None:
    # Rising at full rate towards 3.0, the target drops to just below the value: landing on it would zero the
    # rate in one step (a jerk of rate / dt, 30 m/s^3 here); the limiter overshoots and comes back instead.
    limiter = JerkLimiter(max_rate=2.0, max_jerk=4.0)
    limiter.reset(0.0)
    dt = 1.0 / 15.0
    values = [limiter.update(3.0, dt) for _ in range(15)]
    assert limiter.rate > 1.5
    target = values[-1] - 0.01
    values += [limiter.update(target, dt) for _ in range(60)]
    t = np.arange(len(values)) * dt
    # the limit holds on the rate per step; the last, landing step's second difference may exceed it a little
    # (4.5 m/s^3 here; landing at the old rate would be 30)
    assert np.max(np.abs(_second_difference(t, np.array(values)))) <= 4.0 * 1.2
    assert abs(values[-1] - target) < 1e-9 and limiter.rate == 0.0  # and it settles on the target


def test_line_of_sight_filter_follows_a_constant_rate_without_lag_and_removes_noise() -> None:
    rng = np.random.default_rng(0)
    los = LineOfSightFilter(0.3)
    dt = 1.0 / 15.0
    t = np.arange(0, 10.0, dt)
    truth = 0.2 * t  # rad, constant rate 0.2 rad/s
    noisy = truth + rng.normal(0.0, 0.01, t.size)
    out = np.array([los.update(z, dt) for z in noisy])
    tail = t > 4.0
    assert abs(np.mean(out[tail] - truth[tail])) < 0.002  # no steady lag behind the ramp
    assert np.std(out[tail] - truth[tail]) < 0.6 * 0.01  # and less noise than the measurement


def test_target_motion_estimates_ground_velocity_and_line_of_sight_rate() -> None:
    est = TargetMotion(0.3)
    vehicle = VehicleMotion(0.3)
    dt = 1.0 / 15.0
    result = None
    for k in range(150):  # vehicle flies north at 2 m/s; the target stays 20 m ahead and moves right at 3 m/s
        t = k * dt
        tel = VehicleTelemetry(north_m=2.0 * t, east_m=0.0, yaw_rad=0.0)
        vehicle.update(t, tel)
        result = est.update(t, 20.0, 3.0 * t, tel)  # offset: forward 20 m, right 3 t m
    assert result is not None
    vn, ve = result.velocity_ne_m_s
    assert abs(vn - 2.0) < 0.05 and abs(ve - 3.0) < 0.05  # the target moves with the vehicle and crosses
    assert abs(vehicle.velocity_ne_m_s[0] - 2.0) < 0.05
    right = 3.0 * 149 * dt
    expected = 20.0 * 3.0 / (20.0 ** 2 + right ** 2)  # d/dt atan2(right, 20)
    assert abs(result.line_of_sight_rate_rad_s - expected) < 0.1 * expected


def test_vehicle_motion_estimates_the_climb_rate_from_the_height() -> None:
    vehicle = VehicleMotion(0.15)
    dt = 1.0 / 30.0
    for k in range(60):  # climbing at 1.5 m/s (NED down decreasing), telemetry at 10 Hz
        t = k * dt
        vehicle.update(t, VehicleTelemetry(down_m=-25.0 - 1.5 * round(t, 1), yaw_rad=0.0))
    assert vehicle.climb_rate_m_s == pytest.approx(1.5, abs=0.1)
    vehicle.update(60 * dt + 1.0, VehicleTelemetry(down_m=-40.0, yaw_rad=0.0))  # a gap: no rate across it
    assert vehicle.climb_rate_m_s == 0.0


def test_target_motion_estimates_the_targets_acceleration_after_a_warm_up() -> None:
    est = TargetMotion(0.3, accel_tau_s=0.3)
    dt = 1.0 / 15.0
    accel = []
    for k in range(120):  # a hovering vehicle; the target 20 m ahead speeds up at 1.5 m/s^2 straight ahead
        t = k * dt
        result = est.update(t, 20.0 + 0.75 * t * t, 0.0, VehicleTelemetry(yaw_rad=0.0))
        assert result is not None
        accel.append((t, *result.acceleration_body_m_s2))
    a = np.array(accel)
    # while the velocity estimate still rises from zero, that rise is not reported as an acceleration
    assert np.all(a[a[:, 0] < 3 * 0.3 - 1e-9, 1:] == 0.0)
    settled = a[a[:, 0] > 4.0]
    assert np.all(np.abs(settled[:, 1] - 1.5) < 0.1) and np.all(np.abs(settled[:, 2]) < 1e-9)
    # a reset (no distance) starts the warm-up again
    assert est.update(8.0, None, None, VehicleTelemetry()) is None
    again = est.update(8.0 + dt, 20.0, 0.0, VehicleTelemetry())
    assert again is not None and again.acceleration_body_m_s2 == (0.0, 0.0)


def test_the_speed_lead_is_the_tangential_acceleration_only_and_at_most_the_speed() -> None:
    # speeding up straight ahead at 1.5 m/s^2 with a 1.3 s lead: 1.95 m/s more, along the velocity
    assert speed_lead_m_s((3.0, 0.0), (1.5, 0.0), 1.3) == pytest.approx((1.95, 0.0))
    # turning at constant speed (the acceleration normal to the velocity): no lead, the yaw loop follows the turn
    assert speed_lead_m_s((0.0, 6.0), (-8.0, 0.0), 1.3) == pytest.approx((0.0, 0.0))
    # a corner taken while braking: only the braking part along the velocity is led
    lead = speed_lead_m_s((4.0, 4.0), (-2.0, 0.0), 1.0)  # along the unit velocity: -2 / sqrt(2)
    assert lead == pytest.approx((-1.0, -1.0))
    # braking hard at low speed: led to a stop, not into reversing; and nothing at rest or with no lead
    assert speed_lead_m_s((1.0, 0.0), (-3.0, 0.0), 1.3) == pytest.approx((-1.0, 0.0))
    assert speed_lead_m_s((0.0, 0.0), (2.0, 0.0), 1.3) == (0.0, 0.0)
    assert speed_lead_m_s((3.0, 0.0), (2.0, 0.0), 0.0) == (0.0, 0.0)


def _walking_config(**follow) -> ControlConfig:
    """ground_plane, with every issue-16 behaviour off unless ``follow`` turns it on (the comparison's base)."""
    cfg = ControlConfig()
    base = {"target_velocity_feedforward": 0.0, "target_accel_feedforward_s": 0.0, "max_jerk_m_s3": 0.0,
            "approach_limit": False, "manoeuvre_accel_m_s2": 0.0, "manoeuvre_jerk_m_s3": 0.0}
    cfg.follow = replace(cfg.follow, distance_source="ground_plane", **{**base, **follow})
    cfg.yaw = replace(cfg.yaw, target_motion_feedforward=0.0, max_jerk_deg_s3=0.0)
    cfg.state_machine = replace(cfg.state_machine, engage_blend_s=0.0)
    return cfg


def _jerk_rms(trace, t_from: float) -> float:
    t = np.array(trace.t)
    vx = np.array([c.vx_body_m_s for c in trace.commands])
    keep = t >= t_from
    return float(np.sqrt(np.mean(_second_difference(t[keep], vx[keep]) ** 2)))


def test_jerk_limit_makes_the_commanded_speed_smooth_in_closed_loop() -> None:
    runs = {}
    for jerk in (0.0, 3.0):
        world = World(target_n=10.0, target_vn=2.0, gimbal_pitch=math.radians(-30))
        runs[jerk] = run_loop(world, _walking_config(max_jerk_m_s3=jerk), 25.0, seed=4, noise_px=2.0)
    assert _jerk_rms(runs[3.0], 3.0) < 0.5 * _jerk_rms(runs[0.0], 3.0)
    # The limit holds per control step; the RMS of finite differences over jittered frame intervals may
    # exceed it slightly (3.09 measured with the slow-frame-rate gimbal damping in the loop).
    assert _jerk_rms(runs[3.0], 3.0) < 1.2 * 3.0
    for jerk, trace in runs.items():  # and the distance is still held
        err = np.abs(np.array(trace.distance) - 10.0)
        assert np.mean(window(trace, err, 15.0)) < 1.5, (jerk, np.mean(window(trace, err, 15.0)))


def test_target_velocity_feedforward_reduces_the_lag_behind_an_accelerating_target() -> None:
    errors = {}
    for gain in (0.0, 1.0):
        world = World(target_n=10.0, target_vn=3.0, gimbal_pitch=math.radians(-30))
        trace = run_loop(world, _walking_config(target_velocity_feedforward=gain), 20.0, seed=5)
        err = np.array(trace.distance) - 10.0
        errors[gain] = float(np.mean(np.abs(window(trace, err, 2.0))))
    assert errors[1.0] < 0.6 * errors[0.0], errors


class _AcceleratingTarget(World):
    """The closed-loop world with a target that speeds up along north at ``accel`` (m/s^2) from ``start_s`` to
    ``top_speed`` (m/s), and a vehicle whose speed lags its command by ``tau_v`` (s) like ArduPilot's (1.3 s)."""

    def __init__(self, accel: float, top_speed: float, start_s: float, tau_v: float, **kw) -> None:
        super().__init__(**kw)
        self.accel, self.top_speed, self.start_s, self.tau_v, self.clock = accel, top_speed, start_s, tau_v, 0.0

    def advance(self, cmd, dt: float, tau_v: float = 0.4, tau_yaw: float = 0.15) -> None:
        self.clock += dt
        if self.clock >= self.start_s:
            self.target_vn = min(self.top_speed, self.target_vn + self.accel * dt)
        super().advance(cmd, dt, tau_v=self.tau_v, tau_yaw=tau_yaw)


def test_target_acceleration_lead_closes_the_gap_an_accelerating_target_opens() -> None:
    errors = {}
    for lead in (0.0, 1.0):
        world = _AcceleratingTarget(1.0, 4.0, 3.0, 1.0, target_n=10.0, gimbal_pitch=math.radians(-30))
        cfg = _walking_config(target_velocity_feedforward=1.0, target_accel_feedforward_s=lead, approach_limit=True)
        trace = run_loop(world, cfg, 14.0, seed=8)
        err = np.abs(np.array(trace.distance) - 10.0)
        errors[lead] = (float(np.mean(window(trace, err, 3.0))), float(np.max(window(trace, err, 3.0))))
    assert errors[1.0][0] < 0.7 * errors[0.0][0], errors  # mean error while the target speeds up and after
    assert errors[1.0][1] < 0.7 * errors[0.0][1], errors  # and the largest gap


def test_gimbal_measurement_filter_quiets_the_rate_without_costing_centring() -> None:
    noise, centring = {}, {}
    for tau in (0.0, 0.4):
        cfg = _walking_config()
        cfg.follow = replace(cfg.follow, distance_source="box_size")
        cfg.gimbal = replace(cfg.gimbal, measurement_filter_tau_s=tau)
        world = World(target_n=12.0, gimbal_pitch=math.radians(-30))  # standing target
        trace = run_loop(world, cfg, 16.0, seed=6, noise_px=2.5, drop_prob=0.0)
        rate = np.array([c.gimbal_pitch_rate_rad_s for c in trace.commands])
        t = np.array(trace.t)
        noise[tau] = float(np.degrees(np.sqrt(np.mean(rate[t > 6.0] ** 2))))
        centring[tau] = float(np.degrees(np.mean(np.abs(window(trace, trace.elevation, 6.0)))))
    assert noise[0.4] < 0.5 * noise[0.0], noise
    assert centring[0.4] <= centring[0.0] + 0.3, centring


def _engagement(blend_s: float, vehicle_speed: float, target_n: float, target_speed: float):
    cfg = _walking_config(desired_distance_m=10.0)
    cfg.state_machine = replace(cfg.state_machine, engage_blend_s=blend_s)
    world = World(target_n=target_n, target_vn=target_speed, vx=vehicle_speed, gimbal_pitch=math.radians(-30))
    trace = run_loop(world, cfg, 4.0, seed=7, drop_prob=0.0)
    return [(t, c) for t, c, s in zip(trace.t, trace.commands, trace.states) if s is FollowState.FOLLOWING]


def test_engagement_continues_the_vehicles_motion_instead_of_braking() -> None:
    # the vehicle flies at 3 m/s behind a target driving at 3 m/s at the follow distance (the hold while
    # acquiring slows it to about 1.5 m/s by the time follow engages)
    off = _engagement(0.0, 3.0, 10.0, 3.0)
    on = _engagement(1.5, 3.0, 10.0, 3.0)
    assert off[0][1].vx_body_m_s < 0.1  # the soft start's limit ramp starts from zero: a brake
    assert min(c.vx_body_m_s for _, c in off[:10]) < 0.0
    assert on[0][1].vx_body_m_s > 1.2  # the blend continues the current motion
    assert min(c.vx_body_m_s for _, c in on[:15]) > 0.5 * on[0][1].vx_body_m_s


def test_engagement_never_commands_against_the_targets_motion() -> None:
    # engaged too close (8 m of 10) to a target driving away at 2.5 m/s: the distance loop alone backs off
    off = _engagement(0.0, 0.0, 8.0, 2.5)
    on = _engagement(2.0, 0.0, 8.0, 2.5)
    assert min(c.vx_body_m_s for t, c in off if t < 3.0) < -0.2
    assert min(c.vx_body_m_s for t, c in on if t < 3.0) > -0.2


def test_ground_point_offset_moves_the_distance_to_a_point_beyond_the_nearest_edge() -> None:
    from control.controllers import DistanceEstimator
    from test_control_closed_loop import CAM

    world = World(target_n=12.0, target_e=3.0, gimbal_pitch=math.radians(-30))
    box = world.box()
    near = DistanceEstimator(_walking_config()).estimate(box, CAM, world.telemetry())
    far = DistanceEstimator(_walking_config(ground_point_offset_m=2.0)).estimate(box, CAM, world.telemetry())
    assert far.distance_m == pytest.approx(near.distance_m + 2.0)
    assert far.bearing_body_rad == pytest.approx(near.bearing_body_rad)


def test_the_targets_motion_point_ignores_a_box_that_grows_about_its_centre() -> None:
    # A standing target whose box grows from 40 to 70 px about the same centre (the tracker's box as a car turns
    # broadside, or as its score recovers): the foot point (bottom edge) comes 2 m closer, which the ground-motion
    # estimate read as the target driving towards the vehicle; the box centre's ground point stays put.
    from control.controllers import DistanceEstimator
    from test_control_closed_loop import CAM

    world = World(target_n=20.0, target_e=2.0, height=15.0, gimbal_pitch=math.radians(-35))
    estimator = DistanceEstimator(_walking_config())
    foot, centre = TargetMotion(0.3), TargetMotion(0.3)
    x, y, w, h = world.box()
    cx, cy = x + w / 2, y + h / 2
    dt = 1.0 / 15.0
    foot_speed, centre_speed = [], []
    for k in range(30):
        size = 40.0 + 30.0 * min(1.0, k / 15.0)  # grows over 1 s, then holds
        g = estimator.estimate((cx - size / 2, cy - size / 2, size, size), CAM, world.telemetry())
        f = foot.update(k * dt, g.forward_m, g.right_m, world.telemetry())
        c = centre.update(k * dt, g.motion_forward_m, g.motion_right_m, world.telemetry())
        foot_speed.append(math.hypot(*f.velocity_ne_m_s))
        centre_speed.append(math.hypot(*c.velocity_ne_m_s))
    assert max(foot_speed) > 1.0  # the foot point "moved" at more than 1 m/s
    assert max(centre_speed) < 1e-9  # the motion point did not move
    g = estimator.estimate(world.box(), CAM, world.telemetry())
    assert math.atan2(g.motion_right_m, g.motion_forward_m) == pytest.approx(g.bearing_body_rad, abs=0.01)
    assert math.hypot(g.motion_forward_m, g.motion_right_m) > g.distance_m  # the centre's ray meets the ground beyond


def test_shaped_commands_still_shrink_with_the_coasting_limit() -> None:
    from test_control_closed_loop import _commands_between

    cfg = _walking_config(max_jerk_m_s3=1.0)  # a slow shaper: without its bound it would lag the shrinking limit
    cfg.follow = replace(cfg.follow, distance_source="box_size")
    world = World(target_n=10.0, target_vn=2.0, gimbal_pitch=math.radians(-25))
    trace = run_loop(world, cfg, 10.0, seed=7, drop_prob=0.0, hide=lambda t: 6.0 <= t < 10.0)
    coast = next(tr for tr in trace.transitions if tr.to_state is FollowState.COASTING)
    rows = _commands_between(trace, coast.t_s, coast.t_s + cfg.state_machine.coast_timeout_s)
    assert rows
    for t, c, s in rows:
        remaining = 1.0 - (t - coast.t_s) / cfg.state_machine.coast_timeout_s
        assert math.hypot(c.vx_body_m_s, c.vy_body_m_s) <= cfg.follow.max_speed_m_s * max(0.0, remaining) + 1e-6


def _standing_target_engaged_too_far(approach_limit: bool, seed: int):
    cfg = ControlConfig()  # the shipped defaults: jerk limit, feed-forward and engagement blend on
    cfg.follow = replace(cfg.follow, distance_source="ground_plane", approach_limit=approach_limit)
    cfg.height = replace(cfg.height, desired_height_m=8.0)
    world = World(target_n=18.0, height=12.0, gimbal_pitch=math.radians(-30))
    trace = run_loop(world, cfg, 30.0, seed=seed)
    return np.array(trace.t), np.array(trace.distance) - cfg.follow.desired_distance_m


def test_approach_limit_brakes_in_time_to_stop_at_the_follow_distance() -> None:
    """The jerk limiter's ramp and the vehicle's lag make a plain PID run past a standing target (3.0-3.8 m measured
    with the limit off, seeds 3-5); the braking curve stops it near the follow distance (0.6-1.5 m measured, mean
    1.1 m; the frame timing and box noise of each seed move it by about half a metre)."""
    without, with_limit = [], []
    for seed in (3, 4, 5):
        _, off = _standing_target_engaged_too_far(False, seed)
        t, on = _standing_target_engaged_too_far(True, seed)
        assert off[0] > 7.0 and on[0] > 7.0
        without.append(-off.min())
        with_limit.append(-on.min())
        assert -on.min() < 2.0, (seed, -on.min())
        assert np.mean(np.abs(on[t > 25.0])) < 0.6  # and it settles at the follow distance
    assert min(without) > 2.5, without
    assert np.mean(with_limit) < 0.5 * np.mean(without), (with_limit, without)


def test_approach_curve_is_the_stopping_speed_for_the_distance_left() -> None:
    from control.controllers import SpeedController

    cfg = ControlConfig()
    speed = SpeedController(cfg)
    f = cfg.follow
    assert speed.approach_speed_m_s(f.deadband_m) == 0.0
    lag = f.braking_lag_s + f.max_accel_m_s2 / (2.0 * f.max_jerk_m_s3)
    for error in (1.0, 5.0, 20.0):
        v = speed.approach_speed_m_s(error)
        # from v: lag x v at constant speed, then v^2 / (2 a) braking: exactly the room left
        assert v * lag + v * v / (2.0 * f.max_accel_m_s2) == pytest.approx(error - f.deadband_m, rel=1e-9)
        assert speed.approach_speed_m_s(-error) == v


def _deficit_run(monkeypatch, learn_ratio: bool):
    from control import motion_estimates

    if not learn_ratio:
        monkeypatch.setattr(motion_estimates.SpeedRatio, "update", lambda self, *args: 1.0)
    cfg = ControlConfig()
    cfg.follow = replace(cfg.follow, distance_source="ground_plane")
    world = World(target_n=10.0, target_vn=3.5, gimbal_pitch=math.radians(-30), speed_gain=0.88)
    trace = run_loop(world, cfg, 30.0, seed=6)
    err = np.array(trace.distance) - cfg.follow.desired_distance_m
    return float(np.mean(np.abs(window(trace, err, 15.0)))), trace.follower


def test_an_autopilot_flying_below_its_command_still_closes_the_distance(monkeypatch) -> None:
    """PX4 SIH flies ~0.88 of a speed command: the approach limit's bound is on the flown speed (the learned
    ratio), so it does not hold the vehicle back behind a 3.5 m/s target."""
    learned, follower = _deficit_run(monkeypatch, True)
    assert follower.speed_ratio.ratio == pytest.approx(0.88, abs=0.03)
    assert learned < 0.8, learned  # 0.63 m measured (the integrator works off the rest slowly)
    monkeypatch.undo()
    unlearned, _ = _deficit_run(monkeypatch, False)
    assert unlearned > 1.5 * learned, (learned, unlearned)  # 1.28 m measured


def test_speed_ratio_learns_the_flown_share_of_a_jittering_command_and_ignores_a_ramp() -> None:
    """The command behind a moving target moves by more than 0.02 m/s between frames (PX4 turns: 6.4-7.4 m/s):
    the old frame-to-frame steadiness test almost never sampled it (0.97 after 12 s at a true 0.88). The smoothed
    speeds are steady over a second, and their ratio is the gain; a ramp (flown lags command) is not sampled."""
    from control.motion_estimates import SpeedRatio

    rng = np.random.default_rng(3)
    dt, flown = 1.0 / 15.0, 7.0 * 0.88
    ratio = SpeedRatio()
    for i in range(int(10.0 / dt)):
        command = 7.0 + 0.35 * math.sin(2.0 * math.pi * 0.4 * i * dt) + rng.normal(0.0, 0.15)
        flown += dt / 0.6 * (0.88 * command - flown)
        ratio.update(i * dt, command, flown)
    assert ratio.ratio == pytest.approx(0.88, abs=0.02), ratio.ratio
    ramp = SpeedRatio()
    flown = 2.0
    for i in range(int(4.0 / dt)):
        command = 2.5 + 2.0 * i * dt  # speeding up at 2 m/s^2; an autopilot flying it exactly, 0.6 s late
        flown += dt / 0.6 * (command - flown)
        ramp.update(i * dt, command, flown)
    assert ramp.ratio == 1.0
    ramp.update(4.0 + 1.0, 5.0, 4.0)  # after a gap: smoothing restarts, no sample
    assert ramp.ratio == 1.0


class _BrakingTarget(World):
    """The closed-loop world with a target driving north at ``target_vn`` that brakes at ``decel`` (m/s^2) from
    ``start_s`` to a stop, and a vehicle whose speed lags its command by ``tau_v`` (s)."""

    def __init__(self, decel: float, start_s: float, tau_v: float, **kw) -> None:
        super().__init__(**kw)
        self.decel, self.start_s, self.tau_v, self.clock = decel, start_s, tau_v, 0.0

    def advance(self, cmd, dt: float, tau_v: float = 0.4, tau_yaw: float = 0.15) -> None:
        self.clock += dt
        if self.clock >= self.start_s:
            self.target_vn = max(0.0, self.target_vn - self.decel * dt)
        super().advance(cmd, dt, tau_v=self.tau_v, tau_yaw=tau_yaw)


def test_manoeuvre_limits_let_the_command_brake_with_a_braking_target_and_stay_quiet_behind_a_steady_one() -> None:
    # stop_and_go on the mocks: with the steady-target limits (3.5 m/s^2, 4 m/s^3) the command brakes after the car
    # and the vehicle ends 5-6 m too close at each stop. Here the base limits are tight (1 m/s^2, 2 m/s^3).
    runs = {}
    for manoeuvre in (False, True):
        follow = dict(target_velocity_feedforward=1.0, target_accel_feedforward_s=1.0, approach_limit=True,
                      max_accel_m_s2=1.0, max_jerk_m_s3=2.0)
        if manoeuvre:
            follow.update(manoeuvre_accel_m_s2=4.0, manoeuvre_jerk_m_s3=10.0, manoeuvre_threshold_m_s2=0.4)
        world = _BrakingTarget(2.0, 8.0, 0.5, target_n=10.0, target_vn=4.0, vx=4.0, gimbal_pitch=math.radians(-30))
        runs[manoeuvre] = run_loop(world, _walking_config(**follow), 22.0, seed=9, noise_px=1.0, drop_prob=0.0)
    closest = {k: float(np.min(window(tr, np.array(tr.distance) - 10.0, 8.0))) for k, tr in runs.items()}
    assert closest[True] > closest[False] + 4.0, closest  # less far past the follow distance at the stop
    assert closest[True] > -1.5, closest  # measured: -8.5 m with the steady limits, -0.2 m with these
    # behind the target at rest (its estimated acceleration gone) the steady limits are back: as quiet as without
    assert _jerk_rms(runs[True], 17.0) < 1.3 * _jerk_rms(runs[False], 17.0) + 0.3  # 1.9 against 1.6 m/s^3


def test_manoeuvre_weight_rises_with_the_targets_tangential_and_normal_acceleration() -> None:
    from control.follow import Follower
    from control.motion_estimates import TargetMotionEstimate

    cfg = _walking_config(max_jerk_m_s3=4.0, manoeuvre_accel_m_s2=5.0, manoeuvre_jerk_m_s3=10.0,
                          manoeuvre_threshold_m_s2=0.5, manoeuvre_turn_threshold_m_s2=1.5)
    fc = Follower(cfg)
    est = lambda v, a: TargetMotionEstimate((0.0, 0.0), v, 0.0, a)
    assert fc.manoeuvre_weight(None) == 0.0
    assert fc.manoeuvre_weight(est((6.0, 0.0), (0.2, 0.0))) == 0.0  # steady
    assert fc.manoeuvre_weight(est((6.0, 0.0), (-0.75, 0.0))) == pytest.approx(0.5)  # braking, half-way
    assert fc.manoeuvre_weight(est((6.0, 0.0), (-3.0, 0.0))) == 1.0
    # turning: the normal part against its own, higher threshold
    assert fc.manoeuvre_weight(est((6.0, 0.0), (0.0, 1.4))) == 0.0
    assert fc.manoeuvre_weight(est((6.0, 0.0), (0.0, -2.25))) == pytest.approx(0.5)
    assert fc.manoeuvre_weight(est((0.0, 6.0), (3.0, 0.0))) == 1.0  # a target moving right, turning
    assert fc.manoeuvre_weight(est((6.0, 0.0), (0.6, 1.5))) == pytest.approx(0.2)  # the larger weight counts
    off = Follower(replace(cfg, follow=replace(cfg.follow, manoeuvre_turn_threshold_m_s2=0.0)))
    assert off.manoeuvre_weight(est((6.0, 0.0), (0.0, 3.0))) == 0.0  # turn weight off
    # at a corner (the target ahead turning across the line of sight) the limiters take the manoeuvre limits
    fc._schedule_speed_shaping(est((6.0, 0.0), (0.0, 4.0)))
    assert [(s.max_rate, s.max_jerk) for s in fc.speed_shapers] == [(5.0, 10.0), (5.0, 10.0)]
    fc._schedule_speed_shaping(est((6.0, 0.0), (-3.0, 0.0)))
    assert [(s.max_rate, s.max_jerk) for s in fc.speed_shapers] == [(5.0, 10.0), (5.0, 10.0)]
    fc._schedule_speed_shaping(est((6.0, 0.0), (0.0, 0.0)))
    assert [(s.max_rate, s.max_jerk) for s in fc.speed_shapers] == [(cfg.follow.max_accel_m_s2, cfg.follow.max_jerk_m_s3)] * 2


def test_elevation_rate_is_the_derivative_of_the_depression_angle() -> None:
    # camera 10 m above the target, 15 m away, the distance growing at 2 m/s while the vehicle climbs at 0.5 m/s
    def up_angle(t: float) -> float:
        return -math.atan2(10.0 + 0.5 * t, 15.0 + 2.0 * t)

    numeric = (up_angle(1e-4) - up_angle(-1e-4)) / 2e-4
    assert elevation_rate_rad_s(10.0, 15.0, 0.5, 2.0) == pytest.approx(numeric, rel=1e-6)
    assert elevation_rate_rad_s(10.0, 15.0, 0.0, 2.0) > 0.0  # moving apart: the line of sight rises
    assert elevation_rate_rad_s(0.0, 0.0, 1.0, 1.0) == 0.0  # no angle at zero range


def test_target_motion_estimates_the_range_rate() -> None:
    est = TargetMotion(0.3)
    dt = 1.0 / 15.0
    result = None
    for k in range(90):  # hovering vehicle; the target 12 m ahead and 5 m right drives away along that line
        t = k * dt
        scale = 1.0 + 0.1 * t
        result = est.update(t, 12.0 * scale, 5.0 * scale, VehicleTelemetry(yaw_rad=0.4))
    assert result is not None and result.range_rate_m_s == pytest.approx(13.0 * 0.1, rel=0.03)


def test_gimbal_feedforward_keeps_the_target_centred_vertically_while_the_distance_changes() -> None:
    centring = {}
    for gain in (0.0, 1.0):
        cfg = _walking_config()
        cfg.gimbal = replace(cfg.gimbal, target_motion_feedforward=gain)
        # a target coming towards the vehicle at 3 m/s from 25 m: the depression angle grows while the distance loop
        # backs off (measured: 1.03 deg mean vertical error without the feed-forward, 0.63 deg with it)
        world = World(target_n=25.0, target_vn=-3.0, gimbal_pitch=math.radians(-22))
        trace = run_loop(world, cfg, 14.0, seed=9, noise_px=1.0)
        centring[gain] = float(np.degrees(np.mean(np.abs(window(trace, trace.elevation, 2.0)))))
    assert centring[1.0] < 0.75 * centring[0.0], centring
