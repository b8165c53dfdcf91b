"""The mock autopilot seen by a raw pymavlink ground station: fields, rules and faults."""
from __future__ import annotations

import math
import time

import pytest

from app.mavlink.dialect import mav, mavutil
from app.mavlink.modes import px4_custom_mode, PX4_MAIN_POSCTL
from sim_replay.flights.loopback import free_port
from sim_replay.mock_autopilot import FaultConfig, MockAutopilot, MockConfig
from sim_replay.flights.simulation_commands import SimulationCommands

from mavlink_helpers import recv_type, wait_until


def _cmd(gcs, command, *params, target=(1, 1), timeout_s=5.0):
    p = list(params) + [0.0] * (7 - len(params))
    gcs.mav.command_long_send(target[0], target[1], command, 0, *p)
    return recv_type(gcs, "COMMAND_ACK", timeout_s, lambda m: m.command == command)


@pytest.mark.parametrize("personality,autopilot,custom", [
    ("ardupilot", mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 5),
    ("px4", mav.MAV_AUTOPILOT_PX4, px4_custom_mode(PX4_MAIN_POSCTL)),
])
def test_heartbeat_version_and_unsupported(harness, personality, autopilot, custom):
    mock, ports = harness.mock(personality)
    gcs = harness.gcs(ports[0])
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    hb = recv_type(gcs, "HEARTBEAT", 5.0)
    assert hb is not None and hb.get_srcComponent() == 1
    assert (hb.type, hb.autopilot, hb.custom_mode) == (mav.MAV_TYPE_QUADROTOR, autopilot, custom)
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert bytes(hb.get_msgbuf())[0] == 0xFD  # MAVLink 2 framing
    gcs.mav.command_long_send(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                              0, 0, 0, 0, 0, 0)
    ver = recv_type(gcs, "AUTOPILOT_VERSION", 5.0)  # the mock sends the message, then the ACK
    ack = recv_type(gcs, "COMMAND_ACK", 5.0, lambda m: m.command == mav.MAV_CMD_REQUEST_MESSAGE)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    assert ver.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert _cmd(gcs, mav.MAV_CMD_DO_FENCE_ENABLE, 1).result == mav.MAV_RESULT_UNSUPPORTED
    for name in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "HOME_POSITION",
                 "SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE", "GIMBAL_DEVICE_ATTITUDE_STATUS"):
        assert recv_type(gcs, name, 5.0) is not None, name
    # SET_MESSAGE_INTERVAL changes the rate (simulated Hz)
    assert _cmd(gcs, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, -1).result == 0
    time.sleep(0.3)
    while gcs.recv_match(type="ATTITUDE", blocking=False):
        pass
    assert recv_type(gcs, "ATTITUDE", 0.5) is None


@pytest.mark.slow
def test_ardupilot_brakes_after_guid_timeout(harness):
    mock, link = harness.flying("ardupilot", link_kw={"setpoint_timeout_s": 30.0})
    for _ in range(10):
        link.send_velocity_body(3.0, 0.0, 0.0, 0.0)
        time.sleep(0.05)
    # the app goes silent without braking (its own timeout is 30 s): the autopilot must stop by itself
    last_sim = mock.setpoints_since(0.0)[-1].sim_time_s
    wait_until(lambda: math.hypot(*mock.snapshot()[2].velocity_ned_m_s[:2]) > 2.0, 5, "speed up")
    wait_until(lambda: mock.sim_time_s > last_sim + 2.0, 5)
    assert math.hypot(*mock.snapshot()[2].velocity_ned_m_s[:2]) > 2.0  # still flying the command before 3 s
    wait_until(lambda: math.hypot(*mock.snapshot()[2].velocity_ned_m_s[:2]) < 0.2, 10, "GUID_TIMEOUT brake")
    assert mock.snapshot()[0] == "GUIDED"
    stop_event = [e for e in link.sent_setpoints if e.kind == "brake"]
    assert not stop_event


@pytest.mark.slow
@pytest.mark.parametrize("manual_control, failsafe_mode", [(True, "POSCTL"), (False, "RTL")],
                         ids=["with-rc", "no-rc"])
