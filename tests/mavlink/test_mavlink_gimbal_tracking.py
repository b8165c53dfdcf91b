"""Gimbal v2 / legacy through the mock, and the camera-tracking protocol round trip with a fake GCS."""
from __future__ import annotations

import math
import time

import pytest

from app.mavlink.dialect import mav
from app.mavlink.camera_tracking import StopTrackingRequest, TrackRectangleRequest, TrackingStatus
from app.mavlink.config import CameraTrackingConfig, GimbalConfig
from sim_replay.mock_autopilot import GimbalModelConfig
from sim_replay.mock_autopilot.config import DEFAULT_TELEMETRY_RATES_HZ

from mavlink_helpers import recv_type, wait_until


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
@pytest.mark.parametrize("protocol", ["v2", "legacy"])
def test_gimbal_angles_and_rates(harness, personality, protocol):
    mock, ports = harness.mock(personality, gimbal=GimbalModelConfig(protocol=protocol))
    link = harness.link(ports[0], gimbal=GimbalConfig(protocol="auto", discovery_timeout_s=1.0))
    assert link.gimbal.protocol == protocol
    if protocol == "v2":
        assert mock._gimbal_primary == (1, 191)
    link.gimbal.set_angles(math.radians(-30), math.radians(20))
    wait_until(lambda: abs(mock.gimbal_attitude()[0] - math.radians(-30)) < 0.02
               and abs(mock.gimbal_attitude()[1] - math.radians(20)) < 0.02, 5, "gimbal angles")
    wait_until(lambda: link.telemetry.gimbal_pitch_rad is not None
               and abs(link.telemetry.gimbal_pitch_rad - math.radians(-30)) < 0.03, 5, "gimbal telemetry")
    assert link.telemetry.gimbal_source == ("v2" if protocol == "v2" else "mount")
    # clamped to the limits: pitch cannot go below -90 degrees
    assert link.gimbal.set_angles(math.radians(-120), 0.0)[0] == pytest.approx(-math.pi / 2, abs=1e-6)
    wait_until(lambda: abs(mock.gimbal_attitude()[0] + math.pi / 2) < 0.02, 5, "pitch limit")
    # rates: pitch up at 0.3 rad/s
    p0 = mock.gimbal_attitude()[0]
    for _ in range(10):
        link.gimbal.set_rates(0.3, 0.0)
        time.sleep(0.05)
    wait_until(lambda: mock.gimbal_attitude()[0] > p0 + 0.1, 5, "gimbal moving up")


def test_px4_gimbal_takes_the_command_not_the_message(harness):
    # PX4's MAVLink receiver has no handler for GIMBAL_MANAGER_SET_PITCHYAW (its source handles
    # GIMBAL_MANAGER_SET_ATTITUDE and _SET_MANUAL_CONTROL only); its gimbal module takes MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW and, without
    # GIMBAL_MANAGER_FLAGS_PITCH_LOCK, a pitch relative to the body. The mock's PX4 does the same, and the link
    # sends PX4 the command with PITCH_LOCK.
    mock, ports = harness.mock("px4", gimbal=GimbalModelConfig(protocol="v2"))
    link = harness.link(ports[0], gimbal=GimbalConfig(protocol="auto", discovery_timeout_s=1.0))
    assert link.gimbal.protocol == "v2"
    p0 = mock.gimbal_attitude()[0]
    for _ in range(5):
        link.send_message(link.encoder.gimbal_manager_set_pitchyaw_encode(1, 1, 0, 0, math.radians(-60), 0.0,
                                                                          math.nan, math.nan))
        time.sleep(0.05)
    time.sleep(0.3)
    assert mock.gimbal_attitude()[0] == pytest.approx(p0, abs=0.01)  # ignored, as PX4 ignores it
    link.gimbal.set_angles(math.radians(-40), 0.0)
    wait_until(lambda: abs(mock.gimbal_attitude()[0] - math.radians(-40)) < 0.02, 5, "gimbal angle by command")
    # "-2 = set itself in control" puts PX4 itself in control (measured on PX4 SITL: "Configured primary gimbal
    # control sysid/compid from 0/0 to 1/1", then "GIMBAL_MANAGER_PITCHYAW from 1/191 denied"): the link sends its ids
    assert mock._gimbal_primary == (1, 191)
    link.command(mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, [-2, -2, -1, -1, 0, 0, 0])
    assert mock._gimbal_primary == (1, 1)


