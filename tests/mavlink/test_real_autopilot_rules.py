"""Rules the real autopilots showed (issue 14), reproduced on the mock and on decoded byte streams:

* PX4 reads MAV_CMD_NAV_TAKEOFF's altitude as AMSL: sent before home is known it is NaN and PX4 climbs only
  to its default 2.5 m;
* a vehicle without a gimbal (ArduPilot without MNTn_TYPE, PX4 SIH) answers no gimbal request: it must be
  flown with the fixed-camera model, not waited on;
* GIMBAL_DEVICE_ATTITUDE_STATUS reports pitch relative to the horizon and yaw relative to the heading or to
  north (per its flags): the body-relative angles the follow logic uses must point the same optical axis.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from app.mavlink.dialect import mav
from app.mavlink.config import GimbalConfig
from app.mavlink.geometry import euler_to_quaternion
from app.mavlink.telemetry import Telemetry, update_telemetry
from control.camera_model import CameraIntrinsics, camera_ray_ned
from sim_replay.flights.closed_loop import take_off
from sim_replay.mock_autopilot import GimbalModelConfig
from sim_replay.mock_autopilot.config import DEFAULT_TELEMETRY_RATES_HZ
from sim_replay.flights.simulation_commands import SimulationCommands
from sim_replay.synthetic.scenario import load_scenario

from mavlink_helpers import wait_until

_ENC = mav.MAVLink(None, srcSystem=1, srcComponent=1)
_INTR = CameraIntrinsics.from_fov(640, 480, math.radians(80.0))


def _attitude(t: Telemetry, roll: float, pitch: float, yaw: float) -> Telemetry:
    return update_telemetry(t, _ENC.attitude_encode(0, roll, pitch, yaw, 0.0, 0.0, 0.0), 0.0)


def _gimbal(t: Telemetry, q, flags: int) -> Telemetry:
    msg = _ENC.gimbal_device_attitude_status_encode(0, 0, 0, flags, list(q), 0.0, 0.0, 0.0, 0, math.nan, math.nan, 1)
    out = update_telemetry(t, msg, 0.0)
    assert out is not None
    return out


def _axis(t: Telemetry) -> np.ndarray:
    """The optical axis (NED) the follow logic's camera model derives from the telemetry."""
    return camera_ray_ned(_INTR, _INTR.cx_px, _INTR.cy_px, t.roll_rad, t.pitch_rad, t.yaw_rad,
                          t.gimbal_pitch_rad, t.gimbal_yaw_rad)


def _expected_axis(pitch_horizon: float, yaw_north: float) -> np.ndarray:
    return np.array([math.cos(pitch_horizon) * math.cos(yaw_north), math.cos(pitch_horizon) * math.sin(yaw_north),
                     -math.sin(pitch_horizon)])


# vehicle in cruise: nose 12 degrees down, rolled 5 degrees right, heading 60 degrees
ROLL, PITCH, YAW = math.radians(5.0), math.radians(-12.0), math.radians(60.0)
CAM_PITCH, CAM_YAW_REL = math.radians(-45.0), math.radians(20.0)


