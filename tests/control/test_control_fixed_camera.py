"""Fixed camera (issue 14): the framing guard's tilt model, the follower without gimbal commands, the mount pitch."""
from __future__ import annotations

import math
from dataclasses import replace

import pytest

from control.camera_model import CameraIntrinsics
from control.config import ControlConfig, FramingConfig
from control.follow import Follower
from control.framing import GRAVITY_M_S2, framing_bound, recommended_fixed_pitch_deg, steady_tilt_rad
from control.state_machine import FollowState
from control.telemetry import VehicleTelemetry

CAM = CameraIntrinsics.from_fov(640, 360, math.radians(70))  # vfov about 43 deg
CFG = FramingConfig(margin_deg=4.0, velocity_response_s=1.0, drag_per_s=0.4, max_tilt_deg=35.0)


def box_at_elevation(elevation_deg: float, height_px: float = 40.0) -> tuple[float, float, float, float]:
    """A box centred horizontally whose centre is ``elevation_deg`` below the optical axis."""
    _, v = CAM.angles_to_pixel(0.0, math.radians(elevation_deg))
    return (300.0, v - height_px / 2, 40.0, height_px)


def predicted_top_after(bound_speed: float, box, pitch_rad: float, speed: float) -> float:
    """Where the model puts the box's top edge (rad below the axis) once the vehicle flies ``bound_speed``."""
    accel = (bound_speed - speed) / CFG.velocity_response_s
    tilt_after = steady_tilt_rad(accel, speed, CFG.drag_per_s)
    _, top = CAM.pixel_to_angles(320.0, box[1])
    return top - (tilt_after - (-pitch_rad))


def test_the_largest_allowed_speed_puts_the_box_top_at_the_margin() -> None:
    box = box_at_elevation(0.0)
    pitch, speed = math.radians(-5.0), 2.0
    b = framing_bound(CFG, box, CAM, pitch, speed)
    assert b is not None and b.max_m_s > speed
    top_limit = -(math.atan(CAM.cy_px / CAM.fy_px) - CFG.margin_rad)
    assert predicted_top_after(b.max_m_s, box, pitch, speed) == pytest.approx(top_limit, abs=1e-9)


def test_the_guard_reads_a_climbing_vehicles_smaller_tilt_as_cruise_not_braking() -> None:
    # PX4 SIH's drag acts on all three axes: climbing at 1.3 m/s it held 5.1 m/s at 24 deg where the level model
    # needs 28, and a guard with the level model read the difference as braking and held the speed back.
    speed, climb, drag = 5.1, 1.3, 0.98
    cfg = replace(CFG, drag_per_s=drag, vertical_drag_per_s=1.0)
    tilt_now = steady_tilt_rad(0.0, speed, drag, climb, 1.0)  # cruising (no acceleration), climbing
    assert math.degrees(tilt_now) == pytest.approx(24.1, abs=0.5)
    box = box_at_elevation(0.0)
    b = framing_bound(cfg, box, CAM, -tilt_now, speed, climb)
    # the acceleration the airframe really gets at the largest tilt the box allows
    up = GRAVITY_M_S2 + 1.0 * climb
    a_true = up * math.tan(min(tilt_now + b.room_down_rad, cfg.max_tilt_rad)) - drag * speed
    assert b.max_m_s == pytest.approx(speed + cfg.velocity_response_s * a_true, abs=1e-9)
    level_model = framing_bound(replace(cfg, vertical_drag_per_s=0.0), box, CAM, -tilt_now, speed, climb)
    assert b.max_m_s - level_model.max_m_s > 0.8  # the level model held the command back by 0.9 m/s
    assert framing_bound(cfg, box, CAM, -tilt_now, speed, 0.0).max_m_s == pytest.approx(level_model.max_m_s)


def test_a_box_near_the_top_allows_less_acceleration_than_one_near_the_centre() -> None:
    low = framing_bound(CFG, box_at_elevation(5.0), CAM, 0.0, 3.0)
    high = framing_bound(CFG, box_at_elevation(-12.0), CAM, 0.0, 3.0)
    assert high.max_m_s < low.max_m_s
    assert high.room_down_rad < low.room_down_rad


def test_the_guard_never_brakes_or_speeds_up_for_framing() -> None:
    # A box already beyond the top margin: no acceleration allowed, but no forced braking either (braking for a
    # receding target that rises in the image would make it recede further).
    b = framing_bound(CFG, box_at_elevation(-19.0), CAM, math.radians(-10.0), 4.0)
    assert b.room_down_rad < 0.0
    assert b.max_m_s == pytest.approx(4.0)
    # Nose-down and the box beyond the bottom margin: the tilt must grow, yet no speed-up is forced.
    b = framing_bound(CFG, box_at_elevation(19.0), CAM, math.radians(-20.0), 4.0)
    assert b.room_up_rad < 0.0
    assert b.min_m_s == pytest.approx(4.0)


def test_a_box_taller_than_the_window_is_not_constrained() -> None:
    assert framing_bound(CFG, (300.0, 5.0, 40.0, 350.0), CAM, 0.0, 0.0) is None


def test_drag_lowers_the_allowed_speed_at_the_same_tilt() -> None:
    box = box_at_elevation(0.0)
    no_drag = framing_bound(replace(CFG, drag_per_s=0.0), box, CAM, 0.0, 5.0)
    drag = framing_bound(CFG, box, CAM, 0.0, 5.0)
    assert drag.max_m_s < no_drag.max_m_s


