"""Well-formed frames with hostile values (NaN, infinity, huge, negative, out-of-enum) against each MAVLink
endpoint over real UDP: the mock autopilot and the app's link inside a running follow loop. CI runs a few
thousand frames; ``python -m sim_replay.flights.mavlink_fuzz --frames 50000`` is the long run (docs/mavlink.md)."""
from __future__ import annotations

import pytest

from sim_replay.flights.mavlink_fuzz import fuzz_follow_loop, fuzz_mock


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_mock_survives_hostile_values(personality):
    r = fuzz_mock(3000, seed=11, personality=personality)
    assert r.ok, r.problems
    assert r.handled >= 2700
    assert r.rejected > 100  # the hostile commands were denied, not silently taken
    assert r.by_message["COMMAND_LONG"] > 500 and r.by_message["SET_POSITION_TARGET_LOCAL_NED"] > 200


@pytest.mark.slow
def test_follow_loop_survives_hostile_values_and_setpoints_stay_within_limits():
    r = fuzz_follow_loop(3000, seed=5)
    assert r.ok, r.problems
    assert r.handled >= 2700
    assert r.setpoints_checked > 20  # the loop kept following (and sending) while being fuzzed
    assert any(k.startswith("gcs MAV_CMD_CAMERA_TRACK") for k in r.by_message)
