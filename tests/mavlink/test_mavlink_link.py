"""The app's AutopilotLink against the mock autopilot over real UDP sockets, both personalities."""
from __future__ import annotations

import math
import time

import pytest

from app.mavlink.dialect import mav
from app.mavlink.config import LinkConfig, link_config_from_mapping
from app.mavlink.errors import CommandRejected, DiscoveryTimeout, LinkConfigError
from app.mavlink.link import AutopilotLink
from app.mavlink.modes import AutopilotKind

from sim_replay.flights.loopback import free_port
from sim_replay.flights.simulation_commands import SimulationCommands
from mavlink_helpers import wait_until

PERSONALITIES = ["ardupilot", "px4"]


@pytest.mark.parametrize("personality", PERSONALITIES)
def test_discovery_modes_streams_and_telemetry(harness, personality):
    mock, ports = harness.mock(personality)
    link = harness.link(ports[0])
    t = link.telemetry
    assert t.autopilot is (AutopilotKind.ARDUPILOT if personality == "ardupilot" else AutopilotKind.PX4)
    assert t.mode == ("LOITER" if personality == "ardupilot" else "POSCTL")
    assert not t.armed
    assert link.follow_mode == ("GUIDED" if personality == "ardupilot" else "OFFBOARD")
    assert all(v == "ok" for v in link.stream_results.values()), link.stream_results
    # the requested 20 Hz ATTITUDE interval reached the mock (interval in simulated seconds)
    assert mock._intervals["ATTITUDE"] == pytest.approx(0.05)
    t = wait_until(lambda: (lambda s: s if s.home_time_s and s.local_position_time_s and s.gps_time_s
                            and s.extended_state_time_s and s.gimbal_time_s else None)(link.telemetry), 10,
                   "all telemetry groups")
    assert t.home_lat_deg == pytest.approx(mock.home[0], abs=1e-6)
    assert t.relative_alt_m == pytest.approx(0.0, abs=0.05)
    assert t.landed_state_name == "ON_GROUND"
    assert t.gps_fix_type == mav.GPS_FIX_TYPE_3D_FIX
    assert t.heartbeat_age_s < 2.0
    gate = link.can_command
    assert not gate.ok and "disarmed" in gate.reason
    # the mode names decoded by the link follow the mock's mode changes
    SimulationCommands(link).set_mode("LAND" if personality == "ardupilot" else "HOLD")
    wait_until(lambda: link.telemetry.mode == ("LAND" if personality == "ardupilot" else "HOLD"), 5, "mode name")


def test_discovery_timeout_names_the_url():
    port = free_port()
    with pytest.raises(DiscoveryTimeout, match=f"127.0.0.1:{port}"):
        AutopilotLink.connect(f"udpout:127.0.0.1:{port}", LinkConfig(discovery_timeout_s=0.5))


@pytest.mark.parametrize("personality", PERSONALITIES)
def test_command_rejection_is_a_clear_error(harness, personality):
    mock, ports = harness.mock(personality)
    link = harness.link(ports[0])
    with pytest.raises(CommandRejected, match="MAV_CMD_DO_FENCE_ENABLE rejected by the autopilot: MAV_RESULT_UNSUPPORTED"):
        link.command(mav.MAV_CMD_DO_FENCE_ENABLE, [1])
    if personality == "ardupilot":  # takeoff while disarmed is refused, with the command named
        with pytest.raises(CommandRejected, match="MAV_CMD_NAV_TAKEOFF"):
            SimulationCommands(link).takeoff(5.0)
    else:  # PX4 takes it as a mode intention (Takeoff) and stays on the ground, disarmed (measured on PX4 SITL)
        SimulationCommands(link).takeoff(5.0)
        mode, armed, state = mock.snapshot()
        assert mode == "TAKEOFF" and not armed and state.on_ground


