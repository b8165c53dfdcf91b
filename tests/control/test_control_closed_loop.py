"""Closed-loop tests of the Follower against a small kinematic model written here.

Model: a point target (with a physical size for the box) walks on flat ground; the vehicle is a
kinematic point with first-order velocity / yaw-rate lags, camera on a pitch gimbal. The tracker is
modelled as the exact projection of the target, delayed, noisy, at an uneven frame rate with dropped
frames. The projection is written out here independently of control.camera_model.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from control.camera_model import CameraIntrinsics
from control.command import CommandMode
from control.config import ControlConfig
from control.follow import Follower
from control.state_machine import FollowState
from control.telemetry import VehicleTelemetry

W, H = 640, 480
CAM = CameraIntrinsics.from_fov(W, H, math.radians(80.0))
TARGET_W_M, TARGET_H_M = 0.6, 1.7


@dataclass
class World:
    """Vehicle + target state (NED metres, radians)."""

    n: float = 0.0
    e: float = 0.0
    height: float = 10.0
    yaw: float = 0.0
    gimbal_pitch: float = math.radians(-30.0)
    vx: float = 0.0  # body forward speed actually flown (m/s)
    vy: float = 0.0
    vz: float = 0.0  # down
    yaw_rate: float = 0.0
    target_n: float = 10.0
    target_e: float = 0.0
    target_vn: float = 0.0
    target_ve: float = 0.0
    visible: bool = True
    speed_gain: float = 1.0  # the autopilot flies this share of its horizontal speed command (PX4 SIH: ~0.88)

    def target_in_camera(self, z_of_point_m: float) -> tuple[float, float, float]:
        """Camera-frame coordinates (x right, y down, z forward) of a target point at height z."""
        dn, de = self.target_n - self.n, self.target_e - self.e
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        fwd, right = dn * c + de * s, -dn * s + de * c
        down = self.height - z_of_point_m
        cp, sp = math.cos(self.gimbal_pitch), math.sin(self.gimbal_pitch)
        return right, fwd * sp + down * cp, fwd * cp - down * sp

    def box(self) -> tuple[float, float, float, float] | None:
        x, y, z = self.target_in_camera(TARGET_H_M / 2)
        if z <= 0.5:
            return None
        u, v = CAM.cx_px + CAM.fx_px * x / z, CAM.cy_px + CAM.fy_px * y / z
        rng = math.sqrt(x * x + y * y + z * z)
        bw, bh = CAM.fx_px * TARGET_W_M / rng, CAM.fy_px * TARGET_H_M / rng
        if not (0 <= u < W and 0 <= v < H):
            return None
        return (u - bw / 2, v - bh / 2, bw, bh)

    def bearing_error_rad(self) -> float:
        """True horizontal angle of the target from the camera axis (rad, right positive)."""
        x, _, z = self.target_in_camera(TARGET_H_M / 2)
        return math.atan2(x, z)

    def elevation_error_rad(self) -> float:
        _, y, z = self.target_in_camera(TARGET_H_M / 2)
        return math.atan2(y, z)

    def horizontal_distance_m(self) -> float:
        return math.hypot(self.target_n - self.n, self.target_e - self.e)

    def slant_range_m(self) -> float:
        x, y, z = self.target_in_camera(TARGET_H_M / 2)
        return math.sqrt(x * x + y * y + z * z)

    def telemetry(self) -> VehicleTelemetry:
        return VehicleTelemetry(yaw_rad=self.yaw, height_agl_m=self.height, north_m=self.n, east_m=self.e,
                                down_m=-self.height, gimbal_pitch_rad=self.gimbal_pitch)

    def advance(self, cmd, dt: float, tau_v: float = 0.4, tau_yaw: float = 0.15) -> None:
        vx_c = vy_c = vz_c = yr_c = gp_c = 0.0
        if cmd.mode is not CommandMode.NONE:
            vx_c, vy_c, vz_c, yr_c = cmd.vx_body_m_s, cmd.vy_body_m_s, cmd.vz_body_m_s, cmd.yaw_rate_rad_s
            gp_c = cmd.gimbal_pitch_rate_rad_s if cmd.gimbal_mode == "rate" else 0.0
        a = dt / tau_v
        self.vx += a * (self.speed_gain * vx_c - self.vx)
        self.vy += a * (self.speed_gain * vy_c - self.vy)
        self.vz += a * (vz_c - self.vz)
        self.yaw_rate += dt / tau_yaw * (yr_c - self.yaw_rate)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        self.n += (self.vx * c - self.vy * s) * dt
        self.e += (self.vx * s + self.vy * c) * dt
        self.height -= self.vz * dt
        self.yaw = (self.yaw + self.yaw_rate * dt + math.pi) % (2 * math.pi) - math.pi
        self.gimbal_pitch = min(math.radians(20), max(math.radians(-90), self.gimbal_pitch + gp_c * dt))
        self.target_n += self.target_vn * dt
        self.target_e += self.target_ve * dt


@dataclass
class Trace:
    t: list[float] = field(default_factory=list)
    bearing: list[float] = field(default_factory=list)
    elevation: list[float] = field(default_factory=list)
    distance: list[float] = field(default_factory=list)
    slant: list[float] = field(default_factory=list)
    states: list[FollowState] = field(default_factory=list)
    commands: list = field(default_factory=list)
    transitions: list = field(default_factory=list)
    follower: Follower | None = None


def run_loop(world: World, config: ControlConfig, duration_s: float, *, seed: int = 0, delay_s: float = 0.1,
             noise_px: float = 1.5, drop_prob: float = 0.1, fps: float = 15.0, hide=None) -> Trace:
    """Simulate at 200 Hz physics, camera frames at ~fps with jitter; the follower sees delayed boxes."""
    rng = np.random.default_rng(seed)
    follower = Follower(config)
    trace = Trace()
    physics_dt = 0.005
    history: deque = deque()
    t = 0.0
    next_frame = 0.0
    started = False
    cmd = None
    while t < duration_s:
        history.append((t, world.box() if world.visible else None))
        if t >= next_frame:
            while len(history) > 1 and history[1][0] <= t - delay_s:
                history.popleft()
            box = history[0][1]
            if hide is not None and hide(t):
                box = None
            if box is not None:
                box = tuple(np.asarray(box) + rng.normal(0.0, noise_px, 4) * np.array([1, 1, 0.3, 0.3]))
            if not started:
                follower.start(t)
                started = True
            dropped = rng.random() < drop_prob
            if not dropped:
                step = follower.step(t, box, 0.9 if box is not None else 0.0, world.telemetry(), intrinsics=CAM)
                cmd = step.command
                trace.t.append(t)
                trace.bearing.append(world.bearing_error_rad())
                trace.elevation.append(world.elevation_error_rad())
                trace.distance.append(world.horizontal_distance_m())
                trace.slant.append(world.slant_range_m())
                trace.states.append(step.state)
                trace.commands.append(cmd)
                trace.transitions.extend(step.transitions)
            next_frame = t + rng.uniform(0.7, 1.3) / fps
        if cmd is not None:
            world.advance(cmd, physics_dt)
        t += physics_dt
    trace.follower = follower
    return trace


def band_crossings(values, band: float) -> int:
    """Sign changes of ``values`` counted only when it goes from beyond +band to beyond -band (or back)."""
    side = 0
    count = 0
    for x in values:
        s = 1 if x > band else -1 if x < -band else 0
        if s and side and s != side:
            count += 1
        if s:
            side = s
    return count


def window(trace: Trace, values, t_from: float) -> np.ndarray:
    return np.array([v for t, v in zip(trace.t, values) if t >= t_from])


@pytest.mark.parametrize("kp", [0.6, 1.2, 2.4])
def test_yaw_and_gimbal_converge_without_oscillation_at_several_gains(kp: float) -> None:
    cfg = ControlConfig()
    cfg.yaw.pid = replace(cfg.yaw.pid, kp=kp)
    cfg.gimbal.pid = replace(cfg.gimbal.pid, kp=kp * 1.5)
    # target 25 deg to the right, 12 m away, standing still
    world = World(target_n=12 * math.cos(math.radians(25)), target_e=12 * math.sin(math.radians(25)),
                  gimbal_pitch=math.radians(-25))
    trace = run_loop(world, cfg, 14.0, seed=int(kp * 10))
    initial = abs(trace.bearing[0])
    assert initial > math.radians(15)
    following = [s for s in trace.states if s is FollowState.FOLLOWING]
    assert len(following) > 0.8 * len(trace.states)
    bearing = np.array(trace.bearing)
    # overshoot: the error never swings past zero by more than 15% of the initial error
    assert -bearing.min() < 0.15 * initial, f"overshoot {math.degrees(-bearing.min()):.2f} deg"
    # converged: small error over the last 4 s
    tail = window(trace, trace.bearing, 10.0)
    assert np.max(np.abs(tail)) < math.radians(2.0), f"residual {math.degrees(np.max(np.abs(tail))):.2f} deg"
    # no sustained oscillation: few crossings of a +-1 deg band after engagement
    assert band_crossings(trace.bearing, math.radians(1.0)) <= 2
    elev = window(trace, trace.elevation, 10.0)
    assert np.max(np.abs(elev)) < math.radians(2.5)
    assert band_crossings(trace.elevation, math.radians(1.0)) <= 2


@pytest.mark.parametrize("kp", [0.3, 0.5, 1.0])
def test_follows_walking_target_distance_converges_at_several_gains(kp: float) -> None:
    cfg = ControlConfig()
    cfg.follow.forward_pid = replace(cfg.follow.forward_pid, kp=kp)
    # engaged at the desired distance (box_size reference), target walks away and turns slowly.
    # box_size holds the slant range seen at engagement: the error is measured in those units.
    world = World(target_n=10.0, target_vn=1.2, target_ve=0.5, gimbal_pitch=math.radians(-25))
    trace = run_loop(world, cfg, 40.0, seed=int(kp * 100))
    desired = cfg.follow.desired_distance_m
    dist_err = desired * np.array(trace.slant) / trace.slant[0] - desired
    tail = window(trace, dist_err, 30.0)
    assert np.max(np.abs(tail)) < 1.5, f"distance error {np.max(np.abs(tail)):.2f} m"
    assert band_crossings(window(trace, dist_err, 5.0), 0.75) <= 3
    assert np.max(np.abs(window(trace, trace.bearing, 20.0))) < math.radians(4.0)
    # never faster than the configured limits
    assert all(math.hypot(c.vx_body_m_s, c.vy_body_m_s) <= cfg.follow.max_speed_m_s + 1e-9 for c in trace.commands)


def test_ground_plane_distance_and_height_converge() -> None:
    cfg = ControlConfig()
    cfg.follow.distance_source = "ground_plane"
    cfg.height.desired_height_m = 8.0
    world = World(target_n=18.0, height=12.0, gimbal_pitch=math.radians(-30))
    trace = run_loop(world, cfg, 30.0, seed=3)
    dist_err = np.array(trace.distance) - cfg.follow.desired_distance_m
    assert abs(dist_err[0]) > 7.0
    tail = window(trace, dist_err, 24.0)
    assert np.max(np.abs(tail)) < 1.0, f"distance error {np.max(np.abs(tail)):.2f} m"
    assert -dist_err.min() < 1.5  # no large overshoot towards the target
    assert band_crossings(dist_err, 0.5) <= 2
    assert abs(world.height - 8.0) < 0.5


def _commands_between(trace: Trace, t0: float, t1: float):
    return [(t, c, s) for t, c, s in zip(trace.t, trace.commands, trace.states) if t0 <= t < t1]


def test_target_disappears_following_coasting_lost_hold_then_reacquires() -> None:
    cfg = ControlConfig()
    world = World(target_n=10.0, target_vn=1.0, gimbal_pitch=math.radians(-25))
    trace = run_loop(world, cfg, 16.0, seed=7, drop_prob=0.0, hide=lambda t: 6.0 <= t < 10.0)
    names = [(tr.from_state, tr.to_state) for tr in trace.transitions]
    i_coast = names.index((FollowState.FOLLOWING, FollowState.COASTING))
    assert names[i_coast + 1] == (FollowState.COASTING, FollowState.LOST)
    lost = trace.transitions[i_coast + 1]
    coast = trace.transitions[i_coast]
    assert lost.t_s - coast.t_s == pytest.approx(cfg.state_machine.coast_timeout_s, abs=0.15)
    assert "not seen" in lost.reason and "coasting" in coast.reason
    # while lost: hold, zero velocities
    for t, c, s in _commands_between(trace, lost.t_s, 10.0):
        assert s is FollowState.LOST and c.mode is CommandMode.HOLD
        assert c.vx_body_m_s == c.vy_body_m_s == c.vz_body_m_s == 0.0 and c.yaw_rate_rad_s == 0.0
    # while coasting the speed limit shrinks linearly to 0
    for t, c, s in _commands_between(trace, coast.t_s, lost.t_s):
        remaining = 1.0 - (t - coast.t_s + 1 / 15) / cfg.state_machine.coast_timeout_s
        assert math.hypot(c.vx_body_m_s, c.vy_body_m_s) <= cfg.follow.max_speed_m_s * max(0.0, remaining) + 0.35
    # reappears after 4 s (> coast time): acquiring again, then following with a soft start
    assert (FollowState.LOST, FollowState.ACQUIRING) in names[i_coast:]
    assert names[-1] == (FollowState.ACQUIRING, FollowState.FOLLOWING)
    assert trace.states[-1] is FollowState.FOLLOWING


def test_short_occlusion_within_coast_time_returns_to_following() -> None:
    cfg = ControlConfig()
    world = World(target_n=10.0, target_vn=1.0, gimbal_pitch=math.radians(-25))
    trace = run_loop(world, cfg, 12.0, seed=8, drop_prob=0.0, hide=lambda t: 6.0 <= t < 7.0)
    names = [(tr.from_state, tr.to_state) for tr in trace.transitions]
    assert names[-2:] == [(FollowState.FOLLOWING, FollowState.COASTING), (FollowState.COASTING, FollowState.FOLLOWING)]
    assert "re-acquired" in trace.transitions[-1].reason
    assert FollowState.LOST not in trace.states
    # the predicted box was close enough to pass the gate: distance still held afterwards
    assert abs(trace.slant[-1] / trace.slant[0] - 1.0) < 0.2


def test_oscillation_metric_detects_an_overtuned_loop() -> None:
    """The no-oscillation checks above can fail: an over-tuned yaw loop (no damping) trips them."""
    cfg = ControlConfig()
    cfg.yaw.pid = replace(cfg.yaw.pid, kp=15.0, kd=0.0)
    cfg.yaw.max_accel_deg_s2 = 2000.0
    world = World(target_n=12 * math.cos(math.radians(25)), target_e=12 * math.sin(math.radians(25)),
                  gimbal_pitch=math.radians(-25))
    trace = run_loop(world, cfg, 14.0, seed=1)
    assert band_crossings(trace.bearing, math.radians(1.0)) > 2
    # even unstable, the command never exceeds the yaw-rate limit
    assert max(abs(c.yaw_rate_rad_s) for c in trace.commands) <= math.radians(cfg.limits.max_yaw_rate_deg_s) + 1e-12
