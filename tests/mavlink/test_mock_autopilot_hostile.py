"""The mocked autopilot against well-formed commands carrying hostile values (issue 15, defect 3): it answers
MAV_RESULT_DENIED, ignores non-finite setpoints and refuses out-of-range PARAM_SETs, as ArduPilot and PX4 do,
and keeps running (no error in its simulation loop, telemetry keeps coming, its state stays finite)."""
from __future__ import annotations

import math
import time

import pytest

from app.mavlink.dialect import mav

from mavlink_helpers import recv_type, wait_until

NAN = float("nan")


def _command(gcs, command: int, params: list[float], timeout_s: float = 3.0):
    p = list(params) + [0.0] * (7 - len(params))
    for _ in range(3):
        gcs.mav.command_long_send(1, 1, command, 0, *p)
        ack = recv_type(gcs, "COMMAND_ACK", timeout_s / 3, lambda m: m.command == command)
        if ack is not None:
            return ack
    return None


def _assert_alive(mock, gcs) -> None:
    assert mock.tick_errors == 0
    assert mock._thread is not None and mock._thread.is_alive()
    hb = recv_type(gcs, "HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1)
    assert hb is not None
    _, _, st = mock.snapshot()
    assert all(math.isfinite(v) for v in (*st.position_ned_m, *st.velocity_ned_m_s, st.yaw_rad, st.yaw_rate_rad_s))


# (command, parameter index (0-based), extra parameters that make the rest of the command valid)
NAN_COMMANDS = [
    (mav.MAV_CMD_DO_SET_MODE, 1, [1, 4, 0]),
    (mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, [mav.MAVLINK_MSG_ID_ATTITUDE, 100000]),
    (mav.MAV_CMD_SET_MESSAGE_INTERVAL, 1, [mav.MAVLINK_MSG_ID_ATTITUDE, 100000]),
    (mav.MAV_CMD_REQUEST_MESSAGE, 0, [mav.MAVLINK_MSG_ID_HOME_POSITION]),
    (mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, 0, [-2, -2, -1, -1, 0]),
    (mav.MAV_CMD_DO_MOUNT_CONTROL, 6, [-30, 0, 0, 0, 0, 0, mav.MAV_MOUNT_MODE_MAVLINK_TARGETING]),
    (mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 4, [-30, 0, NAN, NAN, 0, 0, 0]),
    (mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, [1]),
]


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_nan_in_any_command_is_denied_and_the_mock_keeps_running(harness, personality):
    mock, ports = harness.mock(personality)
    gcs = harness.gcs(ports[0])
    for command, index, valid in NAN_COMMANDS:
        params = list(valid) + [0.0] * (7 - len(valid))
        for bad in (NAN, math.inf, -math.inf):
            params_bad = list(params)
            params_bad[index] = bad
            ack = _command(gcs, command, params_bad)
            assert ack is not None, f"no ACK for command {command} p{index + 1}={bad}"
            assert ack.result == mav.MAV_RESULT_DENIED, (command, index, bad, ack.result)
    assert not mock.snapshot()[1], "armed on ARM_DISARM with a non-finite param1"
    # a huge or out-of-enum arm value is refused as well; a real 1 still arms
    for value in (0.5, 2.0, 1e30, -1.0):
        assert _command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, [value]).result == mav.MAV_RESULT_DENIED
    assert not mock.snapshot()[1]
    _assert_alive(mock, gcs)
    # the valid versions of the same commands still work afterwards
    assert _command(gcs, mav.MAV_CMD_SET_MESSAGE_INTERVAL, [mav.MAVLINK_MSG_ID_ATTITUDE, 100000]).result == 0
    assert mock._intervals["ATTITUDE"] == pytest.approx(0.1)
    assert _command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, [1]).result == mav.MAV_RESULT_ACCEPTED


@pytest.mark.slow
def test_nan_velocity_setpoints_in_guided_are_ignored(harness):
    mock, link = harness.flying("ardupilot")
    gcs = harness.gcs(mock.links[0].conn.port.getsockname()[1], sysid=255, compid=190)
    _, _, st0 = mock.snapshot()
    t0 = mock.sim_time_s
    ignore_pos = 0b110111000111  # velocity + yaw rate in use (1479)
    for i in range(40):  # about 2 s real, 8 s simulated
        bad = [NAN, math.inf, -math.inf, 1e38][i % 4]
        gcs.mav.set_position_target_local_ned_send(0, 1, 1, mav.MAV_FRAME_BODY_OFFSET_NED, ignore_pos, 0, 0, 0,
                                                   bad, 0.0, 0.0, 0, 0, 0, 0, 0.0 if i % 2 else bad)
        time.sleep(0.05)
    wait_until(lambda: mock.sim_time_s > t0 + 4.0, 10, "simulated time to pass")
    sps = [s for s in mock.setpoints_since(t0) if s.source == (255, 190)]
    assert sps and all(not s.applied for s in sps if not all(math.isfinite(v) for v in s.velocity_ned_m_s))
    _assert_alive(mock, gcs)
    _, _, st = mock.snapshot()
    assert math.hypot(*st.velocity_ned_m_s[:2]) < 13.0  # 1e38 m/s was clamped to the airframe's speed
    assert link.telemetry.position_ned_m is not None and all(math.isfinite(v) for v in link.telemetry.position_ned_m)


@pytest.mark.parametrize("value", [NAN, math.inf, -0.0, -1.0, 0.0, 100.0, 1e30])
def test_param_set_of_a_hostile_value_is_refused(harness, value):
    mock, ports = harness.mock("ardupilot")
    gcs = harness.gcs(ports[0])
    gcs.mav.param_set_send(1, 1, b"GUID_TIMEOUT", value, mav.MAV_PARAM_TYPE_REAL32)
    reply = recv_type(gcs, "PARAM_VALUE", 5.0, lambda m: m.param_id == "GUID_TIMEOUT")
    assert reply is not None and reply.param_value == pytest.approx(3.0)
    assert mock._param("GUID_TIMEOUT") == 3.0 and math.copysign(1.0, mock._param("GUID_TIMEOUT")) > 0
    gcs.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 2.0, mav.MAV_PARAM_TYPE_REAL32)
    reply = recv_type(gcs, "PARAM_VALUE", 5.0, lambda m: m.param_id == "GUID_TIMEOUT" and m.param_value == 2.0)
    assert reply is not None and mock._param("GUID_TIMEOUT") == 2.0
    _assert_alive(mock, gcs)


def test_px4_integer_param_out_of_range_is_refused(harness):
    mock, ports = harness.mock("px4")
    gcs = harness.gcs(ports[0])
    gcs.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", 1e30, mav.MAV_PARAM_TYPE_REAL32)
    reply = recv_type(gcs, "PARAM_VALUE", 5.0, lambda m: m.param_id == "COM_OBL_RC_ACT")
    assert reply is not None and mock._param("COM_OBL_RC_ACT") == 0.0
    _assert_alive(mock, gcs)
