"""Mock-vs-real calibration (issue 14, item 5): the comparison, the keys it suggests, and the measurement itself
flown over a real MAVLink link against the mock (the same code measures a SITL)."""
from __future__ import annotations

import dataclasses
import math

import pytest

from app.commands.calibrate_mock import link_config
from sim_replay.flights.calibration import (CalibrationPlan, Measurement, compare, format_table, measure,
                                            mock_dynamics_from, simulate_velocity_response)
from sim_replay.flights.loopback import loopback_vehicle
from sim_replay.mock_autopilot import GimbalModelConfig, MockConfig
from sim_replay.mock_autopilot.config import CALIBRATED_DYNAMICS, calibrated_dynamics


def test_compare_applies_each_tolerance() -> None:
    mock = Measurement(takeoff_disarmed_refused=True, velocity_rise_s=1.3, cruise_tilt_deg=10.0, loss_mode="GUIDED")
    real = Measurement(takeoff_disarmed_refused=True, velocity_rise_s=1.66, cruise_tilt_deg=12.5, loss_mode="RTL")
    rows = {r.quantity: r for r in compare(mock, real)}
    assert rows["takeoff_disarmed_refused"].agrees is True
    assert rows["velocity_rise_s"].agrees is True  # 0.36 s off, within 25 % of 1.66 s
    assert rows["cruise_tilt_deg"].agrees is False  # 2.5 deg off, 2 deg allowed
    assert rows["loss_mode"].agrees is False
    assert rows["gimbal_step_s"].agrees is None  # not measured
    table = format_table(list(rows.values()))
    assert "| cruise_tilt_deg | 10.00 | 12.50 | ±2 | **no** |" in table


def test_suggested_keys_reproduce_the_measured_drag() -> None:
    real = Measurement(velocity_rise_s=1.66, velocity_steady_m_s=5.0, cruise_tilt_deg=11.64, yaw_rise_s=0.35,
                       peak_tilt_deg=20.7)
    keys = mock_dynamics_from(real)
    assert keys["dynamics.drag_per_s"] == pytest.approx(9.80665 * math.tan(math.radians(11.64)) / 5.0, abs=1e-3)
    assert keys["framing.velocity_response_s"] == pytest.approx(1.66 + 0.5)
    # the lead: the vehicle's velocity response and the target-velocity estimate's lag (0.5 s by default)
    assert keys["follow.target_accel_feedforward_s"] == pytest.approx(1.66 + 0.5)
    assert set(CALIBRATED_DYNAMICS) == {"ardupilot", "px4"}
    assert calibrated_dynamics("px4").drag_per_s == CALIBRATED_DYNAMICS["px4"]["drag_per_s"]


@pytest.mark.slow
def test_measure_recovers_the_mocks_own_dynamics() -> None:
    # The calibration flown over UDP against the mock whose dynamics are known: what it measures must be them.
    dyn = dataclasses.replace(calibrated_dynamics("ardupilot"), vertical_drag_per_s=1.0)
    config = MockConfig(personality="ardupilot", speedup=1.0, gimbal=GimbalModelConfig(protocol="none"), dynamics=dyn)
    plan = CalibrationPlan(height_m=5.0, step_hold_s=7.0, stop_hold_s=4.0, yaw_hold_s=2.5, loss_watch_s=6.0)
    with loopback_vehicle(config, lambda url: link_config(url, 1)) as (_, link):
        m = measure(link, plan)
    assert m.takeoff_disarmed_refused is True
    assert m.velocity_steady_m_s == pytest.approx(5.0, abs=0.3)
    assert m.drag_per_s == pytest.approx(dyn.drag_per_s, abs=0.06)
    # climbing at 1.5 m/s against the vertical drag, the same speed is held with less tilt
    assert m.climb_rate_measured_m_s == pytest.approx(1.5, abs=0.2)
    assert m.climb_tilt_deg < m.cruise_tilt_deg
    assert m.vertical_drag_per_s == pytest.approx(1.0, abs=0.35)
    model = simulate_velocity_response(CALIBRATED_DYNAMICS["ardupilot"], plan)
    assert m.velocity_rise_s == pytest.approx(model.rise_s, rel=0.2)
    assert m.stop_time_s == pytest.approx(model.stop_s, rel=0.25)
    assert m.ramp_lag_s == pytest.approx(model.ramp_lag_s, abs=0.2)
    assert m.ramp_lag_s < 0.6 * m.velocity_rise_s  # ArduPilot's shaped path: a ramp costs less than a step
    assert m.yaw_steady_deg_s == pytest.approx(30.0, abs=2.0)
    assert m.gimbal_step_s is None  # no gimbal
    assert m.loss_mode == "GUIDED" and m.loss_stop_s is not None  # GUID_TIMEOUT: stops, stays in GUIDED


