"""Helpers of the MAVLink tests: free loopback ports, the mock autopilot, the app's link, a fake GCS."""
from __future__ import annotations

import time
from typing import Any, Callable

import pytest

from app.mavlink.dialect import mavutil
from app.mavlink.config import LinkConfig
from app.mavlink.link import AutopilotLink
from sim_replay.flights.loopback import free_port
from sim_replay.flights.simulation_commands import SimulationCommands
from sim_replay.mock_autopilot import MockAutopilot, MockConfig

SPEEDUP = 4.0


def wait_until(predicate: Callable[[], Any], timeout_s: float = 10.0, what: str = "condition") -> Any:
    """Poll ``predicate`` until truthy (bounded); fails the test with ``what`` on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}")


class Harness:
    """Creates mocks, links and fake ground stations and closes them all at teardown."""

    def __init__(self) -> None:
        self._closers: list[Callable[[], None]] = []

    def mock(self, personality: str, n_ports: int = 1, **kw: Any) -> tuple[MockAutopilot, list[int]]:
        ports = [free_port() for _ in range(n_ports)]
        kw.setdefault("speedup", SPEEDUP)
        mock = MockAutopilot(MockConfig(personality=personality, listen=tuple(f"udpin:127.0.0.1:{p}" for p in ports),
                                        **kw)).start()
        self._closers.append(mock.stop)
        return mock, ports

    def link(self, port: int, **kw: Any) -> AutopilotLink:
        kw.setdefault("discovery_timeout_s", 10.0)
        link = AutopilotLink.connect(f"udpout:127.0.0.1:{port}", LinkConfig(**kw))
        self._closers.append(link.close)
        return link

    def gcs(self, port: int, sysid: int = 255, compid: int = 190) -> Any:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid)
        self._closers.append(conn.close)
        return conn

    def flying(self, personality: str, altitude_m: float = 5.0, mock_kw: dict | None = None,
               link_kw: dict | None = None) -> tuple[MockAutopilot, AutopilotLink]:
        """Mock + link with the vehicle armed, airborne at ``altitude_m`` and in the follow mode."""
        mock, ports = self.mock(personality, **(mock_kw or {}))
        link = self.link(ports[0], **(link_kw or {}))
        sim = SimulationCommands(link)
        if personality == "ardupilot":
            sim.set_mode("GUIDED")
        sim.arm()
        sim.takeoff(altitude_m)
        sim.wait_until(lambda t: t.landed_state_name == "IN_AIR" and (t.relative_alt_m or 0) > altitude_m - 0.3
                       and t.mode in ("GUIDED", "HOLD"), 20.0)
        if personality == "px4":
            # PX4 needs setpoints streaming for > 1 s (simulated) before it accepts OFFBOARD.
            end = time.monotonic() + 1.6 / mock.cfg.speedup
            while time.monotonic() < end:
                assert link.offer_offboard()
                time.sleep(0.03)
            sim.set_mode("OFFBOARD")
        wait_until(lambda: link.can_command.ok, 10.0, "safety gate to open")
        return mock, link

    def close(self) -> None:
        for closer in reversed(self._closers):
            try:
                closer()
            except Exception:
                pass


def recv_type(conn: Any, mtype: str | list[str], timeout_s: float = 5.0,
              condition: Callable[[Any], bool] = lambda m: True) -> Any:
    """Next message of a type (and condition) on a pymavlink connection, or None after the timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=mtype, blocking=True, timeout=0.1)
        if msg is not None and condition(msg):
            return msg
    return None
