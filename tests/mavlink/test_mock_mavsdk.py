"""MAVSDK 4.x (an independent MAVLink implementation) as a ground station against the mock."""
from __future__ import annotations

import math

import time

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Offboard, VelocityBodyYawspeed  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

from mavlink_helpers import wait_until  # noqa: E402

# MAVSDK FlightMode enum values
POSCTL, HOLD, OFFBOARD = 11, 3, 7


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
@pytest.mark.slow
def test_mavsdk_sees_reads_and_commands_the_mock(harness, personality):
    mock, ports = harness.mock(personality, speedup=2.0)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpout://127.0.0.1:{ports[0]}")
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover the mock"
        tel, act = Telemetry(system), Action(system)
        pos = wait_until(lambda: (lambda p: p if abs(p.latitude_deg - mock.home[0]) < 1e-5 else None)(tel.position()),
                         10, "MAVSDK position")
        assert pos.relative_altitude_m == pytest.approx(0.0, abs=0.1)
        # the first ATTITUDE may come after the first position (MAVSDK reports NaN until then): wait for it
        att = wait_until(lambda: (lambda a: a if math.isfinite(a.roll_deg) else None)(tel.attitude_euler()), 10,
                         "MAVSDK attitude")
        assert att.roll_deg == pytest.approx(0.0, abs=1.0)
        assert tel.armed() is False
        wait_until(lambda: tel.health().is_armable and tel.health().is_global_position_ok
                   and tel.health().is_home_position_ok, 10, "MAVSDK health")
        act.arm()
        wait_until(lambda: tel.armed(), 10, "MAVSDK armed")
        act.set_takeoff_altitude(4.0)
        act.takeoff()
        wait_until(lambda: tel.position().relative_altitude_m > 3.5, 20, "takeoff seen by MAVSDK")
        if personality == "px4":  # PX4: TAKEOFF, then HOLD at the takeoff altitude
            wait_until(lambda: int(tel.flight_mode()) == HOLD, 10, "HOLD flight mode")
        assert mock.snapshot()[0] == ("GUIDED" if personality == "ardupilot" else "HOLD")
        off = Offboard(system)
        off.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0))
        time.sleep(1.0)  # PX4 needs > 1 s (simulated) of setpoint stream before OFFBOARD
        off.start()
        assert off.is_active()
        wait_until(lambda: mock.snapshot()[2].velocity_ned_m_s[0] > 0.8, 10, "MAVSDK velocity moving the mock")
        assert mock.snapshot()[0] == ("GUIDED" if personality == "ardupilot" else "OFFBOARD")
        off.stop()
    finally:
        sdk.destroy() if hasattr(sdk, "destroy") else None