@pytest.mark.parametrize("personality", PERSONALITIES)
@pytest.mark.slow
def test_setpoints_move_vehicle_in_body_frame(harness, personality):
    mock, link = harness.flying(personality)
    _, _, st = mock.snapshot()
    yaw0 = st.yaw_rad
    # forward 2 m/s, right 1 m/s (body FRD), climb 0.5 m/s, no yaw rate
    for _ in range(40):
        assert link.send_velocity_body(2.0, 1.0, -0.5, 0.0)
        time.sleep(0.05)
    _, _, st = mock.snapshot()
    c, s = math.cos(yaw0), math.sin(yaw0)
    vn, ve, vd = st.velocity_ned_m_s
    fwd, right = c * vn + s * ve, -s * vn + c * ve
    # the direction is the body frame's (forward twice right); the speed may fall short of the command: PX4's
    # velocity loop against SIH's drag flies 10-15 % below it for many seconds (the calibrated PX4 mock)
    assert right / fwd == pytest.approx(0.5, abs=0.05)
    assert fwd == pytest.approx(2.0, rel=0.2)
    assert right == pytest.approx(1.0, rel=0.2)
    assert vd == pytest.approx(-0.5, abs=0.15)
    frames = {sp.frame for sp in mock.setpoints_since(0.0) if sp.applied}
    assert frames == ({mav.MAV_FRAME_BODY_OFFSET_NED} if personality == "ardupilot" else {mav.MAV_FRAME_BODY_NED})
    assert all(sp.type_mask == 1479 for sp in mock.setpoints_since(0.0))
    # yaw rate: heading turns clockwise at the commanded rate (in simulated time)
    _, _, st0 = mock.snapshot()
    t0 = mock.sim_time_s
    for _ in range(15):  # about 3 simulated seconds: stays below half a turn
        link.send_velocity_body(0.0, 0.0, 0.0, 0.4)
        time.sleep(0.05)
    _, _, st1 = mock.snapshot()
    dt = mock.sim_time_s - t0
    turned = math.atan2(math.sin(st1.yaw_rad - st0.yaw_rad), math.cos(st1.yaw_rad - st0.yaw_rad))
    assert turned > 0
    assert turned / dt == pytest.approx(0.4, rel=0.3)
    assert st1.yaw_rate_rad_s == pytest.approx(0.4, abs=0.05)


@pytest.mark.parametrize("personality", PERSONALITIES)
@pytest.mark.slow
def test_setpoints_are_clamped_to_limits(harness, personality):
    mock, link = harness.flying(personality, link_kw={"limits": link_config_from_mapping(
        {"limits": {"max_horizontal_speed_m_s": 1.0, "max_up_speed_m_s": 0.5, "max_yaw_rate_rad_s": 0.2}}).limits})
    t0 = mock.sim_time_s
    for _ in range(10):
        link.send_velocity_body(30.0, 40.0, -9.0, 5.0)
        time.sleep(0.05)
    sps = [sp for sp in mock.setpoints_since(t0) if sp.applied]
    assert sps
    for sp in sps:
        assert math.hypot(sp.velocity_ned_m_s[0], sp.velocity_ned_m_s[1]) == pytest.approx(1.0, abs=1e-3)
        assert sp.velocity_ned_m_s[2] == pytest.approx(-0.5, abs=1e-4)
        assert sp.yaw_rate_rad_s == pytest.approx(0.2, abs=1e-4)
    with pytest.raises(ValueError, match="vx_m_s"):
        link.send_velocity_body(float("nan"), 0.0, 0.0, 0.0)


@pytest.mark.parametrize("personality", PERSONALITIES)
@pytest.mark.slow
def test_stale_setpoints_give_one_brake_then_silence(harness, personality):
    # the link's timeout is real time, the mock's simulated: keep the link's below PX4's COM_OF_LOSS_T / speedup
    mock, link = harness.flying(personality, link_kw={"setpoint_timeout_s": 0.15})
    for _ in range(20):
        link.send_velocity_body(3.0, 0.0, 0.0, 0.0)
        time.sleep(0.05)
    stopped_at = time.monotonic()
    event = link.events.get(timeout=5.0)
    assert event.kind == "brake"
    time.sleep(1.0)
    after = [s for s in link.sent_setpoints if s.time_s > stopped_at]
    assert [s.kind for s in after] == ["brake"]
    assert after[0].setpoint.vx_m_s == 0.0 and after[0].setpoint.yaw_rate_rad_s == 0.0
    assert after[0].time_s - stopped_at == pytest.approx(link.cfg.setpoint_timeout_s, abs=0.4)
    last = mock.setpoints_since(0.0)[-1]
    assert last.velocity_ned_m_s == (0.0, 0.0, 0.0)
    wait_until(lambda: math.hypot(*mock.snapshot()[2].velocity_ned_m_s[:2]) < 0.3, 10, "vehicle to brake")