@pytest.mark.parametrize("flags, yaw_in_q", [
    (mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME | mav.GIMBAL_DEVICE_FLAGS_ROLL_LOCK
     | mav.GIMBAL_DEVICE_FLAGS_PITCH_LOCK, CAM_YAW_REL),                         # ArduPilot's flags
    (mav.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME | mav.GIMBAL_DEVICE_FLAGS_ROLL_LOCK
     | mav.GIMBAL_DEVICE_FLAGS_PITCH_LOCK, YAW + CAM_YAW_REL),                   # yaw from north
    (mav.GIMBAL_DEVICE_FLAGS_YAW_LOCK, YAW + CAM_YAW_REL),                       # older senders: lock = north
    (0, CAM_YAW_REL),                                                            # older senders: follow
], ids=["vehicle-frame", "earth-frame", "yaw-lock", "no-frame-flags"])
def test_gimbal_attitude_is_decoded_per_its_flags(flags, yaw_in_q) -> None:
    t = _attitude(Telemetry(), ROLL, PITCH, YAW)
    t = _gimbal(t, euler_to_quaternion(0.0, CAM_PITCH, yaw_in_q), int(flags))
    # the body-relative angles point the camera where the autopilot says it points
    np.testing.assert_allclose(_axis(t), _expected_axis(CAM_PITCH, YAW + CAM_YAW_REL), atol=1e-6)
    assert t.gimbal_pitch_horizon_rad == pytest.approx(CAM_PITCH, abs=1e-6)
    assert t.gimbal_yaw_heading_rad == pytest.approx(CAM_YAW_REL, abs=1e-6)
    # a stabilised camera keeps pointing there when the vehicle's attitude changes
    t = _attitude(t, -ROLL, 2 * PITCH, YAW)
    np.testing.assert_allclose(_axis(t), _expected_axis(CAM_PITCH, YAW + CAM_YAW_REL), atol=1e-6)


def test_ardupilot_reports_body_frame_angles_whatever_its_flags_say() -> None:
    # ArduPilot 4.7 (servo mount, copter-gimbal.parm) sends its servo demands, i.e. body-frame angles, with
    # ROLL_LOCK | PITCH_LOCK | YAW_IN_VEHICLE_FRAME. Measured on SITL: read per the flags, the rendered camera
    # leaned opposite to the vehicle and the follow loop diverged.
    from app.mavlink.modes import AutopilotKind

    flags = int(mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME | mav.GIMBAL_DEVICE_FLAGS_ROLL_LOCK
                | mav.GIMBAL_DEVICE_FLAGS_PITCH_LOCK)
    t = _attitude(Telemetry(autopilot=AutopilotKind.ARDUPILOT), 0.0, PITCH, YAW)
    t = _gimbal(t, euler_to_quaternion(0.0, CAM_PITCH, CAM_YAW_REL), flags)
    assert (t.gimbal_pitch_rad, t.gimbal_yaw_rad) == pytest.approx((CAM_PITCH, CAM_YAW_REL), abs=1e-6)
    assert t.gimbal_pitch_horizon_rad == pytest.approx(CAM_PITCH + PITCH, abs=0.02)  # nose down: camera lower


def test_earth_frame_yaw_waits_for_the_vehicle_heading() -> None:
    msg = _ENC.gimbal_device_attitude_status_encode(0, 0, 0, mav.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME,
                                                    list(euler_to_quaternion(0.0, -0.5, 1.0)), 0.0, 0.0, 0.0, 0,
                                                    math.nan, math.nan, 1)
    assert update_telemetry(Telemetry(), msg, 0.0) is None  # no heading yet: nothing decoded, nothing guessed


def test_px4_takeoff_altitude_is_amsl_once_home_is_known(harness) -> None:
    # PX4 sends HOME_POSITION only when asked here (as after a fresh start): the old takeoff sent NaN and the
    # vehicle climbed to PX4's default 2.5 m.
    rates = dict(DEFAULT_TELEMETRY_RATES_HZ, HOME_POSITION=0.0)
    mock, ports = harness.mock("px4", telemetry_rates_hz=rates)
    link = harness.link(ports[0], stream_rates_hz={"HEARTBEAT": 4.0, "GLOBAL_POSITION_INT": 10.0,
                                                   "EXTENDED_SYS_STATE": 4.0, "HOME_POSITION": 0.0})
    assert link.telemetry.home_alt_amsl_m is None
    sim = SimulationCommands(link)
    sim.arm()
    sim.takeoff(8.0)
    t = sim.wait_until(lambda t: (t.height_above_home_m or 0.0) > 7.5, 30.0)
    # asked for after arming, home comes with PX4's armed altitude noise (see below), within 2.5 sigma
    assert t.home_alt_amsl_m == pytest.approx(mock.home[2], abs=2.5 * mock.p.armed_home_altitude_noise_m + 0.01)


