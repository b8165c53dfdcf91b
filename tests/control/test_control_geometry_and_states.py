"""Camera model geometry and the pure follow state machine."""
from __future__ import annotations

import math

import numpy as np
import pytest

from control.camera_model import CameraIntrinsics, camera_ray_ned, ground_intersection_ned, wrap_angle_rad
from control.config import StateMachineConfig
from control.state_machine import FollowState, FollowStateMachine

CAM = CameraIntrinsics.from_fov(640, 480, math.radians(90))


def test_intrinsics_from_fov_and_pixel_angles() -> None:
    assert CAM.fx_px == pytest.approx(320.0) and CAM.fy_px == pytest.approx(320.0)
    assert CAM.pixel_to_angles(640.0, 240.0) == pytest.approx((math.radians(45), 0.0))
    az, el = CAM.pixel_to_angles(100.0, 400.0)
    assert az < 0 and el > 0  # left of centre, below centre
    assert CAM.angles_to_pixel(az, el) == pytest.approx((100.0, 400.0))
    cam2 = CameraIntrinsics.from_fov(640, 480, math.radians(90), math.radians(60))
    assert cam2.fy_px == pytest.approx(240.0 / math.tan(math.radians(30)))
    with pytest.raises(ValueError):
        CameraIntrinsics.from_fov(640, 480, math.radians(200))
    with pytest.raises(ValueError):
        CameraIntrinsics(0, 480, 1.0, 1.0, 0.0, 0.0)


def test_camera_ray_in_ned_with_vehicle_and_gimbal_attitude() -> None:
    centre = (320.0, 240.0)
    # gimbal level, vehicle facing east: optical axis points east
    assert camera_ray_ned(CAM, *centre, 0.0, 0.0, math.pi / 2, 0.0, 0.0) == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)
    # gimbal pitched straight down: axis points down; image top points forward (north)
    assert camera_ray_ned(CAM, *centre, 0.0, 0.0, 0.0, -math.pi / 2, 0.0) == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)
    top = camera_ray_ned(CAM, 320.0, 0.0, 0.0, 0.0, 0.0, -math.pi / 2, 0.0)
    assert top[0] > 0.5
    # gimbal yawed right 90 deg on a north-facing vehicle: looks east; pixel right of centre -> south-east
    right = camera_ray_ned(CAM, 640.0, 240.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2)
    assert right == pytest.approx([-math.sqrt(0.5), math.sqrt(0.5), 0.0], abs=1e-12)
    # vehicle pitched nose-down 10 deg, level gimbal relative to the body: axis 10 deg below horizon
    ray = camera_ray_ned(CAM, *centre, 0.0, math.radians(-10), 0.0, 0.0, 0.0)
    assert math.degrees(math.asin(ray[2])) == pytest.approx(10.0)


def test_ground_intersection() -> None:
    ray = np.array([math.cos(math.radians(45)), 0.0, math.sin(math.radians(45))])
    assert ground_intersection_ned(ray, 10.0, math.radians(3)) == pytest.approx([10.0, 0.0, 10.0])
    assert ground_intersection_ned(np.array([1.0, 0.0, 0.01]), 10.0, math.radians(3)) is None
    assert ground_intersection_ned(ray, 0.0, math.radians(3)) is None
    assert wrap_angle_rad(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_rotation_moves_pixels_the_right_way() -> None:
    u, v = CAM.rotate_pixel(320.0, 240.0, math.radians(10), 0.0)
    assert u < 320.0 and v == pytest.approx(240.0)  # camera turns right: scene moves left
    u, v = CAM.rotate_pixel(320.0, 240.0, 0.0, math.radians(10))
    assert v > 240.0  # camera tilts up: scene moves down


def test_state_machine_full_cycle_with_reasons() -> None:
    cfg = StateMachineConfig(acquire_frames=3, coast_timeout_s=2.0, acquire_timeout_s=5.0)
    sm = FollowStateMachine(cfg)
    assert sm.state is FollowState.IDLE
    assert sm.update(0.0, True, 0.9) is None and sm.state is FollowState.IDLE
    assert sm.start(0.0).to_state is FollowState.ACQUIRING
    assert sm.update(0.1, True, 0.9) is None
    assert sm.update(0.2, True, 0.4) is None  # not confident: counter restarts
    assert sm.update(0.3, True, 0.9) is None and sm.update(0.4, True, 0.9) is None
    tr = sm.update(0.5, True, 0.9)
    assert tr.to_state is FollowState.FOLLOWING and "3 frames" in tr.reason
    tr = sm.update(0.6, False, 0.0, "no box")
    assert tr.to_state is FollowState.COASTING and tr.reason == "coasting: no box"
    tr = sm.update(1.5, True, 0.35)  # back within the coast time; low but above track_min_score
    assert tr.to_state is FollowState.FOLLOWING and "re-acquired after 0.90 s" in tr.reason
    sm.update(2.0, False, 0.0)
    assert sm.update(3.9, False, 0.0) is None
    tr = sm.update(4.0, False, 0.0)
    assert tr.to_state is FollowState.LOST and "2 s" in tr.reason
    assert sm.update(4.5, True, 0.35) is None  # not confident enough to re-acquire
    assert sm.update(5.0, True, 0.8).to_state is FollowState.ACQUIRING
    assert sm.update(11.0, False, 0.0).to_state is FollowState.LOST  # acquire timeout
    tr = sm.abort(11.1, "link to the autopilot lost")
    assert tr.from_state is FollowState.LOST and tr.to_state is FollowState.ABORTED
    assert sm.abort(11.2, "again") is None
    assert sm.update(11.3, True, 0.9) is None and sm.state is FollowState.ABORTED
    assert str(sm.stop(12.0)) == "aborted -> idle: follow stopped by operator"
    assert sm.stop(12.1) is None
