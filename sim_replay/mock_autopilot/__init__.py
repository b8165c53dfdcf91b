"""Mocked autopilot (ArduPilot Copter / PX4 personalities) speaking MAVLink 2 on loopback sockets."""
from __future__ import annotations

from app.mavlink import dialect  # noqa: F401  (selects MAVLink 2 before any pymavlink import)
from sim_replay.mock_autopilot.config import (DynamicsConfig, FaultConfig, GimbalModelConfig, MockConfig,
                                              PERSONALITIES)
from sim_replay.mock_autopilot.clock import SimClock
from sim_replay.mock_autopilot.vehicle import MockAutopilot, ReceivedSetpoint

__all__ = ["DynamicsConfig", "FaultConfig", "GimbalModelConfig", "MockAutopilot", "MockConfig", "PERSONALITIES",
           "ReceivedSetpoint", "SimClock"]
