"""The mock's horizontal velocity models: first-order, and shaped as ArduPilot's position controller flies a GUIDED
velocity (jerk-limited path, then tracking lag), and the fit that picks one from a calibration measurement."""
from __future__ import annotations

import math

import pytest

from sim_replay.flights.calibration import (CalibrationPlan, Measurement, fit_velocity_model,
                                            simulate_velocity_response)
from sim_replay.mock_autopilot.config import DynamicsConfig
from sim_replay.mock_autopilot.dynamics import MultirotorModel, VehicleState

SHAPED = {"velocity_model": "shaped", "velocity_time_constant_s": 0.15, "max_horizontal_accel_m_s2": 2.5,
          "velocity_shaping_jerk_m_s3": 5.0}


def _fly(dynamics: dict, command, duration_s: float, dt: float = 0.01) -> list[tuple[float, float, float]]:
    """(t, north speed, north acceleration) samples of a hovering vehicle flying ``command(t)`` north (m/s)."""
    model = MultirotorModel(DynamicsConfig(**dynamics), VehicleState(position_ned_m=[0.0, 0.0, -20.0],
                                                                      on_ground=False))
    out, t, v = [], 0.0, 0.0
    while t < duration_s:
        model.set_target((command(t), 0.0, 0.0), 0.0)
        model.step(dt, True)
        t += dt
        nv = model.state.velocity_ned_m_s[0]
        out.append((t, nv, (nv - v) / dt))
        v = nv
    return out


def test_shaped_path_respects_its_acceleration_and_jerk_limits() -> None:
    model = MultirotorModel(DynamicsConfig(**SHAPED), VehicleState(position_ned_m=[0.0, 0.0, -20.0], on_ground=False))
    accels, dt = [], 0.01
    for k in range(800):
        model.set_target((5.0 if k < 400 else 0.0, 0.0, 0.0), 0.0)
        model.step(dt, True)
        accels.append(model.path_accel_ne_m_s2[0])
    assert max(abs(a) for a in accels) <= 2.5 + 1e-9
    jerks = [abs(b - a) / dt for a, b in zip(accels, accels[1:])]
    assert max(jerks) <= 5.0 + 1e-6
    assert model.path_velocity_ne_m_s[0] == pytest.approx(0.0, abs=0.05)  # stopped again, no overshoot left


def test_shaped_model_lags_a_ramp_by_accel_over_jerk_plus_tracking_but_a_step_by_speed_over_accel() -> None:
    # ArduPilot's linear region: time constant accel / jerk (0.5 s), plus the airframe's 0.15 s; a first-order model
    # with the same 63 % step rise lags a ramp by most of that rise time.
    shaped = simulate_velocity_response(SHAPED)
    first = simulate_velocity_response({"velocity_time_constant_s": shaped.rise_s, "max_horizontal_accel_m_s2": 6.0})
    assert shaped.ramp_lag_s == pytest.approx(2.5 / 5.0 + 0.15, abs=0.05)
    assert shaped.rise_s == pytest.approx(0.632 * 5.0 / 2.5 + 2.5 / (2 * 5.0) + 0.15, abs=0.15)
    assert first.ramp_lag_s > 0.8 * shaped.rise_s
    assert first.ramp_lag_s > 2.0 * shaped.ramp_lag_s


def test_shaped_model_settles_on_the_command_without_overshoot() -> None:
    samples = _fly(SHAPED, lambda t: 4.0, 8.0)
    assert max(v for _, v, _ in samples) <= 4.0 * 1.02
    assert samples[-1][1] == pytest.approx(4.0, abs=0.02)


PI = {"velocity_model": "pi", "velocity_time_constant_s": 0.1, "max_horizontal_accel_m_s2": 9.81,
      "velocity_p_gain_per_s": 1.6, "velocity_i_gain_per_s2": 0.5, "drag_per_s": 0.94}


def _measured(response, drag_per_s: float = 0.0) -> Measurement:
    """The calibration measurement a vehicle with ``response`` gives (cruise tilt from its drag)."""
    tilt = math.degrees(math.atan(drag_per_s * response.steady_m_s / 9.80665))
    return Measurement(velocity_rise_s=response.rise_s, velocity_steady_m_s=response.steady_m_s,
                       cruise_tilt_deg=tilt, peak_tilt_deg=response.peak_tilt_deg, stop_time_s=response.stop_s,
                       peak_brake_tilt_deg=response.peak_brake_tilt_deg, ramp_lag_s=response.ramp_lag_s)


def test_pi_model_flies_below_its_command_against_drag_and_brakes_slowly() -> None:
    # PX4 SIH's signature: a drag the integral only slowly makes up (4.46 m/s after 10 s at 5 m/s) and, once the
    # integral has wound up against that drag, a slow stop (4.9 s from 5 m/s) that a first-order model cannot show.
    pi = simulate_velocity_response(PI)
    assert 4.3 < pi.steady_m_s < 4.95
    assert 4.0 < pi.stop_s < 6.5
    first = simulate_velocity_response({"velocity_time_constant_s": pi.rise_s, "max_horizontal_accel_m_s2": 9.81,
                                        "drag_per_s": 0.94})
    assert first.stop_s < 0.6 * pi.stop_s
    long = _fly(PI, lambda t: 5.0, 40.0)
    assert long[-1][1] == pytest.approx(5.0, abs=0.05)  # the integral catches up in the end


@pytest.mark.parametrize("truth", [SHAPED, {"velocity_model": "shaped", "velocity_time_constant_s": 0.05,
                                            "max_horizontal_accel_m_s2": 3.5, "velocity_shaping_jerk_m_s3": 8.0}, PI])
def test_fit_recovers_a_model_from_its_response(truth: dict) -> None:
    drag = float(truth.get("drag_per_s", 0.0))
    got = simulate_velocity_response(truth)
    fitted = fit_velocity_model(_measured(got, drag))
    assert fitted is not None and fitted["velocity_model"] == truth["velocity_model"]
    again = simulate_velocity_response({**fitted, "drag_per_s": drag})
    for a, b in ((again.rise_s, got.rise_s), (again.stop_s, got.stop_s), (again.ramp_lag_s, got.ramp_lag_s),
                 (again.steady_m_s, got.steady_m_s)):
        assert a == pytest.approx(b, rel=0.08, abs=0.05)


def test_fit_keeps_the_first_order_model_when_the_ramp_lags_by_the_rise_time() -> None:
    truth = {"velocity_time_constant_s": 0.9, "max_horizontal_accel_m_s2": 7.0}
    got = simulate_velocity_response(truth)
    fitted = fit_velocity_model(_measured(got))
    assert fitted == {"velocity_model": "first_order", "velocity_time_constant_s": round(got.rise_s, 2),
                      "steady_speed_ratio": round(min(1.0, got.steady_m_s / 5.0), 3)}


def test_unknown_velocity_model_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="velocity_model 'second_order'"):
        DynamicsConfig(velocity_model="second_order")


def test_fit_needs_all_three_measurements() -> None:
    assert fit_velocity_model(Measurement(velocity_rise_s=1.6, stop_time_s=2.2)) is None
    assert fit_velocity_model(Measurement(velocity_rise_s=1.6, stop_time_s=2.2, ramp_lag_s=math.nan)) is None