def test_suggested_keys_with_a_ramp_lead_by_the_ramp_lag_and_fit_the_shaped_model() -> None:
    # ArduPilot SITL: a 5 m/s step rises in 1.67 s but a 1.5 m/s^2 ramp is flown only ~0.5 s late: the lead is the
    # ramp's lag, and only a shaped (jerk-limited) model reproduces both.
    real = Measurement(velocity_rise_s=1.67, stop_time_s=2.27, ramp_lag_s=0.5, velocity_steady_m_s=5.0,
                       cruise_tilt_deg=11.6, peak_tilt_deg=20.8)
    keys = mock_dynamics_from(real, velocity_estimate_lag_s=0.5)
    assert keys["follow.target_accel_feedforward_s"] == 1.0
    assert keys["framing.velocity_response_s"] == 1.0  # the guard predicts the loop's regime: the same lag
    assert "dynamics.velocity_shaping_jerk_m_s3" in keys
    assert keys["dynamics.max_horizontal_accel_m_s2"] < 4.0  # the path's limit, not the peak tilt's


def test_vertical_drag_comes_from_the_smaller_tilt_while_climbing() -> None:
    # level: g tan(11.6 deg) = drag x 5 m/s; climbing at 1.5 m/s with k = 1: (g + 1.5) tan(climb tilt) = drag x 5
    drag = 9.80665 * math.tan(math.radians(11.6)) / 5.0
    climb_tilt = math.degrees(math.atan(drag * 5.0 / (9.80665 + 1.5)))
    m = Measurement(velocity_steady_m_s=5.0, cruise_tilt_deg=11.6, climb_speed_m_s=5.0, climb_rate_measured_m_s=1.5,
                    climb_tilt_deg=climb_tilt)
    assert m.vertical_drag_per_s == pytest.approx(1.0, abs=1e-6)
    keys = mock_dynamics_from(m)
    assert keys["dynamics.vertical_drag_per_s"] == keys["framing.vertical_drag_per_s"] == pytest.approx(1.0)
    # no climb flown (or too slow to tell): not measured, and no key suggested
    assert Measurement(velocity_steady_m_s=5.0, cruise_tilt_deg=11.6).vertical_drag_per_s is None
    assert "framing.vertical_drag_per_s" not in mock_dynamics_from(Measurement(velocity_steady_m_s=5.0,
                                                                              cruise_tilt_deg=11.6))


@pytest.mark.slow
def test_measure_flies_px4_with_a_gimbal_to_the_end() -> None:
    # The gimbal step streamed no setpoints: PX4 left OFFBOARD for Return after COM_OF_LOSS_T and the next step
    # failed ("setpoint refused: ... flight mode is RTL").
    config = MockConfig(personality="px4", speedup=1.0, gimbal=GimbalModelConfig(protocol="v2"))
    plan = CalibrationPlan(height_m=5.0, step_hold_s=3.0, stop_hold_s=2.0, climb_hold_s=2.5, yaw_hold_s=1.5,
                           loss_watch_s=3.0)
    with loopback_vehicle(config, lambda url: link_config(url, 1)) as (_, link):
        m = measure(link, plan)
    assert m.gimbal_step_s is not None and m.gimbal_step_s < 3.0
    assert m.loss_mode == "RTL"  # the last step flown: PX4's offboard-loss failsafe without RC
