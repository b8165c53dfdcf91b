"""The gimbal loop at slow frame rates (issue 14): against a real-time autopilot the loop runs at the rate the
machine processes frames, and a rate command acts for a whole frame interval and lags a frame. With the gain
per frame ``kp * dt`` above 1 such a sampled loop oscillates at the rate limit (seen on ArduPilot SITL as
+-40 deg/s pitch-rate oscillation); :class:`control.controllers.GimbalController` scales its output down there.
"""
from __future__ import annotations

import dataclasses
import math

import pytest

from control.config import ControlConfig
from control.controllers import GimbalController


def _settle(cfg: ControlConfig, frame_interval_s: float, seconds: float = 8.0) -> list[float]:
    """Gimbal pitch error (rad) per frame after a 10 degree step, a gimbal integrating the commanded rate,
    the command of frame k acting from frame k+1 on (one frame of processing lag)."""
    ctl = GimbalController(cfg)
    target = math.radians(-45.0)
    angle = math.radians(-35.0)
    pending = 0.0
    errors = []
    for _ in range(int(seconds / frame_interval_s)):
        error = angle - target  # positive: the target is below the optical axis
        errors.append(error)
        out = ctl.update(0.0, error, angle, 0.0, frame_interval_s)
        angle += pending * frame_interval_s
        pending = out.pitch_rate_rad_s
    return errors


@pytest.mark.parametrize("fps", [15.0, 4.0, 3.0])
def test_gimbal_loop_settles_at_slow_frame_rates(fps: float) -> None:
    errors = _settle(ControlConfig(), 1.0 / fps)
    assert abs(errors[-1]) < math.radians(0.5)
    assert max(abs(e) for e in errors[len(errors) // 2:]) < math.radians(1.0)


def test_without_the_gain_limit_the_slow_loop_oscillates() -> None:
    cfg = ControlConfig()
    cfg = dataclasses.replace(cfg, gimbal=dataclasses.replace(cfg.gimbal, max_gain_per_frame=2.0))
    errors = _settle(cfg, 1.0 / 4.0)  # kp 5.1 x 0.25 s = 1.3 per frame
    assert max(abs(e) for e in errors[len(errors) // 2:]) > math.radians(5.0)


def test_at_the_design_frame_rate_the_gain_is_not_touched() -> None:
    cfg = ControlConfig()
    off = dataclasses.replace(cfg, gimbal=dataclasses.replace(cfg.gimbal, max_gain_per_frame=2.0))
    assert _settle(cfg, 1.0 / 15.0) == _settle(off, 1.0 / 15.0)