def test_recommended_mount_pitch() -> None:
    assert recommended_fixed_pitch_deg(25.0, 25.0, 6.0, 0.0) == pytest.approx(-45.0)
    cruise = math.degrees(math.atan(0.4 * 6.0 / GRAVITY_M_S2))
    assert recommended_fixed_pitch_deg(25.0, 25.0, 6.0, 0.4) == pytest.approx(-45.0 + cruise / 2)
    with pytest.raises(ValueError, match="height_m"):
        recommended_fixed_pitch_deg(0.0, 25.0, 6.0, 0.4)


def _following(cfg: ControlConfig, box) -> tuple[Follower, float]:
    f = Follower(cfg)
    f.start(0.0)
    t = 0.0
    for _ in range(cfg.state_machine.acquire_frames + 25):  # past the soft start
        t += 0.066
        step = f.step(t, box, 0.9, VehicleTelemetry(gimbal_pitch_rad=cfg.camera.fixed_pitch_rad), intrinsics=CAM)
    assert step.state is FollowState.FOLLOWING
    return f, t


def fixed_config(**framing) -> ControlConfig:
    base = ControlConfig()
    return replace(base, camera=replace(base.camera, mount="fixed", fixed_pitch_deg=-40.0),
                   follow=replace(base.follow, distance_source="ground_plane", desired_distance_m=10.0),
                   height=replace(base.height, desired_height_m=10.0),
                   framing=replace(base.framing, **framing))


def test_a_fixed_camera_follower_sends_no_gimbal_command() -> None:
    f, t = _following(fixed_config(), box_at_elevation(0.0))
    step = f.step(t + 0.066, box_at_elevation(0.0), 0.9, VehicleTelemetry(gimbal_pitch_rad=math.radians(-40.0)),
                  intrinsics=CAM)
    assert step.command.gimbal_mode == "none"
    hold = f._hold("test", VehicleTelemetry(gimbal_pitch_rad=math.radians(-40.0)))
    assert hold.gimbal_mode == "none"


def test_the_guard_holds_back_the_forward_speed_of_a_fixed_camera() -> None:
    # A target far ahead (distance error: full speed forward) whose box is already near the top edge.
    box = box_at_elevation(-14.0)
    tel = VehicleTelemetry(gimbal_pitch_rad=math.radians(-40.0), pitch_rad=math.radians(-3.0))
    guarded, t = _following(fixed_config(), box)
    free, _ = _following(fixed_config(enabled=False), box)
    g = guarded.step(t + 0.066, box, 0.9, tel, intrinsics=CAM)
    u = free.step(t + 0.066, box, 0.9, tel, intrinsics=CAM)
    assert u.command.vx_body_m_s > 0.5
    assert g.command.vx_body_m_s < u.command.vx_body_m_s - 0.3
    assert "framing" in g.command.reason
    assert guarded.last_framing is not None


def test_use_fixed_camera_switches_the_mount() -> None:
    f = Follower(ControlConfig())
    assert not f.fixed_camera
    f.use_fixed_camera()
    assert f.fixed_camera and f.config.camera.mount == "fixed"


def test_the_guard_holds_and_does_not_ratchet_down_when_the_vehicle_flies_below_its_command() -> None:
    # PX4 SIH flies ~10 % below a forward speed command against drag. With the target's box pinned near the top
    # edge (no tilt to spare), a bound taken from the measured speed alone fell every frame (measured on PX4 SITL:
    # 4.3 -> 1.3 m/s in 10 s while the target drove away at 6 m/s).
    box = box_at_elevation(-17.0)
    f, t = _following(fixed_config(), box_at_elevation(0.0))
    north, speed, outputs = 0.0, 4.0, []
    for _ in range(60):
        t += 0.066
        north += speed * 0.066
        tel = VehicleTelemetry(gimbal_pitch_rad=math.radians(-40.0), pitch_rad=0.0, north_m=north)
        vx = f.step(t, box, 0.9, tel, intrinsics=CAM).command.vx_body_m_s
        outputs.append(vx)
        speed = 0.9 * vx  # the autopilot's steady deficit
    held = outputs[20:]
    # It holds the speed it reached (which depends on the engagement blend and the jerk limit: 0.45 m/s with the
    # defaults, 0.83 m/s without the jerk limit); ratcheting took it towards 0.
    assert min(held) > 0.3 and max(held) - min(held) < 0.05, outputs


def test_framing_by_height_climbs_for_a_box_near_the_top_and_comes_back_down() -> None:
    from control.framing import FramingBound, FramingHeight

    cfg = replace(CFG, max_height_offset_m=8.0, height_offset_rate_m_s=2.0, comfort_deg=6.0)
    h = FramingHeight(cfg)
    crowded_top = FramingBound(0.0, 1.0, room_down_rad=math.radians(0.0), room_up_rad=math.radians(20.0))
    for _ in range(100):
        h.update(crowded_top, 0.1)
    assert h.offset_m == pytest.approx(8.0)  # 2 m/s for 10 s, bounded at 8 m
    centred = FramingBound(0.0, 1.0, room_down_rad=math.radians(12.0), room_up_rad=math.radians(12.0))
    assert h.update(centred, 1.0) == pytest.approx(8.0)  # nothing crowded: the offset holds
    crowded_bottom = FramingBound(0.0, 1.0, room_down_rad=math.radians(20.0), room_up_rad=math.radians(3.0))
    h.update(crowded_bottom, 1.0)
    assert h.offset_m == pytest.approx(8.0 - 2.0 * 0.5)  # half-way into the band: half the rate
    for _ in range(100):
        h.update(crowded_bottom, 0.1)
    assert h.offset_m == 0.0  # never below the desired height
    off = FramingHeight(CFG)  # max_height_offset_m 0: off
    off.update(crowded_top, 10.0)
    assert off.offset_m == 0.0
