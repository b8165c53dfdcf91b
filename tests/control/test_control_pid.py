"""PID block: anti-windup recovery, derivative on measurement, deadband, slew limit, bad inputs."""
from __future__ import annotations

import math

import numpy as np
import pytest

from control.config import PidGains
from control.pid import PidController, apply_deadband, rate_limit
from control.soft_start import SoftStart


def test_anti_windup_recovers_quickly_after_saturation() -> None:
    gains = PidGains(kp=1.0, ki=2.0, kd=0.0, derivative_filter_tau_s=0.1)
    pid = PidController(gains, output_limit=1.0)
    for _ in range(1000):  # 10 s saturated by a large error
        assert pid.update(10.0, 0.0, 0.01) <= 1.0
    assert pid.output == 1.0
    assert abs(gains.ki * pid.integral) <= 1.0
    # error reverses: the output must leave saturation and go negative within a short time
    steps = 0
    while pid.update(-0.5, 0.0, 0.01) > 0.0:
        steps += 1
        assert steps < 100
    assert steps * 0.01 < 0.6


def test_integrator_does_not_wind_against_the_slew_limit() -> None:
    pid = PidController(PidGains(kp=0.1, ki=1.0), output_limit=5.0, max_output_rate=0.5)
    for _ in range(200):  # 2 s: slew allows only 1.0 of output growth
        pid.update(3.0, 0.0, 0.01)
    assert pid.output == pytest.approx(1.0, abs=1e-6)
    assert pid.integral < 1.5  # not the 6.0 a free integrator would have


def test_derivative_acts_on_measurement_not_setpoint() -> None:
    pid = PidController(PidGains(kp=0.0, ki=0.0, kd=1.0, derivative_filter_tau_s=0.05), output_limit=100.0)
    pid.update(0.0, 0.0, 0.01)
    assert pid.update(50.0, 0.0, 0.01) == 0.0  # setpoint step: no kick
    outs = [pid.update(50.0, 0.01 * i, 0.01) for i in range(1, 50)]  # measurement rises at 1 unit/s
    assert outs[-1] == pytest.approx(-1.0, abs=0.05)  # filtered -kd * d(measurement)/dt
    assert all(b <= a + 1e-12 for a, b in zip(outs, outs[1:]))  # smooth first-order approach


def test_deadband_is_continuous() -> None:
    assert apply_deadband(0.4, 0.5) == 0.0 and apply_deadband(-0.5, 0.5) == 0.0
    assert apply_deadband(0.6, 0.5) == pytest.approx(0.1) and apply_deadband(-0.6, 0.5) == pytest.approx(-0.1)
    pid = PidController(PidGains(kp=2.0), output_limit=10.0, deadband=0.5)
    assert pid.update(0.3, 0.0, 0.1) == 0.0
    assert pid.update(0.7, 0.0, 0.1) == pytest.approx(0.4)


def test_slew_limit_and_dt_zero() -> None:
    pid = PidController(PidGains(kp=100.0), output_limit=10.0, max_output_rate=2.0)
    assert pid.update(1.0, 0.0, 0.1) == pytest.approx(0.2)
    assert pid.update(1.0, 0.0, 0.0) == pytest.approx(0.2)
    assert pid.update(1.0, 0.0, 0.5) == pytest.approx(1.2)
    assert rate_limit(0.0, 5.0, 2.0, 0.5) == 1.0 and rate_limit(0.0, -5.0, 2.0, 0.5) == -1.0


def test_any_input_gives_a_bounded_finite_output() -> None:
    rng = np.random.default_rng(5)
    specials = [math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0]
    pid = PidController(PidGains(kp=3.0, ki=1.0, kd=0.5), output_limit=2.0, deadband=0.1, max_output_rate=4.0)
    for _ in range(5000):
        sp, pv = (rng.choice(specials) if rng.random() < 0.1 else rng.normal(0, 100) for _ in range(2))
        dt = rng.choice([math.nan, -0.1, 0.0, 1e-9, 5.0]) if rng.random() < 0.1 else rng.uniform(0.0, 0.2)
        limit = rng.choice([None, 0.0, 0.5, 10.0])
        out = pid.update(float(sp), float(pv), float(dt), limit)
        assert math.isfinite(out)
        assert abs(out) <= min(2.0, 2.0 if limit is None else limit) + 1e-12


def test_soft_start_ramp() -> None:
    ramp = SoftStart(1.0)
    assert ramp.scale(5.0) == 0.0  # not engaged
    ramp.engage(10.0)
    assert ramp.scale(10.0) == 0.0 and ramp.scale(10.25) == pytest.approx(0.25) and ramp.scale(12.0) == 1.0
    assert SoftStart(0.0).scale(0.0) == 0.0 and (r := SoftStart(0.0)).engage(1.0) is None and r.scale(1.0) == 1.0
    with pytest.raises(ValueError):
        SoftStart(-1.0)