def test_px4_refuses_offboard_without_stream_and_fails_safe(harness, manual_control, failsafe_mode):
    # COM_OBL_RC_ACT 0 (position mode) needs manual control; without RC (as in a SITL) PX4 falls back to Return
    # (measured on PX4 SITL SIH: offboard loss -> RTL).
    mock, ports = harness.mock("px4", manual_control=manual_control)
    link = harness.link(ports[0])
    sim = SimulationCommands(link)
    sim.arm()
    sim.takeoff(4.0)
    sim.wait_until(lambda t: t.mode == "HOLD", 20)
    with pytest.raises(Exception, match="TEMPORARILY_REJECTED"):
        sim.set_mode("OFFBOARD")
    assert any("Offboard" in text for _, text in mock.statustexts)
    end = time.monotonic() + 1.6 / mock.cfg.speedup
    while time.monotonic() < end:
        link.offer_offboard()
        time.sleep(0.03)
    sim.set_mode("OFFBOARD")
    assert mock.snapshot()[0] == "OFFBOARD"
    wait_until(lambda: mock.snapshot()[0] == failsafe_mode, 5, "COM_OF_LOSS_T failsafe")
    t_last = mock.setpoints_since(0.0)[-1].sim_time_s
    t_failsafe = next(t for t, text in mock.events if f"OFFBOARD -> {failsafe_mode} (failsafe)" in text)
    assert t_failsafe - t_last >= 1.0
    if failsafe_mode == "RTL":  # back over home, then down
        wait_until(lambda: mock.snapshot()[2].on_ground, 60, "the return to land")


@pytest.mark.slow
def test_takeoff_land_and_mode_changes(harness):
    mock, ports = harness.mock("ardupilot")
    link = harness.link(ports[0])
    sim = SimulationCommands(link)
    sim.set_mode("GUIDED")
    sim.arm()
    sim.takeoff(3.0)
    t = sim.wait_until(lambda t: t.landed_state_name == "IN_AIR", 20)
    assert t.relative_alt_m == pytest.approx(3.0, abs=0.4)
    sim.set_mode("LAND")
    sim.wait_until(lambda t: not t.armed, 30)
    assert mock.snapshot()[2].on_ground


@pytest.mark.slow
def test_scheduled_faults_pilot_mode_gps_loss_and_cut(harness):
    faults = FaultConfig(pilot_mode_change_at_s=2.0, gps_loss_at_s=6.0, link_cut_at_s=9.0, link_restore_at_s=30.0)
    mock, ports = harness.mock("ardupilot", start_mode="GUIDED", start_armed_in_air_alt_m=10.0, faults=faults)
    link = harness.link(ports[0], link_timeout_s=1.0)
    wait_until(lambda: link.telemetry.mode == "LOITER", 5, "pilot mode change")
    assert mock.sim_time_s >= 2.0
    wait_until(lambda: link.telemetry.gps_fix_type == mav.GPS_FIX_TYPE_NO_FIX, 5, "GPS loss")
    wait_until(lambda: link.telemetry.mode == "LAND", 5, "GPS-loss failsafe to LAND")
    wait_until(lambda: not link.link_alive, 6, "link cut")
    assert 9.0 <= mock.sim_time_s
    wait_until(lambda: link.link_alive, 10, "link restored")
    assert mock.sim_time_s >= 30.0


@pytest.mark.slow
def test_packet_loss_and_latency(harness):
    mock, ports = harness.mock("px4", faults=FaultConfig(packet_loss=0.3, latency_s=0.4, seed=3))
    gcs = harness.gcs(ports[0])
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    # with 30 % loss each way some commands need several tries
    acks, sent = 0, 0
    start = time.monotonic()
    for _ in range(20):
        sent += 1
        if _cmd(gcs, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION, timeout_s=0.5) is not None:
            acks += 1
    assert 0 < acks < sent
    assert mock.faults.dropped > 0
    # latency: a round trip takes at least 2 x 0.4 simulated seconds
    gcs.mav.command_long_send(1, 1, mav.MAV_CMD_DO_FENCE_ENABLE, 0, 0, 0, 0, 0, 0, 0, 0)
    t0 = time.monotonic()
    ack = recv_type(gcs, "COMMAND_ACK", 5.0, lambda m: m.command == mav.MAV_CMD_DO_FENCE_ENABLE)
    if ack is not None:
        assert time.monotonic() - t0 >= 2 * 0.4 / mock.cfg.speedup * 0.9
    assert time.monotonic() - start < 120


