"""Follower step: limits for any input (incl. NaN), soft start, safety aborts, geofence, search."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from control.camera_model import CameraIntrinsics
from control.command import CommandMode, FollowCommand
from control.config import ControlConfig
from control.follow import Follower
from control.limits import SafetyLimits
from control.state_machine import FollowState
from control.telemetry import VehicleTelemetry

CAM = CameraIntrinsics.from_fov(640, 480, math.radians(80))
BOX = (300.0, 180.0, 40.0, 100.0)


def assert_within_limits(cmd: FollowCommand, cfg: ControlConfig) -> None:
    lim = cfg.limits
    eps = 1e-9
    assert cmd.all_finite(), cmd
    assert math.hypot(cmd.vx_body_m_s, cmd.vy_body_m_s) <= lim.max_horizontal_speed_m_s + eps
    assert abs(cmd.vz_body_m_s) <= lim.max_vertical_speed_m_s + eps
    assert abs(cmd.yaw_rate_rad_s) <= math.radians(lim.max_yaw_rate_deg_s) + eps
    assert abs(cmd.gimbal_pitch_rate_rad_s) <= math.radians(lim.gimbal_max_rate_deg_s) + eps
    assert abs(cmd.gimbal_yaw_rate_rad_s) <= math.radians(lim.gimbal_max_rate_deg_s) + eps
    assert math.radians(lim.gimbal_pitch_min_deg) - eps <= cmd.gimbal_pitch_rad <= math.radians(lim.gimbal_pitch_max_deg) + eps
    assert math.radians(lim.gimbal_yaw_min_deg) - eps <= cmd.gimbal_yaw_rad <= math.radians(lim.gimbal_yaw_max_deg) + eps
    if cmd.mode is not CommandMode.FOLLOW:
        assert cmd.vx_body_m_s == cmd.vy_body_m_s == cmd.vz_body_m_s == 0.0


def engaged(cfg: ControlConfig | None = None, t0: float = 0.0) -> tuple[Follower, float]:
    """A follower that has acquired BOX and is following at the returned time."""
    f = Follower(cfg or ControlConfig())
    f.start(t0)
    t = t0
    for _ in range(f.config.state_machine.acquire_frames):
        t += 0.05
        step = f.step(t, BOX, 0.9, VehicleTelemetry(), intrinsics=CAM)
    assert step.state is FollowState.FOLLOWING
    return f, t


SPECIALS = [math.nan, math.inf, -math.inf, 1e300, -1e300]


def random_value(rng, scale):
    return float(rng.choice(SPECIALS)) if rng.random() < 0.05 else float(rng.normal(0.0, scale))


def random_telemetry(rng) -> VehicleTelemetry:
    return VehicleTelemetry(
        roll_rad=random_value(rng, 0.3), pitch_rad=random_value(rng, 0.3), yaw_rad=random_value(rng, 3.0),
        height_agl_m=random_value(rng, 30.0), north_m=random_value(rng, 300.0), east_m=random_value(rng, 300.0),
        down_m=random_value(rng, 30.0), gimbal_pitch_rad=random_value(rng, 1.0), gimbal_yaw_rad=random_value(rng, 1.0),
        pilot_mode_ok=bool(rng.random() > 0.003), link_ok=bool(rng.random() > 0.003), camera_ok=bool(rng.random() > 0.003),
    )


def random_box(rng):
    r = rng.random()
    if r < 0.1:
        return None
    if r < 0.15:
        return tuple(float(rng.choice(SPECIALS)) if rng.random() < 0.5 else 10.0 for _ in range(4))
    if r < 0.2:
        return (float(rng.normal(0, 2000)), float(rng.normal(0, 2000)), float(rng.normal(0, 300)), float(rng.normal(0, 300)))
    return (float(rng.uniform(-50, 640)), float(rng.uniform(-50, 480)), float(rng.uniform(2, 300)), float(rng.uniform(2, 300)))


@pytest.mark.parametrize("seed,source,gimbal_yaw,lateral", [
    (0, "box_size", False, False), (1, "ground_plane", True, True), (2, "ground_plane", False, True),
    (3, "box_size", True, False),
])
def test_every_output_respects_limits_for_random_inputs_including_nan(seed, source, gimbal_yaw, lateral) -> None:
    rng = np.random.default_rng(seed)
    cfg = ControlConfig()
    cfg.follow.distance_source = source
    cfg.gimbal.yaw_enabled = gimbal_yaw
    cfg.follow.lateral_enabled = lateral
    cfg.state_machine.search_enabled = True
    f = Follower(cfg)
    t = 0.0
    modes = set()
    for i in range(3000):
        if i % 300 == 0:
            f.start(t)
        t += float(rng.choice([0.0, 0.033, 0.066, 0.2, 1.0], p=[0.05, 0.6, 0.2, 0.1, 0.05]))
        t_in = t if rng.random() > 0.01 else float(rng.choice([math.nan, t - 5.0]))
        telemetry = random_telemetry(rng) if rng.random() < 0.1 else VehicleTelemetry(
            yaw_rad=0.003 * i, height_agl_m=float(rng.uniform(0, 120)), north_m=float(rng.uniform(-400, 400)),
            gimbal_pitch_rad=-0.5 + 0.3 * math.sin(0.01 * i))
        r = rng.random()
        score = float(rng.choice([math.nan, -1.0, 2.0])) if r < 0.03 else float(rng.uniform(0, 1)) if r < 0.15 else 0.9
        smooth = (300.0 + 200.0 * math.sin(0.01 * i), 200.0 + 100.0 * math.cos(0.013 * i), 40.0, 90.0)
        box = smooth if rng.random() < 0.8 else random_box(rng)
        step = f.step(t_in, box, score, telemetry, intrinsics=CAM if i % 2 else None, image_size=(640, 480))
        assert_within_limits(step.command, cfg)
        modes.add(step.command.mode)
    assert modes == {CommandMode.NONE, CommandMode.HOLD, CommandMode.FOLLOW}


def test_nan_telemetry_gives_hold_with_reason_never_nan() -> None:
    f, t = engaged()
    step = f.step(t + 0.05, BOX, 0.9, VehicleTelemetry(height_agl_m=math.nan), intrinsics=CAM)
    assert step.command.mode is CommandMode.HOLD and "height_agl_m=nan" in step.command.reason
    assert step.command.all_finite()
    step = f.step(math.nan, BOX, 0.9, VehicleTelemetry(), intrinsics=CAM)
    assert step.command.mode is CommandMode.HOLD and "invalid timestamp" in step.command.reason
    step = f.step(t - 1.0, BOX, 0.9, VehicleTelemetry(), intrinsics=CAM)
    assert step.command.mode is CommandMode.HOLD and "backwards" in step.command.reason
    step = f.step(t + 0.1, (math.nan, 0, 10, 10), 0.9, VehicleTelemetry(), intrinsics=CAM)
    assert step.state is FollowState.COASTING and "not finite" in step.transitions[0].reason


def test_soft_start_bounds_the_first_second_of_commands() -> None:
    cfg = ControlConfig()
    cfg.follow.distance_source = "ground_plane"  # far target: forward loop saturates
    cfg.height.desired_height_m = 30.0  # and a large height error
    far_right_box = (600.0, 300.0, 10.0, 20.0)
    f = Follower(cfg)
    f.start(0.0)
    t = 0.0
    engaged_at = None
    worst = 0.0
    telemetry = VehicleTelemetry(height_agl_m=10.0, gimbal_pitch_rad=math.radians(-20))
    while t < 3.0:
        t += 1 / 30
        step = f.step(t, far_right_box, 0.9, telemetry, intrinsics=CAM)
        if engaged_at is None and step.state is FollowState.FOLLOWING:
            engaged_at = t
        if engaged_at is not None:
            c = step.command
            ramp = min(1.0, (t - engaged_at) / cfg.state_machine.soft_start_s)
            lim = cfg.limits
            assert math.hypot(c.vx_body_m_s, c.vy_body_m_s) <= cfg.follow.max_speed_m_s * ramp + 1e-9
            assert abs(c.vz_body_m_s) <= lim.max_vertical_speed_m_s * ramp + 1e-9
            assert abs(c.yaw_rate_rad_s) <= math.radians(lim.max_yaw_rate_deg_s) * ramp + 1e-9
            assert abs(c.gimbal_pitch_rate_rad_s) <= math.radians(lim.gimbal_max_rate_deg_s) * ramp + 1e-9
            if t - engaged_at < 0.01:
                assert c.vx_body_m_s == 0.0 and c.yaw_rate_rad_s == 0.0  # no step at engagement
            worst = max(worst, abs(c.yaw_rate_rad_s))
    assert engaged_at is not None
    assert worst > 0.5 * math.radians(cfg.limits.max_yaw_rate_deg_s)  # the limit was actually reached later


@pytest.mark.parametrize("flag,words", [("pilot_mode_ok", "pilot took over"), ("link_ok", "link"),
                                        ("camera_ok", "camera failure")])
def test_pilot_link_or_camera_failure_aborts_and_stops_commanding(flag, words) -> None:
    f, t = engaged()
    step = f.step(t + 0.05, BOX, 0.9, replace(VehicleTelemetry(), **{flag: False}), intrinsics=CAM)
    assert step.state is FollowState.ABORTED
    assert step.transitions[-1].from_state is FollowState.FOLLOWING and words in step.transitions[-1].reason
    assert step.command.mode is CommandMode.NONE
    # stays aborted when the flag recovers, until the operator starts again
    step = f.step(t + 0.1, BOX, 0.9, VehicleTelemetry(), intrinsics=CAM)
    assert step.state is FollowState.ABORTED and step.command.mode is CommandMode.NONE
    f.start(t + 0.15)
    assert f.step(t + 0.2, BOX, 0.9, VehicleTelemetry(), intrinsics=CAM).state is FollowState.ACQUIRING


def test_geofence_removes_outward_motion_and_outside_holds_or_aborts() -> None:
    limits = SafetyLimits(ControlConfig().limits)
    out = FollowCommand(CommandMode.FOLLOW, vx_body_m_s=5.0, vy_body_m_s=1.0)
    # 297 m north, facing north: the outward (forward) part shrinks to the margin allowance
    near = VehicleTelemetry(north_m=297.0, yaw_rad=0.0)
    cmd, notes = limits.apply(out, near)
    assert cmd.vx_body_m_s == pytest.approx(8.0 * 3.0 / 5.0) and cmd.vy_body_m_s == pytest.approx(1.0)
    assert "geofence" in notes[0]
    # facing east at the same place: forward is tangential (kept), the 'right' (south) is inward (kept)
    cmd, _ = limits.apply(out, replace(near, yaw_rad=math.pi / 2))
    assert (cmd.vx_body_m_s, cmd.vy_body_m_s) == pytest.approx((5.0, 1.0))
    at_fence = VehicleTelemetry(north_m=300.0)
    cmd, _ = limits.apply(out, at_fence)
    assert cmd.vx_body_m_s == pytest.approx(0.0, abs=1e-12)
    inward = FollowCommand(CommandMode.FOLLOW, vx_body_m_s=-3.0)
    assert limits.apply(inward, at_fence)[0].vx_body_m_s == -3.0

    f, t = engaged()
    outside = VehicleTelemetry(north_m=310.0)
    step = f.step(t + 0.05, BOX, 0.9, outside, intrinsics=CAM)
    assert step.command.mode is CommandMode.HOLD and "outside geofence" in step.command.reason
    cfg = ControlConfig()
    cfg.limits.geofence_action = "abort"
    f, t = engaged(cfg)
    step = f.step(t + 0.05, BOX, 0.9, outside, intrinsics=CAM)
    assert step.state is FollowState.ABORTED and "outside geofence" in step.transitions[-1].reason


def test_height_band_blocks_descent_below_min_and_climb_above_max() -> None:
    limits = SafetyLimits(ControlConfig().limits)
    down = FollowCommand(CommandMode.FOLLOW, vz_body_m_s=2.0)
    up = FollowCommand(CommandMode.FOLLOW, vz_body_m_s=-2.0)
    assert limits.apply(down, VehicleTelemetry(height_agl_m=2.0))[0].vz_body_m_s == 0.0
    assert limits.apply(down, VehicleTelemetry(height_agl_m=5.5))[0].vz_body_m_s == pytest.approx(2.0 * 2.5 / 5.0)
    assert limits.apply(up, VehicleTelemetry(height_agl_m=2.0))[0].vz_body_m_s == -2.0
    assert limits.apply(up, VehicleTelemetry(height_agl_m=100.0))[0].vz_body_m_s == 0.0
    nan_cmd = FollowCommand(CommandMode.FOLLOW, vx_body_m_s=math.nan)
    assert limits.apply(nan_cmd, VehicleTelemetry())[0].mode is CommandMode.HOLD


def test_gimbal_stops_at_its_pitch_limit() -> None:
    # Engaged with the gimbal already at its limit (a 90 degree jump of the reported gimbal between two frames
    # would move the rotation-compensated prediction out of the image, to its bound).
    at_limit = VehicleTelemetry(gimbal_pitch_rad=math.radians(-90))
    f = Follower(ControlConfig())
    f.start(0.0)
    t = 0.0
    for _ in range(f.config.state_machine.acquire_frames):
        t += 0.05
        assert f.step(t, BOX, 0.9, at_limit, intrinsics=CAM).state is not FollowState.LOST
    assert f.state is FollowState.FOLLOWING
    low_box = (300.0, 440.0, 20.0, 30.0)  # target far below centre: gimbal wants to pitch down
    following = 0
    for i in range(30):
        step = f.step(t + 0.05 * (i + 1), low_box, 0.9, at_limit, intrinsics=CAM)
        if step.state is FollowState.FOLLOWING:
            following += 1
            assert step.command.gimbal_pitch_rate_rad_s == 0.0
            assert step.command.gimbal_pitch_rad == pytest.approx(math.radians(-90))
    assert following > 20


def test_lost_yaw_search_is_bounded_and_finishes() -> None:
    cfg = ControlConfig()
    cfg.state_machine.search_enabled = True
    cfg.state_machine.search_max_angle_deg = 30.0
    f, t = engaged(cfg)
    yaw = 0.0
    offsets = []
    rates = []
    for _ in range(int(20 / 0.05)):
        t += 0.05
        step = f.step(t, None, 0.0, VehicleTelemetry(yaw_rad=yaw), intrinsics=CAM)
        if step.state is FollowState.LOST:
            assert step.command.mode is CommandMode.HOLD and step.command.vx_body_m_s == 0.0
            rates.append(step.command.yaw_rate_rad_s)
            offsets.append(yaw)
        yaw += step.command.yaw_rate_rad_s * 0.05  # the vehicle follows the yaw rate exactly
    assert max(offsets) == pytest.approx(math.radians(30), abs=math.radians(2))
    assert min(offsets) == pytest.approx(math.radians(-30), abs=math.radians(2))
    assert max(abs(r) for r in rates) <= math.radians(15.0) + 1e-12
    assert rates[-1] == 0.0 and abs(offsets[-1]) < math.radians(3)  # back near the heading at loss, stopped


def test_long_step_gap_restarts_with_a_soft_start() -> None:
    f, t = engaged()
    right_box = (560.0, 180.0, 40.0, 100.0)
    for i in range(60):
        t += 0.05
        step = f.step(t, right_box, 0.9, VehicleTelemetry(), intrinsics=CAM)
    assert step.command.yaw_rate_rad_s > 0.3
    step = f.step(t + 1.0, right_box, 0.9, VehicleTelemetry(), intrinsics=CAM)
    assert step.command.yaw_rate_rad_s == 0.0 and any("soft restart" in n for n in step.limit_notes)


def test_prior_box_and_idle() -> None:
    f = Follower()
    assert f.prior_box(0.0) is None
    step = f.step(0.0, BOX, 0.9, VehicleTelemetry(), intrinsics=CAM)
    assert step.state is FollowState.IDLE and step.command.mode is CommandMode.NONE
    f, t = engaged()
    assert f.prior_box(t + 0.1) == pytest.approx(f.filter.predict_box(t + 0.1))
    stop = f.stop(t + 0.1)
    assert stop.to_state is FollowState.IDLE and f.step(t + 0.2, BOX, 0.9, VehicleTelemetry(), intrinsics=CAM).command.mode is CommandMode.NONE


def _settled_command(cfg: ControlConfig, box, telemetry: VehicleTelemetry) -> FollowCommand:
    f, t = engaged(cfg)
    for _ in range(40):  # past the soft start
        t += 0.05
        step = f.step(t, box, 0.9, telemetry, intrinsics=CAM)
    return step.command


def test_command_signs_follow_the_frame_conventions() -> None:
    cfg = ControlConfig()
    cfg.follow.lateral_enabled = True
    # the target drifts right, down, and shrinks (farther away); the vehicle is below its desired height
    f, t = engaged(cfg)
    for i in range(40):
        t += 0.05
        k = min(1.0, i / 10)
        box = (BOX[0] + 60 * k, BOX[1] + 40 * k, BOX[2] * (1 - 0.3 * k), BOX[3] * (1 - 0.3 * k))
        step = f.step(t, box, 0.9, VehicleTelemetry(height_agl_m=6.0), intrinsics=CAM)
    c = step.command
    assert c.mode is CommandMode.FOLLOW
    assert c.yaw_rate_rad_s > 0.0  # turn right towards it
    assert c.gimbal_pitch_rate_rad_s < 0.0 and c.gimbal_pitch_rad < 0.0  # pitch the camera down
    assert c.vx_body_m_s > 0.0  # it got smaller: move forward
    assert c.vy_body_m_s > 0.0  # it is to the right: move right
    assert c.vz_body_m_s < 0.0  # too low: climb (down is positive)
    assert math.hypot(c.vx_body_m_s, c.vy_body_m_s) <= cfg.follow.max_speed_m_s + 1e-9


def test_vehicle_follows_the_gimbal_yaw_or_keeps_its_heading() -> None:
    cfg = ControlConfig()
    cfg.gimbal.yaw_enabled = True
    centred = BOX  # target centred in the image, but the gimbal looks 30 deg right of the nose
    looking_right = VehicleTelemetry(gimbal_yaw_rad=math.radians(30))
    c = _settled_command(cfg, centred, looking_right)
    assert c.yaw_rate_rad_s > 0.0 and c.gimbal_yaw_rate_rad_s == pytest.approx(0.0, abs=1e-3)
    cfg.gimbal.vehicle_follows_gimbal_yaw = False
    assert _settled_command(cfg, centred, looking_right).yaw_rate_rad_s == 0.0


def test_lost_with_a_rate_gimbal_stops_it_instead_of_re_sending_its_reported_angle() -> None:
    # Re-sending the reported angle as a target drifts when the reported and commanded frames differ (issue 14);
    # a rate gimbal holds by stopping.
    f, t = engaged()
    tel = VehicleTelemetry(gimbal_pitch_rad=math.radians(-40), pitch_rad=math.radians(-8))
    seen_lost = False
    for _ in range(int(10 / 0.05)):
        t += 0.05
        step = f.step(t, None, 0.0, tel, intrinsics=CAM)
        if step.state in (FollowState.LOST, FollowState.ACQUIRING):
            seen_lost = True
            assert step.command.gimbal_mode == "rate"
            assert step.command.gimbal_pitch_rate_rad_s == 0.0 and step.command.gimbal_yaw_rate_rad_s == 0.0
    assert seen_lost


def _weak_run(cfg: ControlConfig, score: float, jump_px: float = 0.0, frames: int = 20):
    """Engage on BOX, then feed boxes moving right 6 px a frame (20 Hz) scored ``score``, the first one
    ``jump_px`` further right; returns the follower, the steps and the true centres."""
    f, t = engaged(cfg)
    steps, truth = [], []
    for i in range(frames):
        t += 0.05
        x = BOX[0] + jump_px + 6.0 * (i + 1)
        steps.append(f.step(t, (x, BOX[1], BOX[2], BOX[3]), score, VehicleTelemetry(), intrinsics=CAM))
        truth.append(x + BOX[2] / 2)
    return f, steps, truth


def test_weak_boxes_near_the_prediction_move_the_filter_while_the_track_coasts() -> None:
    # turns: at a corner the car's look changes at once and the tracker stayed on it at scores 0.13-0.26 for a
    # second; the follower dropped those boxes, the prediction froze and the car left the search region (lost).
    cfg = ControlConfig()
    f, steps, truth = _weak_run(cfg, 0.2)
    centre = lambda s: s.box_xywh[0] + s.box_xywh[2] / 2
    assert all(s.state is FollowState.COASTING for s in steps)  # a weak box is no sighting...
    assert all(s.filter_update.accepted for s in steps)  # ...but it moves the filter
    assert abs(centre(steps[-1]) - truth[-1]) < 25.0  # 120 px moved: the filtered box went with it
    assert steps[-1].coast_time_s == pytest.approx(1.0)  # time since the last strong box: the coasting slows down
    # without weak boxes the same frames leave the prediction behind
    off = ControlConfig()
    off.state_machine.weak_min_score = 0.0
    _, steps_off, _ = _weak_run(off, 0.2)
    assert not any(s.filter_update.accepted for s in steps_off)
    assert abs(centre(steps_off[-1]) - truth[-1]) > 80.0


def test_weak_boxes_are_gated_tightly_time_limited_and_a_strong_box_resumes_following() -> None:
    cfg = ControlConfig()
    # a weak box 75 px off the prediction is not taken, though a strong one there would be
    _, steps, _ = _weak_run(cfg, 0.2, jump_px=75.0, frames=1)
    assert not steps[0].filter_update.accepted and "weak box" in steps[0].filter_update.reason
    _, strong, _ = _weak_run(cfg, 0.9, jump_px=75.0, frames=1)
    assert strong[0].filter_update.accepted
    # below weak_min_score: a miss
    _, steps, _ = _weak_run(cfg, 0.1, frames=1)
    assert not steps[0].filter_update.accepted
    # weak boxes alone keep moving the filter for weak_max_s, then the track is lost at coast_timeout_s
    sm = cfg.state_machine
    f, steps, _ = _weak_run(cfg, 0.2, frames=int((sm.coast_timeout_s + 0.5) / 0.05))
    used = [round(0.05 * (i + 1), 2) for i, s in enumerate(steps) if s.filter_update and s.filter_update.accepted]
    assert max(used) == pytest.approx(sm.weak_max_s, abs=0.051)
    lost = next(i for i, s in enumerate(steps) if s.state is FollowState.LOST)
    assert 0.05 * (lost + 1) == pytest.approx(sm.coast_timeout_s, abs=0.11)  # coasting from the first weak box on
    # a strong box after weak ones: following again
    f, steps, _ = _weak_run(cfg, 0.2, frames=10)
    box = steps[-1].box_xywh
    step = f.step(0.05 * 16, box, 0.9, VehicleTelemetry(), intrinsics=CAM)
    assert step.state is FollowState.FOLLOWING and step.coast_time_s == 0.0
