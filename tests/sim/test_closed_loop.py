"""Closed-loop flights: mocked autopilot over loopback MAVLink + synthetic camera + the app's follow loop.

The classical MIL tracker is used (no SGLATrack weights ship yet); it is not deterministic, so the
assertions are about behaviour with margins, not exact numbers.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.flight_record import read_record
from app.record_replay import recorded_control_config, rerun

from sim_helpers import flight

FPS = 15.0


def _first(states: list[str], wanted: set[str], start: int = 0) -> int:
    return next((i for i in range(start, len(states)) if states[i] in wanted), -1)


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
@pytest.mark.slow
def test_vehicle_follows_the_car(straight_road, tmp_path, personality):
    r = flight(straight_road, tmp_path, personality=personality, duration_s=13.0)
    assert r.frames == 195
    # MIL (random sampling inside OpenCV, not seeded) takes from 0.3 s to about 3 s to score 5 frames >= 0.5 on the
    # standing car (a CI run of December 24: 2.9 s, 78 % of the flight following, everything else as here); once
    # following, the vehicle keeps following.
    start = _first(r.states, {"following"}, 0)
    assert 0 <= start < 4.0 * FPS, f"not following within 4 s (first following frame {start})"
    follow = sum(s == "following" for s in r.states[start:]) / (r.frames - start)
    assert follow > 0.95, f"following only {follow:.0%} of the flight after acquisition"
    assert np.mean(r.target_in_frame) > 0.95
    # The car drives about 90 m; the vehicle keeps up: the distance stays bounded and the vehicle is fast.
    d = np.array(r.distances_m)
    assert d.max() < 60.0 and d[-15:].mean() < 50.0
    assert np.mean(r.vehicle_speeds_m_s[-15:]) > 6.0
    assert r.setpoints_sent >= 0.9 * r.frames
    rec = read_record(tmp_path / "record.jsonl")
    assert rec.footer is not None and rec.footer["frames"] == r.frames
    assert all(f["sent"]["setpoint"] for f in rec.frames[10:])


@pytest.mark.slow
def test_link_cut_stops_the_app_and_the_vehicle_brakes(straight_road, tmp_path):
    # 16 s: GUID_TIMEOUT after the cut, then ArduPilot's 2.5 m/s^2 braking path from the car's 6 m/s or more
    r = flight(straight_road, tmp_path, duration_s=16.0, link_cut_at_s=7.0)
    cut = int(7.0 * FPS)
    assert r.states[cut - 1] == "following"
    aborted = _first(r.states, {"aborted"}, cut)
    assert aborted > 0, "the app never noticed the link cut"
    # HEARTBEAT overdue (3 intervals + the replay's 1 s margin, about 1.75 s real) while the flight runs at
    # about real time or slower
    assert (aborted - cut) / FPS < 2.5
    rec = read_record(tmp_path / "record.jsonl")
    assert not any(f["sent"]["setpoint"] for f in rec.frames[aborted:])
    # ArduPilot stops the vehicle GUID_TIMEOUT (3 s) after the last velocity command it received.
    assert max(r.vehicle_speeds_m_s[cut:cut + 5]) > 2.0
    assert max(r.vehicle_speeds_m_s[-10:]) < 0.5


@pytest.mark.slow
def test_pilot_mode_change_stops_commanding_at_once(straight_road, tmp_path):
    r = flight(straight_road, tmp_path, duration_s=10.0, pilot_mode_change_at_s=5.0)
    change = int(5.0 * FPS)
    aborted = _first(r.states, {"aborted"}, change)
    assert 0 <= aborted - change <= 6  # heartbeats at 4 Hz: within a few frames
    rec = read_record(tmp_path / "record.jsonl")
    reasons = " ".join(t["reason"] for f in rec.frames for t in f["follow"]["transitions"])
    assert "pilot took over" in reasons
    assert not any(f["sent"]["setpoint"] for f in rec.frames[aborted:])
    assert max(r.vehicle_speeds_m_s[-10:]) < 1.0  # LOITER brakes the vehicle


@pytest.mark.slow
def test_camera_stall_brakes_and_holds(straight_road, tmp_path):
    r = flight(straight_road, tmp_path, duration_s=10.0, camera_stall_from_s=5.0)
    stall = int(5.0 * FPS)
    assert r.states[stall - 1] == "following"
    assert r.states[stall] == "aborted"
    rec = read_record(tmp_path / "record.jsonl")
    assert "camera failure" in " ".join(t["reason"] for t in rec.frames[stall]["follow"]["transitions"])
    assert not any(f["sent"]["setpoint"] for f in rec.frames[stall + 1:])
    assert max(r.vehicle_speeds_m_s[-5:]) < 1.0  # the link's brake, then the autopilot's timeout


@pytest.mark.slow
def test_occlusion_coasts_then_reacquires_or_holds(bridge_scenario, tmp_path):
    r = flight(bridge_scenario, tmp_path, duration_s=14.0)
    follow = _first(r.states, {"following"})
    coast = _first(r.states, {"coasting"}, follow)
    assert follow >= 0 and coast > follow, f"never coasted: {sorted(set(r.states))}"
    after = set(r.states[coast:])
    assert after & {"following", "lost"}, after
    rec = read_record(tmp_path / "record.jsonl")
    for f in rec.frames:
        if f["follow"]["state"] == "lost":  # hold: zero velocities
            c = f["command"]
            assert c["mode"] == "hold" and c["vx_body_m_s"] == 0 and c["vy_body_m_s"] == 0 and c["vz_body_m_s"] == 0
    # While coasting the commands are scaled down (slow down), never above the following level.
    coast_v = [abs(f["command"]["vx_body_m_s"]) for f in rec.frames if f["follow"]["state"] == "coasting"]
    assert max(coast_v) <= rec.header["control_config"]["follow"]["max_speed_m_s"] + 1e-9


@pytest.mark.slow
def test_record_rerun_reproduces_the_flight_exactly_and_differs_with_other_gains(straight_road, tmp_path):
    flight(straight_road, tmp_path, duration_s=6.0)
    rec = read_record(tmp_path / "record.jsonl")
    same = rerun(rec)
    assert same.compared_frames == len(rec.frames) and same.identical
    cfg = recorded_control_config(rec)
    yaw = dataclasses.replace(cfg.yaw, pid=dataclasses.replace(cfg.yaw.pid, kp=cfg.yaw.pid.kp * 3))
    fwd = dataclasses.replace(cfg.follow, forward_pid=dataclasses.replace(cfg.follow.forward_pid, kp=0.1))
    other = rerun(rec, dataclasses.replace(cfg, yaw=yaw, follow=fwd))
    assert not other.identical and other.max_abs_diff["vx_body_m_s"] > 0


def test_the_scenario_sets_the_ground_point_at_half_the_targets_length_unless_the_config_does() -> None:
    from control.config import ControlConfig
    from sim_replay.flights.closed_loop import control_for_scenario
    from sim_replay.synthetic.scenario import load_scenario

    car, person = load_scenario("default"), load_scenario("person_walk")
    assert car.target.dimensions_m()[0] == 4.5 and person.target.dimensions_m()[0] == 0.5
    assert control_for_scenario(ControlConfig(), car).follow.ground_point_offset_m == 2.25
    assert control_for_scenario(ControlConfig(), person).follow.ground_point_offset_m == 0.25
    own = ControlConfig()
    own.follow = dataclasses.replace(own.follow, ground_point_offset_m=1.0)
    assert control_for_scenario(own, car).follow.ground_point_offset_m == 1.0


@pytest.mark.slow
def test_mock_latency_delays_the_setpoint_and_drops_the_frames_that_come_while_the_loop_is_busy(straight_road,
                                                                                                 tmp_path):
    """``mock_latency_s = 0.1``: a frame's setpoint lands 0.1 s after its capture and at 15 fps every other frame
    comes while the loop is still busy; the telemetry of those 0.1 s has reached the link by then, but the loop
    steers the frame with the pose at its capture (as with no latency), not the vehicle's 0.1 s later one."""
    leads = {}
    for latency in (0.0, 0.1):
        out = tmp_path / f"lat{latency}"
        out.mkdir()
        r = flight(straight_road, out, duration_s=8.0, mock_latency_s=latency)
        rec = read_record(out / "record.jsonl")
        t = np.array([f["t_s"] for f in rec.frames])
        if latency:
            assert r.frames == 60 and np.allclose(np.diff(t), 2.0 / FPS)  # 120 frames, one in two processed
            assert r.sim_s == pytest.approx(8.0)
        else:
            assert r.frames == 120
        # how far the vehicle has flown since the first (hovering) frame: by its telemetry, and truly at the capture
        # (distances, so the placement's rotation and offset drop out); the difference is the time lead x speed
        tel = np.array([[f["telemetry"]["north_m"], f["telemetry"]["east_m"]] for f in rec.frames])
        truth = np.array([f["truth"]["vehicle_ne_m"] for f in rec.frames])
        speed = np.array([f["truth"]["vehicle_speed_m_s"] for f in rec.frames])
        assert speed[0] < 0.05
        moving = speed > 3.0
        flown_tel = np.linalg.norm(tel - tel[0], axis=1)[moving]
        flown_truth = np.linalg.norm(truth - truth[0], axis=1)[moving]
        leads[latency] = float(np.median((flown_tel - flown_truth) / speed[moving]))
    # one 20 Hz telemetry interval at most: without the pose at the capture the lead was the 0.1 s latency
    assert leads[0.1] - leads[0.0] == pytest.approx(0.0, abs=0.05), leads


def test_the_scenario_is_anchored_on_the_vehicles_pose_after_take_off(straight_road) -> None:
    """A vehicle that took off 5 m north, 3 m west of home facing 353 deg (ArduPilot SITL's home heading) starts the
    flight at the scenario's start point, facing the scenario's heading: the target is ahead, as with the mock."""
    import math

    from sim_replay.flights.closed_loop import _Placement

    placement = _Placement(straight_road)
    start = np.array(placement.to_world(0.0, 0.0))
    heading = placement.yaw0
    yaw = math.radians(-7.0)
    placement.anchor(5.0, -3.0, yaw)
    assert np.allclose(placement.to_world(5.0, -3.0), start)
    ahead = placement.to_world(5.0 + 10.0 * math.cos(yaw), -3.0 + 10.0 * math.sin(yaw))  # 10 m along the nose
    assert np.allclose(ahead, start + 10.0 * np.array([math.cos(heading), math.sin(heading)]))
    assert yaw + placement.yaw0 == pytest.approx(heading)  # the camera's world yaw
