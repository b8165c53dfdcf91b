"""Command smoothness and latency on hand-computed records: yaw-rate zero crossings, RMS jerk, saturation
against the configured limits, per-stage latency percentiles."""
from __future__ import annotations

import math

import numpy as np
import pytest

from app.flight_record import read_record
from report_records import default_control_config, make_frame
from sim_replay.report import compute_metrics
from sim_replay.report.smoothness import second_derivative, zero_crossings

DT = 0.25


def _metrics(record_path, commands, times=None, **kw):
    times = times if times is not None else [i * DT for i in range(len(commands))]
    frames = [make_frame(i, t, command=c) for i, (t, c) in enumerate(zip(times, commands))]
    return compute_metrics(read_record(record_path(frames, **kw)))


def test_yaw_rate_zero_crossings_ignore_small_rates(record_path):
    yaw = [0.1, 0.01, 0.2, -0.1, -0.015, 0.05, 0.05, -0.03, 0.0]  # kept signs + + - + + -: 3 changes
    s = _metrics(record_path, [{"yaw_rate_rad_s": v} for v in yaw]).smoothness
    assert s.yaw_rate_zero_crossings == 3
    assert s.yaw_rate_zero_crossings_per_min == pytest.approx(3 / (8 * DT / 60.0))
    # a rate that dithers inside the +-0.02 rad/s band is not a crossing
    assert zero_crossings(np.array([0.019, -0.019, 0.019, -0.019])) == 0


def test_velocity_and_yaw_jerk_rms(record_path):
    n = 8
    # vx = i^2 (second difference 2 per step^2): jerk 2 / DT^2 everywhere; vy = vz = 0; yaw rate linear: 0
    cmds = [{"vx_body_m_s": float(i * i) * 0.01, "yaw_rate_rad_s": 0.05 * i} for i in range(n)]
    s = _metrics(record_path, cmds).smoothness
    assert s.velocity_jerk_rms_m_s3 == pytest.approx(0.02 / DT ** 2)
    assert s.yaw_rate_jerk_rms_rad_s3 == pytest.approx(0.0, abs=1e-9)
    # alternating yaw rate +-a: second difference 4a every step, jerk 4a / DT^2
    cmds = [{"yaw_rate_rad_s": 0.1 * (-1) ** i} for i in range(n)]
    assert _metrics(record_path, cmds).smoothness.yaw_rate_jerk_rms_rad_s3 == pytest.approx(0.4 / DT ** 2)


def test_second_derivative_uneven_steps_and_repeated_timestamps():
    t = np.array([0.0, 0.1, 0.3, 0.3, 0.6, 1.0])  # uneven, one repeated timestamp (dropped)
    v = 1.5 * t ** 2  # d2v/dt2 = 3 exactly, also for divided differences on uneven steps
    d2 = second_derivative(t, v)
    assert d2.shape == (3,) and np.allclose(d2, 3.0)
    vec = second_derivative(t, np.stack([v, -v, 0 * v], axis=1))
    assert vec.shape == (3, 3) and np.allclose(vec[:, 1], -3.0)
    assert second_derivative(t[:2], v[:2]).size == 0


def test_saturation_against_configured_limits(record_path):
    # defaults: 8 m/s horizontal, 2 m/s vertical, 60 deg/s yaw, gimbal 90 deg/s, pitch -90..20 deg
    cmds = [
        {"vx_body_m_s": 8.0},                                   # horizontal at limit
        {"vx_body_m_s": 4.8, "vy_body_m_s": -6.4},              # norm 8: at limit
        {"yaw_rate_rad_s": -math.radians(60.0)},                # yaw at limit
        {"vx_body_m_s": 7.9, "vz_body_m_s": 1.9},               # below every limit
        {"mode": "hold"},                                       # not a follow frame
        {"gimbal_mode": "angle", "gimbal_pitch_rad": math.radians(-90.0)},  # gimbal pitch at its lower limit
    ]
    s = _metrics(record_path, cmds).smoothness
    assert s.follow_frames == 5
    f = s.saturation_fraction
    assert f["horizontal_speed"] == pytest.approx(2 / 5)
    assert f["yaw_rate"] == pytest.approx(1 / 5)
    assert f["gimbal_pitch_angle"] == pytest.approx(1 / 5)
    assert f["vertical_speed"] == 0.0 and f["gimbal_pitch_rate"] == 0.0
    assert s.saturation_any_fraction == pytest.approx(4 / 5)


def test_saturation_follows_the_record_limits_and_names_missing_ones(record_path):
    cfg = default_control_config()
    cfg["limits"]["max_horizontal_speed_m_s"] = 3.0
    del cfg["limits"]["max_vertical_speed_m_s"]
    m = _metrics(record_path, [{"vx_body_m_s": 3.0}, {"vx_body_m_s": 1.0}], control_config=cfg)
    assert m.smoothness.saturation_fraction["horizontal_speed"] == pytest.approx(0.5)
    assert "vertical_speed" not in m.smoothness.saturation_fraction
    assert "max_vertical_speed_m_s" in m.unavailable["smoothness.saturation_fraction.vertical_speed"]


def test_latency_percentiles_per_stage(record_path):
    frames = [make_frame(i, i * 0.1, latency={"tracker": float(i + 1), **({"send": 2.0} if i % 2 else {})})
              for i in range(100)]
    lat = compute_metrics(read_record(record_path(frames))).latency
    assert set(lat) == {"tracker", "send"}
    assert lat["tracker"].frames == 100
    assert lat["tracker"].p50_ms == pytest.approx(50.5)
    assert lat["tracker"].p99_ms == pytest.approx(99.01)
    assert lat["send"].frames == 50 and lat["send"].p99_ms == pytest.approx(2.0)
