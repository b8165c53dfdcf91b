"""Frames are paired with the vehicle's pose at their capture time (a camera fixed to the body pitches by degrees
while the tracker runs): the telemetry history, the link over a real MAVLink stream, and the follow loop."""
from __future__ import annotations

import math
import time

import pytest

from app.frame_sources import Frame
from app.mavlink.telemetry import POSE_FIELDS, Telemetry, TelemetryHistory
from control.telemetry import VehicleTelemetry
from loop_helpers import mil_loop, scene_frames
from mavlink_helpers import wait_until


def _snap(pitch: float, mode: str = "GUIDED", heartbeat_s: float = 0.0) -> Telemetry:
    return Telemetry(pitch_rad=pitch, roll_rad=0.0, yaw_rad=0.1, position_ned_m=(pitch, 0.0, -10.0),
                     attitude_time_s=pitch, mode=mode, heartbeat_time_s=heartbeat_s)


def test_history_gives_the_pose_then_and_the_status_now():
    h = TelemetryHistory(span_s=1.0)
    for i in range(5):  # received at 10.0, 10.1, ..., 10.4 s
        h.add(10.0 + 0.1 * i, _snap(pitch=-0.1 * i, mode="GUIDED"))
    latest = _snap(pitch=-0.4, mode="LOITER", heartbeat_s=10.4)
    then = h.at(10.25, latest)
    assert then.pitch_rad == pytest.approx(-0.2)  # the snapshot received at 10.2 s, the last one before 10.25 s
    assert then.position_ned_m == (pytest.approx(-0.2), 0.0, -10.0)
    assert then.mode == "LOITER" and then.heartbeat_time_s == 10.4  # the status is the latest
    assert h.at(10.4, latest).pitch_rad == pytest.approx(-0.4)
    assert h.at(99.0, latest).pitch_rad == pytest.approx(-0.4)
    assert h.at(5.0, latest).pitch_rad == pytest.approx(0.0)  # before the oldest kept: the oldest
    assert TelemetryHistory().at(1.0, latest) is latest  # nothing kept


def test_history_keeps_only_its_span():
    h = TelemetryHistory(span_s=0.5)
    for i in range(20):
        h.add(0.1 * i, _snap(pitch=-0.01 * i))
    # the oldest kept was received 0.5 s before the newest (1.9 s): 1.4 s
    assert h.at(0.0, _snap(pitch=9.0)).pitch_rad == pytest.approx(-0.14)
    with pytest.raises(ValueError, match="span_s"):
        TelemetryHistory(span_s=0.0)


def test_pose_fields_are_the_attitude_position_and_gimbal_only():
    assert {"pitch_rad", "position_ned_m", "velocity_ned_m_s", "gimbal_pitch_rad"} <= set(POSE_FIELDS)
    assert not {"mode", "armed", "heartbeat_time_s", "snapshot_time_s"} & set(POSE_FIELDS)


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_link_and_loop_use_the_attitude_at_capture(harness, personality):
    """Over a real MAVLink stream from the mock: while the vehicle pitches into a forward speed command, the link
    returns the attitude reported at a past moment, and the follow loop steers a frame with the attitude at the
    frame's capture time, not the attitude when the tracker finished."""
    mock, link = harness.flying(personality)
    t_capture = time.monotonic()
    pitch_then = link.telemetry.pitch_rad
    for _ in range(20):
        link.send_velocity_body(5.0, 0.0, 0.0, 0.0)
        time.sleep(0.05)
    now = wait_until(lambda: (lambda t: t if abs(t.pitch_rad - pitch_then) > math.radians(3.0) else None)(
        link.telemetry), 10, "the vehicle pitching into the speed command")
    assert link.telemetry_at(t_capture).pitch_rad == pytest.approx(pitch_then, abs=math.radians(0.5))
    assert link.telemetry_at(time.monotonic()).pitch_rad == pytest.approx(link.telemetry.pitch_rad, abs=1e-9)
    assert link.telemetry_at(t_capture).mode == now.mode

    loop = mil_loop(link)
    seen: list[VehicleTelemetry] = []
    original = loop.follower.step

    def step(t_s, box, score, telemetry, image_size=None):
        seen.append(telemetry)
        return original(t_s, box, score, telemetry, image_size=image_size)

    loop.follower.step = step
    frame = next(scene_frames())
    loop.process(Frame(frame.index, frame.timestamp_s, frame.image, capture_monotonic_s=t_capture))
    assert seen[-1].pitch_rad == pytest.approx(pitch_then, abs=math.radians(0.5))
    assert abs(seen[-1].pitch_rad - link.telemetry.pitch_rad) > math.radians(2.0)
