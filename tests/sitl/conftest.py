"""Fixtures of the SITL tests: a running ArduPilot Copter SITL or PX4 SITL (SIH), started fresh for each test in
a temporary folder on ports of its own, and always killed afterwards.

The binaries come from ``ARDUPILOT_SITL`` (+ ``ARDUPILOT_SRC``) and ``PX4_SITL`` (see
:mod:`sim_replay.flights.sitl_process` and ``tools/sitl/README.md``); without them every test here skips, saying which
variable to set. CI has no SITL builds, so these tests skip there.
"""
from __future__ import annotations

from typing import Iterator

import pytest

from sim_replay.flights.sitl_process import SitlProcess, SitlUnavailable, ardupilot_paths, px4_build_dir, start_ardupilot, start_px4


@pytest.fixture
def ardupilot_sitl(request, tmp_path) -> Iterator[SitlProcess]:
    """ArduPilot Copter SITL; ``@pytest.mark.parametrize("ardupilot_sitl", [True], indirect=True)`` adds the
    simulated servo gimbal (copter-gimbal.parm)."""
    try:
        ardupilot_paths()
    except SitlUnavailable as exc:
        pytest.skip(f"ArduPilot SITL not available: {exc}")
    gimbal = bool(getattr(request, "param", False))
    sitl = start_ardupilot(gimbal=gimbal, workdir=tmp_path / "ardupilot")
    try:
        yield sitl
    finally:
        print(f"--- {sitl.kind} SITL console (last lines) ---\n{sitl.log_tail()}")  # shown when a test fails
        sitl.stop()


@pytest.fixture
def px4_sitl(request, tmp_path) -> Iterator[SitlProcess]:
    """PX4 SITL with the SIH quadrotor, fresh parameters (no parameters.bson); ``@pytest.mark.parametrize("px4_sitl",
    [True], indirect=True)`` adds PX4's gimbal manager on servo outputs (``PX4_GIMBAL_PARAMS``)."""
    try:
        px4_build_dir()
    except SitlUnavailable as exc:
        pytest.skip(f"PX4 SITL not available: {exc}")
    sitl = start_px4(workdir=tmp_path / "px4", gimbal=bool(getattr(request, "param", False)))
    try:
        yield sitl
    finally:
        print(f"--- {sitl.kind} SITL console (last lines) ---\n{sitl.log_tail()}")  # shown when a test fails
        sitl.stop()