def test_px4_takeoff_without_home_fails_clearly_and_sends_nothing(harness) -> None:
    rates = dict(DEFAULT_TELEMETRY_RATES_HZ, HOME_POSITION=0.0)
    mock, ports = harness.mock("px4", telemetry_rates_hz=rates)
    link = harness.link(ports[0], stream_rates_hz={"HEARTBEAT": 4.0, "HOME_POSITION": 0.0})
    link.request_message = lambda name, timeout_s=2.0: None  # an autopilot that never reports home
    sim = SimulationCommands(link)
    sim.arm()
    with pytest.raises(Exception, match="no HOME_POSITION within 1 s"):
        sim.takeoff(8.0, home_timeout_s=1.0)
    assert mock.snapshot()[2].altitude_m < 0.1


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
@pytest.mark.slow
def test_vehicle_without_gimbal_sets_up_as_a_fixed_camera(harness, personality) -> None:
    mock, ports = harness.mock(personality, gimbal=GimbalModelConfig(protocol="none"))
    link = harness.link(ports[0], gimbal=GimbalConfig(protocol="auto", discovery_timeout_s=0.5))
    assert link.gimbal.protocol == "none" and not link.gimbal.present
    scenario = load_scenario("straight_road")
    if personality == "ardupilot":
        take_off(link, mock, scenario)  # before: "timed out after 20 s waiting for the gimbal ..."
        wait_until(lambda: link.can_command.ok, 5.0, "follow mode")
        assert link.telemetry.relative_alt_m > scenario.vehicle.height_m - 0.6
        assert link.telemetry.gimbal_pitch_rad is None


def test_gimbal_angle_commands_go_out_relative_to_the_horizon() -> None:
    from app.mavlink.gimbal_attitude import GimbalAttitude, body_relative_angles, horizon_angles

    # body-relative -> protocol frame -> body-relative is the identity (camera without roll)
    for gp, gy in [(-0.7, 0.3), (-1.2, -0.8), (0.2, 0.0)]:
        ph, yh = horizon_angles(gp, gy, ROLL, PITCH)
        assert body_relative_angles(GimbalAttitude(0.0, ph, yh, "vehicle"), ROLL, PITCH) == pytest.approx((gp, gy), abs=1e-9)
    # level flight: the frames coincide; nose down 12 degrees: a camera 45 degrees down on the body looks 57 down
    assert horizon_angles(CAM_PITCH, 0.0, 0.0, 0.0) == pytest.approx((CAM_PITCH, 0.0))
    assert horizon_angles(CAM_PITCH, 0.0, 0.0, PITCH)[0] == pytest.approx(CAM_PITCH + PITCH)