@pytest.mark.parametrize("status_hz", [0.0, 1.0], ids=["by-denial", "by-status"])
def test_px4_gimbal_control_taken_back_after_px4_released_it(harness, status_hz):
    # PX4's navigator takes gimbal control, neutralises the gimbal and releases control to nobody (0/0) after some
    # mode changes; PX4 then DENIES every pitch/yaw command (measured on PX4 SITL: "GIMBAL_MANAGER_PITCHYAW from
    # 1/191 denied, in control: 0/0", the camera left pointing ahead and the car lost). The link takes control back
    # on the first denial or GIMBAL_MANAGER_STATUS naming nobody (PX4 streams it at 0.5 Hz), at most once a second,
    # and the gimbal goes where the loop wants it.
    rates = dict(DEFAULT_TELEMETRY_RATES_HZ, GIMBAL_MANAGER_STATUS=status_hz)
    mock, ports = harness.mock("px4", gimbal=GimbalModelConfig(protocol="v2"), telemetry_rates_hz=rates)
    link = harness.link(ports[0], gimbal=GimbalConfig(protocol="auto", discovery_timeout_s=1.0))
    assert link.gimbal.protocol == "v2" and mock._gimbal_primary == (1, 191)
    link.gimbal.set_angles(math.radians(-40), 0.0)
    wait_until(lambda: abs(mock.gimbal_attitude()[0] - math.radians(-40)) < 0.02, 5, "gimbal at -40 deg")
    mock.neutralise_gimbal()
    assert mock._gimbal_primary is None
    wait_until(lambda: abs(mock.gimbal_attitude()[0]) < 0.02, 5, "gimbal neutral")

    def command_and_check() -> bool:
        link.gimbal.set_angles(math.radians(-40), 0.0)
        return abs(mock.gimbal_attitude()[0] - math.radians(-40)) < 0.02
    wait_until(command_and_check, 5, "gimbal back at -40 deg after the link took control back")
    assert mock._gimbal_primary == (1, 191)
    assert 1 <= link.gimbal.retakes <= 3
    if status_hz == 0.0:
        assert link.gimbal.denied_commands >= 1


def test_gimbal_control_left_to_a_ground_station_that_took_it(harness, caplog):
    # An operator's ground station (255/190) that configures itself in control keeps it: the link does not fight
    # it (its commands are denied meanwhile) and says so once.
    mock, ports = harness.mock("px4", gimbal=GimbalModelConfig(protocol="v2"))
    link = harness.link(ports[0], gimbal=GimbalConfig(protocol="auto", discovery_timeout_s=1.0))
    link.command(mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, [255, 190, -1, -1, 0, 0, 0])  # as if the GCS sent it
    assert mock._gimbal_primary == (255, 190)
    wait_until(lambda: link.gimbal._primary == (255, 190), 5, "GIMBAL_MANAGER_STATUS naming the ground station")
    with caplog.at_level("WARNING", logger="app.mavlink.gimbal"):
        for _ in range(30):
            link.gimbal.set_angles(math.radians(-40), 0.0)
            time.sleep(0.05)
    assert mock._gimbal_primary == (255, 190) and link.gimbal.retakes == 0 and link.gimbal.denied_commands > 0
    assert sum("took gimbal control" in r.getMessage() for r in caplog.records) == 1


def test_px4_gimbal_rates_move_a_horizon_target_that_holds_while_the_vehicle_tilts(harness):
    # PX4 gets angle targets for the loop's rate commands. They live in the protocol's frame (pitch from the
    # horizon), as PX4's stabilised gimbal holds them: a body-relative target would tilt the camera with every
    # acceleration. Rates are integrated by the caller's clock (here simulated seconds, the mock running at 20x).
    mock, link = harness.flying("px4", mock_kw={"gimbal": GimbalModelConfig(protocol="v2")},
                                link_kw={"gimbal": GimbalConfig(protocol="auto", discovery_timeout_s=1.0)})
    assert link.gimbal.protocol == "v2"
    link.gimbal.set_angles(math.radians(-30), 0.0)
    wait_until(lambda: abs(mock.gimbal.horizon_pitch_rad - math.radians(-30)) < 0.02, 5, "gimbal at -30 deg")
    t0 = mock.sim_time_s
    for _ in range(40):  # fly forward at 6 m/s with zero gimbal rates: the vehicle pitches nose-down
        link.send_velocity_body(6.0, 0.0, 0.0, 0.0)
        link.gimbal.set_rates(0.0, 0.0, time_s=mock.sim_time_s)
        time.sleep(0.02)
    _, _, st = mock.snapshot()
    assert st.pitch_rad < math.radians(-5.0)
    assert mock.gimbal.horizon_pitch_rad == pytest.approx(math.radians(-30), abs=math.radians(1.5))
    # 0.2 rad/s up for 1 simulated second (in steps of the caller's clock): 0.2 rad higher
    start = mock.gimbal.horizon_pitch_rad
    t = mock.sim_time_s
    for i in range(11):
        link.gimbal.set_rates(0.2, 0.0, time_s=t + 0.1 * i)
        time.sleep(0.01)
    wait_until(lambda: abs(mock.gimbal.horizon_pitch_rad - (start + 0.2)) < 0.03, 5, "gimbal 0.2 rad higher")
    assert mock.sim_time_s > t0