def test_paced_mock_keeps_its_heartbeat_in_real_time(harness):
    """A closed-loop replay holds the simulated clock while the app works on a frame; on a loaded host that
    is seconds of real time. The sim-time streams stand still then, but HEARTBEAT (the liveness signal the
    app's link watchdog judges in real time) keeps coming once per second of real time."""
    mock, ports = harness.mock("ardupilot", speedup=1.0)
    gcs = harness.gcs(ports[0])
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    assert recv_type(gcs, "HEARTBEAT", 5.0) is not None
    mock.run_until(mock.sim_time_s)
    held_at = mock.sim_time_s
    time.sleep(0.3)  # messages already on the wire
    while gcs.recv_match(blocking=False) is not None:
        pass
    counts = {"HEARTBEAT": 0, "ATTITUDE": 0}
    deadline = time.monotonic() + 3.5
    while time.monotonic() < deadline:
        msg = gcs.recv_match(type=list(counts), blocking=True, timeout=0.1)
        if msg is not None:
            counts[msg.get_type()] += 1
    assert mock.sim_time_s == pytest.approx(held_at, abs=1e-6)
    assert counts["ATTITUDE"] == 0  # sim-time streams wait for the clock
    assert 3 <= counts["HEARTBEAT"] <= 5, counts
    mock.run_until(None)
    assert recv_type(gcs, "ATTITUDE", 2.0) is not None


@pytest.mark.parametrize("stabilised", [True, False])
def test_gimbal_holds_its_pitch_against_the_vehicle_lean_when_stabilised(stabilised):
    """ArduPilot's servo mount subtracts the vehicle's lean from its servo demand (``AP_Mount_Servo``), so a
    vehicle that pitches down 10 deg to accelerate leaves the camera where it was pointed; a tilt servo fixed to
    the body pitches the camera with the vehicle. Both in angle and in rate mode (rates are horizon-frame when
    stabilised)."""
    from sim_replay.mock_autopilot.config import GimbalModelConfig
    from sim_replay.mock_autopilot.dynamics import GimbalModel

    g = GimbalModel(GimbalModelConfig(stabilised=stabilised))
    g.set_angles(math.radians(-45.0), 0.0)
    for _ in range(100):
        g.step(0.02, 0.0, 0.0)
    lean = math.radians(-10.0)  # nose down: the camera would look 10 deg further down
    for _ in range(50):
        g.step(0.02, 0.0, lean)
    camera = math.degrees(g.state.pitch_rad + lean)
    assert camera == pytest.approx(-45.0 if stabilised else -55.0, abs=0.1)
    g.set_rates(math.radians(5.0), 0.0)  # 1 s at 5 deg/s up, still leaning
    for _ in range(50):
        g.step(0.02, 0.0, lean)
    camera = math.degrees(g.state.pitch_rad + lean)
    assert camera == pytest.approx(-40.0 if stabilised else -50.0, abs=0.3)


class _HandClock:
    """A simulated clock stepped by the test (the mock's own free-runs with the host's time)."""

    def __init__(self) -> None:
        self.t = 0.0

    def now_s(self) -> float:
        return self.t


@pytest.mark.parametrize("stall_s", [0.0, 2.0])
def test_px4_take_off_ends_at_its_altitude_even_across_a_long_tick(stall_s: float) -> None:
    # fly-matrix with 2 workers: PX4 mock flights failed their set-up ("did not settle in Hold at 25.0 +- 0.5 m
    # (height 29.1 m)"). The mock had computed its take-off climb rate once per tick: a tick that came seconds of
    # simulated time late (a loaded host at 20x) kept climbing at that rate past the take-off altitude. The
    # autopilot's controllers run at their own rate whatever the companion computer does.
    port = free_port()
    mock = MockAutopilot(MockConfig(personality="px4", listen=(f"udpin:127.0.0.1:{port}",)))
    clock = _HandClock()
    mock.clock = clock
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        def command(cmd: int, params: list[float]) -> None:
            gcs.mav.command_long_send(1, 1, cmd, 0, *params)
            for _ in range(200):  # a real byte stream: wait for the mock to receive it
                mock.tick()
                if gcs.recv_match(type="COMMAND_ACK", blocking=False) is not None:
                    return
                time.sleep(0.005)
            raise AssertionError(f"no COMMAND_ACK for command {cmd}")

        gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [1, 0, 0, 0, 0, 0, 0])
        command(mav.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, math.nan, math.nan, math.nan, mock.home[2] + 10.0])
        top, stalled = 0.0, False
        while clock.t < 40.0:
            # one tick that comes stall_s simulated seconds late, about 1 m below the take-off altitude
            late = stall_s > 0.0 and not stalled and mock.model.state.altitude_m > 8.9
            stalled = stalled or late
            clock.t += stall_s if late else 0.05
            mock.tick()
            top = max(top, mock.model.state.altitude_m)
        assert stalled or not stall_s
        assert mock.mode == "HOLD"
        assert top < 10.3
        assert abs(mock.model.state.altitude_m - 10.0) < 0.3
    finally:
        gcs.close()
        mock.close()