def test_height_above_home_comes_from_the_local_position_not_the_stepping_relative_alt() -> None:
    # PX4 SIH's GLOBAL_POSITION_INT.relative_alt stepped by up to 1.6 m between messages while its local z moved
    # by centimetres: the camera and the ground-plane distance jumped with it (the target 18 px at 25 m).
    t = Telemetry()
    assert t.height_above_home_m is None
    gpi = lambda rel_m: _ENC.global_position_int_encode(0, 473977420, 85455940, 513000, int(rel_m * 1000), 0, 0, 0, 0)
    t = update_telemetry(t, gpi(25.0), 0.0)
    assert t.height_above_home_m == pytest.approx(25.0)  # no local position yet: relative_alt
    # home 0.4 m below the estimator's origin; the vehicle 25.1 m above the origin
    t = update_telemetry(t, _ENC.home_position_encode(473977420, 85455940, 488000, 0.0, 0.0, 0.4,
                                                      [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0), 0.0)
    t = update_telemetry(t, _ENC.local_position_ned_encode(0, 1.0, 2.0, -25.1, 0.0, 0.0, 0.0), 0.0)
    for rel in (26.6, 24.9, 26.1):  # the steps
        t = update_telemetry(t, gpi(rel), 0.0)
        assert t.height_above_home_m == pytest.approx(25.5)
    # ArduPilot sends NaN for home's local position while it has no origin: relative_alt again
    t = update_telemetry(t, _ENC.home_position_encode(473977420, 85455940, 488000, math.nan, math.nan, math.nan,
                                                      [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0), 0.0)
    assert t.home_down_m is None and t.height_above_home_m == pytest.approx(26.1)


def test_the_autopilots_statustext_is_logged_and_kept(harness, caplog) -> None:
    # The reasons of failsafes and refusals reach the companion computer as STATUSTEXT only: the link logs them
    # (WARNING and worse as warnings) and keeps the last ones.
    mock, ports = harness.mock("ardupilot")
    link = harness.link(ports[0])
    with caplog.at_level("INFO", logger="app.mavlink.link"):
        mock.set_gps(False)
        wait_until(lambda: any("GPS lost" in text for _, _, text in link.statustexts), 5, "the STATUSTEXT")
    _, severity, text = next(s for s in link.statustexts if "GPS lost" in s[2])
    assert severity == mav.MAV_SEVERITY_CRITICAL and text == "GPS lost: position estimate invalid"
    assert any(r.levelname == "WARNING" and "autopilot: GPS lost" in r.getMessage() for r in caplog.records)


@pytest.mark.slow
def test_px4_set_up_runs_the_slow_part_before_offboard(harness) -> None:
    # PX4 SITL failed safe (Return) when the harness warmed its tracker up after entering OFFBOARD: no setpoint for
    # COM_OF_LOSS_T, then PX4's navigator neutralised the gimbal and released its control. take_off runs that part
    # in Hold, before OFFBOARD.
    mock, ports = harness.mock("px4", gimbal=GimbalModelConfig(protocol="v2"))
    link = harness.link(ports[0], gimbal=GimbalConfig(protocol="auto", discovery_timeout_s=1.0))
    modes: list[str] = []
    take_off(link, mock, load_scenario("straight_road"), lambda: modes.append(link.telemetry.mode))
    assert modes and modes[0] != "OFFBOARD"
    wait_until(lambda: link.telemetry.mode == "OFFBOARD" and link.can_command.ok, 5.0, "OFFBOARD after the hook")


@pytest.mark.slow
def test_px4_set_up_leaves_the_mock_in_offboard_through_a_pause_before_the_first_frame(harness) -> None:
    # fly-matrix (mock at 20x, 2 workers on 2 cores): 1 flight in 6-18 ended its set-up in Hold ("timed out after
    # 20 s waiting for the follow mode to be active (mode HOLD)") or started descending in Return, in-frame 11 %:
    # the mock free-ran after OFFBOARD, and a pause of 50 ms was a simulated second without setpoints
    # (COM_OF_LOSS_T). The set-up now streams until the link sees OFFBOARD and leaves the mock's clock held.
    mock, ports = harness.mock("px4", speedup=20.0)
    link = harness.link(ports[0])
    take_off(link, mock, load_scenario("straight_road"))
    held = mock.sim_time_s
    time.sleep(0.5)  # a loaded host: the flight loop's first frame comes late
    mode, armed, _ = mock.snapshot()
    assert mode == "OFFBOARD" and armed and link.can_command.ok, (mode, link.telemetry.mode)
    assert mock.sim_time_s == pytest.approx(held)  # the flight loop goes on from here


def test_height_above_home_keeps_homes_height_while_armed_when_px4_resends_it_with_noise() -> None:
    # Once armed, PX4 SIH re-sent HOME_POSITION every 2 s with its altitude and local z moving together by up to
    # +-1.3 m (z + altitude constant: the estimator's reference), while the local z stayed smooth: the height
    # above home stepped 13 times a flight, by up to 1.7 m.
    home = lambda z, alt_m, lat=473977428: _ENC.home_position_encode(lat, 85455967, int(alt_m * 1000), 0.0, 0.0, z,
                                                                      [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)
    hb = lambda armed: _ENC.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
                                            mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0, 0, mav.MAV_STATE_ACTIVE)
    t = update_telemetry(Telemetry(), hb(False), 0.0)
    t = update_telemetry(t, home(-0.534, 489.585), 0.0)
    t = update_telemetry(t, home(-0.50, 489.55), 0.0)  # disarmed: a new home height is taken as sent
    assert t.home_down_m == pytest.approx(-0.50)
    t = update_telemetry(t, hb(True), 0.0)
    t = update_telemetry(t, _ENC.local_position_ned_encode(0, 1.0, 2.0, -25.6, 0.0, 0.0, 0.0), 0.0)
    for z, alt in ((0.53, 488.52), (-1.36, 490.41), (0.27, 488.78), (-1.49, 490.54)):
        t = update_telemetry(t, home(z, alt), 0.0)
        assert t.height_above_home_m == pytest.approx(25.1)
        assert t.home_alt_amsl_m == pytest.approx(489.55)  # the AMSL take-off altitude is computed from it
    # a home that moved (here 20 m north) is a new home, armed or not
    t = update_telemetry(t, home(-3.0, 492.0, lat=473977428 + 1800), 0.0)
    assert t.height_above_home_m == pytest.approx(22.6)


def test_mock_px4_resends_home_with_altitude_noise_once_armed_and_the_height_stays_smooth(harness) -> None:
    # The mock reproduces what PX4 SIH does (above): the link's height above home must not follow it.
    import time

    mock, ports = harness.mock("px4", n_ports=2)
    link = harness.link(ports[0])
    gcs = harness.gcs(ports[1])  # a second listener sees the HOME_POSITION bytes the mock sends
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    sim = SimulationCommands(link)
    sim.arm()
    sim.takeoff(10.0)
    wait_until(lambda: link.telemetry.mode == "HOLD" and (link.telemetry.height_above_home_m or 0.0) > 9.5, 20.0,
               "the take-off to end in Hold")
    home_alt = link.telemetry.home_alt_amsl_m
    sent, relative, worst = set(), [], 0.0
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        msg = gcs.recv_match(type="HOME_POSITION", blocking=True, timeout=0.02)
        if msg is not None:
            sent.add(msg.altitude)
        t = link.telemetry
        relative.append(t.relative_alt_m)
        worst = max(worst, abs(t.height_above_home_m - mock.model.state.altitude_m))
    assert len(sent) >= 3  # home re-sent with other altitudes (0.5 Hz simulated, 10x faster here)
    assert max(relative) - min(relative) > 0.3  # relative_alt steps with it
    assert worst < 0.15  # the local position's height, from home's height before arming
    assert link.telemetry.home_alt_amsl_m == home_alt


def test_px4_take_off_altitude_comes_from_the_home_the_link_keeps(harness) -> None:
    # fly-matrix: a PX4 mock set-up failed "did not settle in Hold at 25.0 +- 0.5 m (height 27.3 m)": the AMSL
    # take-off altitude was computed from a noisy home sent between the arm ACK and the HEARTBEAT showing the
    # vehicle armed, and the link then kept another one. Sparse heartbeats and dense homes (set by a ground
    # station after the link's own stream requests) make the race all but certain.
    mock, ports = harness.mock("px4", n_ports=2, speedup=2.0)
    link = harness.link(ports[0])
    gcs = harness.gcs(ports[1])
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    for msg_id, interval_us in ((mav.MAVLINK_MSG_ID_HEARTBEAT, 2e6), (mav.MAVLINK_MSG_ID_HOME_POSITION, 1e5)):
        gcs.mav.command_long_send(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, interval_us, 0, 0, 0, 0, 0)
        assert gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=5.0).result == mav.MAV_RESULT_ACCEPTED
    wait_until(lambda: link.telemetry.home_alt_amsl_m is not None, 10.0, "home before arming")
    sim = SimulationCommands(link)
    sim.arm()
    assert link.telemetry.armed  # the link saw the vehicle armed before anything was computed from home
    sim.takeoff(10.0)
    time.sleep(0.5)  # more noisy homes: the link keeps the one it had when it saw the vehicle armed
    # the link's height above home once the vehicle is at the mock's take-off altitude (m above the true home)
    assert mock._takeoff_alt_m + link.telemetry.home_down_m == pytest.approx(10.0, abs=0.01)
