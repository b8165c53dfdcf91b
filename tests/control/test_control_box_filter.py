"""Box Kalman filter: convergence, gating, dropped frames / uneven dt, coasting, rotation compensation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from control.box_filter import BoxKalmanFilter
from control.camera_model import CameraIntrinsics
from control.config import FilterConfig


def truth(t: float) -> tuple[float, float, float, float]:
    """A box moving at (40, -25) px/s while growing 5 px/s (x, y, w, h)."""
    return (100.0 + 40.0 * t, 300.0 - 25.0 * t, 60.0 + 5.0 * t, 90.0 + 5.0 * t)


def noisy(rng, box, std=3.0):
    return tuple(np.asarray(box) + rng.normal(0.0, std, 4))


def center(box):
    return np.array([box[0] + box[2] / 2, box[1] + box[3] / 2])


def test_constant_velocity_target_with_noise_converges() -> None:
    rng = np.random.default_rng(1)
    f = BoxKalmanFilter()
    t = 0.0
    errors, raw_errors = [], []
    velocities = []
    while t < 6.0:
        measured = noisy(rng, truth(t))
        f.step(t, measured, 0.9)
        errors.append(np.linalg.norm(center(f.box_xywh) - center(truth(t))))
        raw_errors.append(np.linalg.norm(center(measured) - center(truth(t))))
        velocities.append(f.velocity_px_s)
        t += 1 / 30
    vx, vy = np.mean(velocities[-60:], axis=0)  # the centre moves at (40 + 5/2, -25 + 5/2) px/s
    assert vx == pytest.approx(42.5, abs=8.0) and vy == pytest.approx(-22.5, abs=8.0)
    assert np.mean(errors[-90:]) < 0.85 * np.mean(raw_errors[-90:])  # smoother than the raw boxes
    assert np.mean(errors[-90:]) < 3.5
    assert f.box_xywh[2] == pytest.approx(truth(t - 1 / 30)[2], abs=3.0)
    assert f.state.shape == (8,)
    assert f._kf.x.shape == (8, 1)  # column vectors throughout (filterpy 2.0.0 pitfall)


def warmed_up(rng, frames: int, config: FilterConfig | None = None) -> tuple[BoxKalmanFilter, float]:
    """A filter fed ``frames`` noisy truth boxes at 30 Hz; returns it and the next frame time (s)."""
    f = BoxKalmanFilter(config)
    t = 0.0
    for _ in range(frames):
        f.step(t, noisy(rng, truth(t), 1.0), 0.9)
        t += 1 / 30
    return f, t


def test_single_outlier_is_gated_and_does_not_move_the_estimate() -> None:
    rng = np.random.default_rng(2)
    f, t = warmed_up(rng, 60)
    before = f.predict_box(t)
    outlier = (truth(t)[0] + 150.0, truth(t)[1] - 120.0, 60.0, 90.0)
    result = f.step(t, outlier, 0.9)
    assert not result.accepted and result.reason.startswith("gated")
    assert result.mahalanobis_sq > f.config.gate_mahalanobis_sq
    assert np.allclose(f.box_xywh, before)
    assert f.coast_time_s() > 0.0  # a gated frame is a miss
    t += 1 / 30
    assert f.step(t, noisy(rng, truth(t), 1.0), 0.9).accepted
    assert f.coast_time_s() == 0.0


def test_dropped_frames_and_uneven_dt_are_handled() -> None:
    rng = np.random.default_rng(3)
    f = BoxKalmanFilter()
    t = 0.0
    worst = 0.0
    n = 0
    while t < 8.0:
        measured = rng.random() > 0.3  # 30% dropped frames
        f.step(t, noisy(rng, truth(t), 2.0) if measured else None, 0.8)
        if t > 2.0:
            worst = max(worst, float(np.linalg.norm(center(f.box_xywh) - center(truth(t)))))
        n += 1
        gap = 0.6 if n % 40 == 0 else rng.uniform(0.01, 0.15)  # jittery rate plus occasional long gaps
        t += gap
    assert worst < 12.0
    assert f.velocity_px_s[0] == pytest.approx(42.5, abs=25.0)


def test_coasting_reports_time_and_growing_uncertainty() -> None:
    f, t = warmed_up(np.random.default_rng(4), 30, FilterConfig(coast_velocity_tau_s=0.0))
    last = t - 1 / 30
    stds = []
    for _ in range(40):
        f.step(t, None)
        stds.append(f.position_std_px)
        assert f.coast_time_s() == pytest.approx(t - last)
        t += 1 / 30
    assert all(b > a for a, b in zip(stds, stds[1:]))
    # the prediction keeps moving with the estimated velocity (constant-velocity coasting)
    assert center(f.box_xywh)[0] == pytest.approx(center(truth(t - 1 / 30))[0], abs=6.0)


def test_coasting_rates_decay_with_the_coast_time_constant() -> None:
    """Default coasting: from the second missed frame the rate decays as exp(-t / tau); the box stops about
    rate x tau further on instead of running on."""
    tau = FilterConfig().coast_velocity_tau_s
    assert tau > 0.0
    f, t = warmed_up(np.random.default_rng(4), 30)
    f.step(t, None)  # the first miss: constant velocity
    v0, x0 = f.velocity_px_s[0], center(f.box_xywh)[0]
    assert v0 > 20.0
    for k in range(1, 61):  # 2 s more of misses
        f.step(t + k / 30, None)
    assert f.velocity_px_s[0] == pytest.approx(v0 * math.exp(-2.0 / tau), rel=1e-6)
    moved = center(f.box_xywh)[0] - x0
    assert moved == pytest.approx(v0 * tau * (1.0 - math.exp(-2.0 / tau)), rel=1e-6)
    assert moved < 0.3 * v0 * 2.0  # constant velocity would have moved v0 x 2 s
    # a measurement ends the decay: the next prediction is constant-velocity again
    f.step(t + 61 / 30, f.box_xywh)
    state = f.state
    assert center(f.predict_box(t + 62 / 30))[0] == pytest.approx(state[0] + state[4] / 30, abs=1e-9)


def test_predict_box_does_not_change_the_filter_and_extrapolates() -> None:
    f = BoxKalmanFilter()
    for i in range(30):
        f.step(i / 30, truth(i / 30), 1.0)
    state = f.state
    box = f.predict_box(1.5)
    assert np.array_equal(f.state, state)
    assert center(box)[0] == pytest.approx(center(truth(1.5))[0], abs=3.0)
    assert f.predict_box(0.0) == f.box_xywh  # the past gives the current estimate


def test_low_score_measurement_moves_the_estimate_less() -> None:
    moves = {}
    for score in (1.0, 0.2):
        f = BoxKalmanFilter()
        for i in range(30):
            f.step(i / 30, (100.0, 100.0, 50.0, 50.0), 1.0)
        f.step(1.0, (106.0, 100.0, 50.0, 50.0), score)
        moves[score] = f.box_xywh[0] - 100.0
    assert moves[1.0] > 2 * moves[0.2] > 0.0


def test_camera_rotation_compensation_keeps_a_static_target_static() -> None:
    """The camera yaws right at 0.3 rad/s: a static world point moves left in the image."""
    cam = CameraIntrinsics.from_fov(640, 480, math.radians(80))
    results = {}
    for compensate in (True, False):
        f = BoxKalmanFilter(FilterConfig(rotation_compensation=compensate, coast_velocity_tau_s=0.0))
        yaw = 0.0
        t = 0.0
        az0 = math.radians(10)
        for _ in range(20):
            u, v = cam.angles_to_pixel(az0 - yaw, 0.0)
            f.step(t, (u - 20, v - 30, 40, 60), 0.9, camera_yaw_rate_rad_s=0.3, intrinsics=cam)
            t += 0.1
            yaw += 0.3 * 0.1
        # after a 1 s occlusion, where does the filter expect the point?
        for _ in range(10):
            f.step(t, None, camera_yaw_rate_rad_s=0.3, intrinsics=cam)
            t += 0.1
            yaw += 0.3 * 0.1
        u_true, _ = cam.angles_to_pixel(az0 - (yaw - 0.03), 0.0)
        results[compensate] = (abs(center(f.box_xywh)[0] - u_true), abs(f.velocity_px_s[0]))
    # with compensation the filter sees a static target (small rate) and predicts it well
    assert results[True][1] < 20.0 and results[True][0] < 10.0
    assert results[False][1] > 100.0


def test_time_going_backwards_and_bad_boxes_raise() -> None:
    f = BoxKalmanFilter()
    with pytest.raises(RuntimeError, match="no target"):
        f.predict_box(0.0)
    f.step(1.0, (0, 0, 10, 10))
    with pytest.raises(ValueError, match="backwards"):
        f.predict(0.5)
    with pytest.raises(ValueError, match="not finite"):
        f.update((float("nan"), 0, 10, 10))
    with pytest.raises(ValueError, match="non-positive size"):
        f.update((0, 0, 0, 10))


def test_coasting_prediction_stays_within_the_image_plus_margin() -> None:
    # A target last seen moving fast to the right, then 20 s of misses (issue 14: the coasting box drifted to
    # x = +6,400 px and the controllers followed it).
    intr = CameraIntrinsics.from_fov(640, 480, math.radians(80.0))
    f = BoxKalmanFilter(FilterConfig(coast_velocity_tau_s=0.0))  # default prediction_margin_frac: 0.25
    t = 0.0
    for k in range(15):
        t = k / 15
        f.step(t, (200.0 + 300.0 * t, 250.0 - 150.0 * t, 40.0 + 20.0 * t, 40.0), intrinsics=intr)
    assert f.velocity_px_s[0] > 150.0
    for k in range(1, 301):
        f.step(t + k / 15, None, intrinsics=intr)
        cx, cy = center(f.box_xywh)
        assert -0.25 * 640 - 1e-6 <= cx <= 1.25 * 640 + 1e-6 and -0.25 * 480 - 1e-6 <= cy <= 1.25 * 480 + 1e-6
        assert 1.0 <= f.box_xywh[2] <= 2 * 640 and 1.0 <= f.box_xywh[3] <= 2 * 480
    assert center(f.box_xywh)[0] == pytest.approx(1.25 * 640)
    assert f.velocity_px_s[0] == 0.0  # no rate pushing further out at the bound
    # the tracker's prior (predict_box) is bounded the same way, however far ahead it looks
    far = f.predict_box(t + 1000.0)
    assert center(far)[0] <= 1.25 * 640 + 1e-6 and center(far)[1] >= -0.25 * 480 - 1e-6
    # a target seen again inside the image is taken back at once (the bound does not stick)
    f.step(t + 21.0, (500.0, 100.0, 60.0, 40.0), intrinsics=intr)
    f.step(t + 21.1, (500.0, 100.0, 60.0, 40.0), intrinsics=intr)
    assert center(f.box_xywh)[0] < 1.25 * 640