@pytest.mark.slow
def test_camera_tracking_round_trip_through_autopilot_routing(harness):
    # port 0: the app's link; port 1: a ground station. The mock routes between them like ArduPilot.
    mock, ports = harness.mock("ardupilot", n_ports=2)
    link = harness.link(ports[0], camera_tracking=CameraTrackingConfig(gcs_system_ids=(255,)))
    gcs = harness.gcs(ports[1], sysid=255)
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    cam_hb = recv_type(gcs, "HEARTBEAT", 5.0, lambda m: m.get_srcComponent() == 100)
    assert cam_hb is not None and cam_hb.type == mav.MAV_TYPE_CAMERA

    def cmd(command, *params, timeout_s=5.0):
        p = list(params) + [0.0] * (7 - len(params))
        gcs.mav.command_long_send(1, 100, command, 0, *p)
        return recv_type(gcs, "COMMAND_ACK", timeout_s, lambda m: m.command == command and m.get_srcComponent() == 100)

    ack = cmd(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_CAMERA_INFORMATION)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    info = recv_type(gcs, "CAMERA_INFORMATION", 5.0)
    assert info.flags & mav.CAMERA_CAP_FLAGS_HAS_TRACKING_RECTANGLE
    assert info.flags & mav.CAMERA_CAP_FLAGS_HAS_TRACKING_POINT
    assert cmd(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS, 100_000).result == 0
    ack = cmd(mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0.2, 0.3, 0.5, 0.6)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    event = link.camera_tracking.events.get(timeout=5.0)
    assert isinstance(event, TrackRectangleRequest)
    assert (event.top_left_x, event.top_left_y, event.bottom_right_x, event.bottom_right_y) == pytest.approx(
        (0.2, 0.3, 0.5, 0.6))
    assert event.source_system == 255
    link.camera_tracking.set_status(TrackingStatus.ACTIVE, (0.25, 0.3, 0.55, 0.6))
    st = recv_type(gcs, "CAMERA_TRACKING_IMAGE_STATUS", 5.0,
                   lambda m: m.tracking_status == mav.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE)
    assert st is not None and st.rec_top_x == pytest.approx(0.25)
    assert st.tracking_mode == mav.CAMERA_TRACKING_MODE_RECTANGLE
    # the status comes at the requested 10 Hz (count over a generous window, no tight timing)
    t0, n = time.monotonic(), 0
    while time.monotonic() - t0 < 1.0:
        if gcs.recv_match(type="CAMERA_TRACKING_IMAGE_STATUS", blocking=True, timeout=0.1):
            n += 1
    assert 3 <= n <= 20
    link.camera_tracking.set_status(TrackingStatus.COASTING)
    assert recv_type(gcs, "CAMERA_TRACKING_IMAGE_STATUS", 5.0,
                     lambda m: m.tracking_status == mav.CAMERA_TRACKING_STATUS_FLAGS_COASTING) is not None
    # invalid box and point are denied; stop tracking becomes an event
    assert cmd(mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0.6, 0.3, 0.5, 1.6).result == mav.MAV_RESULT_DENIED
    assert cmd(mav.MAV_CMD_CAMERA_STOP_TRACKING).result == mav.MAV_RESULT_ACCEPTED
    assert isinstance(link.camera_tracking.events.get(timeout=5.0), StopTrackingRequest)
    # STATUSTEXT for state-machine transitions reaches the GCS
    link.report_transition("tracking", "lost")
    txt = recv_type(gcs, "STATUSTEXT", 5.0, lambda m: "follow: tracking -> lost" in m.text)
    assert txt is not None and txt.get_srcComponent() == 191


def test_camera_commands_from_unknown_gcs_are_denied(harness):
    mock, ports = harness.mock("px4", n_ports=2)
    link = harness.link(ports[0], camera_tracking=CameraTrackingConfig(gcs_system_ids=(255,)))
    intruder = harness.gcs(ports[1], sysid=77)
    intruder.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    ack = None
    for _ in range(5):
        intruder.mav.command_long_send(1, 100, mav.MAV_CMD_CAMERA_TRACK_POINT, 0, 0.5, 0.5, 0.1, 0, 0, 0, 0)
        ack = recv_type(intruder, "COMMAND_ACK", 1.0, lambda m: m.command == mav.MAV_CMD_CAMERA_TRACK_POINT)
        if ack is not None:
            break
    assert ack is not None and ack.result == mav.MAV_RESULT_DENIED
    assert link.camera_tracking.events.empty()
    assert link.camera_tracking.denied_commands >= 1