@pytest.mark.parametrize("personality", PERSONALITIES)
@pytest.mark.slow
def test_pilot_mode_change_stops_commanding_within_one_cycle(harness, personality):
    mock, link = harness.flying(personality)
    pilot_mode = "LOITER" if personality == "ardupilot" else "POSCTL"
    results = []
    changed_at_sim = None
    for i in range(200):
        if i == 10:
            changed_at_sim = mock.sim_time_s
            mock.pilot_set_mode(pilot_mode)
        mode_seen = link.telemetry.mode
        sent = link.send_velocity_body(1.0, 0.0, 0.0, 0.0)
        results.append((mode_seen, sent))
        if i > 10 and not sent:
            break
        time.sleep(0.05)
    # the first cycle that saw the new mode did not send, nor did any later one
    first_seen = next(i for i, (m, _) in enumerate(results) if m == pilot_mode)
    assert all(not sent for _, sent in results[first_seen:])
    assert all(sent for _, sent in results[:10])
    event = next(e for e in list(link.events.queue) if e.kind == "aborted")
    assert pilot_mode in event.reason
    gate = link.can_command
    assert not gate.ok and "aborted" in gate.reason
    # the mock never applied a setpoint after the pilot took over
    assert not any(sp.applied for sp in mock.setpoints_since(changed_at_sim))
    # following stays off even when the mode comes back, until explicitly restarted
    SimulationCommands(link).set_mode("GUIDED") if personality == "ardupilot" else None
    if personality == "ardupilot":
        wait_until(lambda: link.telemetry.mode == "GUIDED", 5, "GUIDED again")
        assert not link.send_velocity_body(1.0, 0.0, 0.0, 0.0)
        assert link.start_following().ok
        assert link.send_velocity_body(1.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("personality", PERSONALITIES)
@pytest.mark.slow
def test_link_cut_is_noticed_and_commanding_stops(harness, personality):
    mock, link = harness.flying(personality, link_kw={"link_timeout_s": 1.0})
    for _ in range(10):
        assert link.send_velocity_body(1.0, 0.0, 0.0, 0.0)
        time.sleep(0.05)
    mock.cut_link()
    cut_at = time.monotonic()
    while time.monotonic() - cut_at < 5.0:
        if not link.send_velocity_body(1.0, 0.0, 0.0, 0.0):
            break
        time.sleep(0.05)
    noticed_after = time.monotonic() - cut_at
    assert noticed_after < 1.0 + 0.6  # link_timeout_s plus at most a heartbeat period of slack
    assert "link lost" in link.can_command.reason
    assert any(e.kind == "aborted" and "link lost" in e.reason for e in list(link.events.queue))
    # the vehicle acts on its own: ArduPilot stops after GUID_TIMEOUT; PX4 leaves OFFBOARD after COM_OF_LOSS_T
    # and, without RC (as this vehicle and a SITL), returns home (measured on PX4 SITL SIH)
    if personality == "px4":
        wait_until(lambda: mock.snapshot()[0] == "RTL", 10, "PX4's offboard-loss failsafe")
    else:
        wait_until(lambda: math.hypot(*mock.snapshot()[2].velocity_ned_m_s[:2]) < 0.2, 10, "vehicle to stop")
    mock.restore_link()
    wait_until(lambda: link.link_alive, 5, "link restored")
    assert not link.can_command.ok  # still latched until start_following()


def test_gate_requires_armed_airborne_and_follow_mode(harness):
    mock, ports = harness.mock("ardupilot")
    link = harness.link(ports[0])
    assert "disarmed" in link.can_command.reason
    sim = SimulationCommands(link)
    sim.set_mode("GUIDED")
    sim.arm()
    wait_until(lambda: link.telemetry.armed, 5, "armed")
    assert "not airborne" in link.can_command.reason
    assert not link.send_velocity_body(1.0, 0.0, 0.0, 0.0)
    assert link.stats.setpoints_refused == 1
    assert not mock.setpoints_since(0.0)


def test_config_validation_messages():
    with pytest.raises(LinkConfigError, match="limits.max_horizontal_speed_m_s = -1"):
        link_config_from_mapping({"limits": {"max_horizontal_speed_m_s": -1}})
    with pytest.raises(LinkConfigError, match="unknown key"):
        link_config_from_mapping({"urll": "udpin:0.0.0.0:14550"})
    with pytest.raises(LinkConfigError, match="stream_rates_hz.NOT_A_MESSAGE"):
        link_config_from_mapping({"stream_rates_hz": {"NOT_A_MESSAGE": 1}})
    with pytest.raises(LinkConfigError, match="gimbal.protocol"):
        link_config_from_mapping({"gimbal": {"protocol": "v3"}})
    cfg = link_config_from_mapping({"url": "tcp:127.0.0.1:5760", "camera_tracking": {"gcs_system_ids": [200]}})
    assert cfg.camera_tracking.gcs_system_ids == (200,)
    with pytest.raises(LinkConfigError, match="url"):
        AutopilotLink(LinkConfig(url="/dev/does-not-exist-ttyX"))
