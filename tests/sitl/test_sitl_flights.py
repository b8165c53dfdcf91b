"""The product against the real autopilots (issue 14): ArduPilot Copter SITL with and without its simulated
servo gimbal, and PX4 SITL with the SIH quadrotor. Each test starts its own SITL (fresh parameters, own ports)
and kills it afterwards; all skip when the SITL binaries are not configured (``ARDUPILOT_SITL`` /
``PX4_SITL``, see ``tools/sitl/README.md``). Everything runs in real time (about 1-2 minutes per test).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from app.commands.control_options import simulation_base_config
from tracker.factory import build_tracker
from tracker.spec import choose_tracker
from app.flight_record import read_record
from app.mavlink.link import AutopilotLink
from sim_replay.flights.closed_loop import FlightOptions, control_for_scenario, fly, replay_link_config, take_off
from sim_replay.flights.simulation_commands import SimulationCommands
from sim_replay.report.metrics import compute_metrics
from sim_replay.flights.sitl_process import SitlProcess
from sim_replay.synthetic.scenario import load_scenario

pytestmark = [pytest.mark.slow, pytest.mark.sitl]

#: Done-when of issue 14: the target in frame for at least this fraction of the flight.
MIN_IN_FRAME = 0.95


def _link(sitl: SitlProcess) -> AutopilotLink:
    scenario = load_scenario("default")
    control = control_for_scenario(simulation_base_config(None), scenario)
    return AutopilotLink.connect(sitl.url, replay_link_config(sitl.url, control, discovery_timeout_s=30.0,
                                                              link_timeout_s=3.0, target_system=sitl.system_id))


def test_px4_takeoff_climbs_to_the_requested_height(px4_sitl: SitlProcess) -> None:
    # Before: the altitude went out as NaN (home not known yet), PX4 logged "Using default takeoff altitude:
    # 2.5 m", climbed to 2.5 m and held (mode HOLD). As in `replay --connect`, the link connects to a PX4 that is
    # ready to arm, so arming succeeds at once, before the first HOME_POSITION of the 0.5 Hz stream.
    deadline = time.monotonic() + 60.0
    while "Ready for takeoff" not in px4_sitl.log_tail(500_000):
        assert time.monotonic() < deadline, "PX4 not ready for takeoff within 60 s"
        time.sleep(0.5)
    link = _link(px4_sitl)
    try:
        sim = SimulationCommands(link)
        sim.arm(retry_for_s=60.0)
        sim.takeoff(15.0)
        t = sim.wait_until(lambda t: (t.relative_alt_m or 0.0) > 14.5, 60.0)
        assert t.home_alt_amsl_m is not None
        assert "Using default takeoff altitude" not in px4_sitl.log_tail(200_000)
    finally:
        link.close()


def test_ardupilot_without_gimbal_sets_up_with_a_fixed_camera(ardupilot_sitl: SitlProcess) -> None:
    # Before: "timed out after 20 s waiting for the gimbal to reach its start angle" (there is no gimbal).
    link = _link(ardupilot_sitl)
    try:
        assert link.gimbal.protocol == "none" and not link.gimbal.present
        scenario = load_scenario("default")
        take_off(link, None, scenario)
        assert link.can_command.ok
        assert link.telemetry.relative_alt_m > scenario.vehicle.height_m - 1.0
    finally:
        link.close()


def _tracker():
    """The tracker ``sglafollow replay`` flies by default (SGLATrack with the project's weights)."""
    spec = choose_tracker(None, None, None)
    return build_tracker(spec), spec.name


#: The fixed-camera configurations (mount pitch for the airframe's cruise tilt, framing guard calibrated to it).
TUNING = Path(__file__).resolve().parents[2] / "docs" / "tuning"


def fly_default_scenario(sitl: SitlProcess, out: Path, duration_s: float | None = None,
                         config: Path | None = None) -> dict[str, object]:
    """``replay --connect [--config config]`` of the default scenario against ``sitl``; the metrics as a dict."""
    scenario = load_scenario("default")
    control = control_for_scenario(simulation_base_config(str(config) if config else None), scenario)
    tracker, name = _tracker()
    record = out / "record.jsonl"
    result = fly(scenario, tracker, name, control,
                 FlightOptions(connect=sitl.url, target_system=sitl.system_id, duration_s=duration_s,
                               record_path=record))
    m = compute_metrics(read_record(record))
    return {"frames": result.frames, "final_state": result.final_state,
            "in_frame": m.target_in_frame_ratio,
            "distance_error_m": m.distance_error.mean_m if m.distance_error is not None else math.nan,
            "lost_episodes": m.lost_episodes.count}


def assert_follows_the_default_scenario(sitl: SitlProcess, out: Path, config: Path | None = None) -> None:
    """Fly the default scenario against ``sitl``: the target stays in frame and following lasts to the end."""
    m = fly_default_scenario(sitl, out, config=config)
    print(m)
    assert m["in_frame"] >= MIN_IN_FRAME, m
    assert m["final_state"] == "following", m


@pytest.mark.parametrize("ardupilot_sitl", [True], indirect=True, ids=["gimbal"])
def test_ardupilot_with_servo_gimbal_keeps_the_target_in_frame(ardupilot_sitl: SitlProcess, tmp_path: Path) -> None:
    # Before: the gimbal pitch oscillated at +-40 deg/s, the target was lost after 2 s (in frame 7 %).
    assert_follows_the_default_scenario(ardupilot_sitl, tmp_path)


def test_ardupilot_fixed_camera_keeps_the_target_in_frame(ardupilot_sitl: SitlProcess, tmp_path: Path) -> None:
    # Before: 17-30 % in frame: the camera fixed at -45 deg looked 12-23 deg further down whenever the vehicle
    # accelerated or cruised (ArduPilot SITL holds 12 deg of tilt at 5 m/s), the target left the top of the image.
    assert_follows_the_default_scenario(ardupilot_sitl, tmp_path, TUNING / "fixed_camera.toml")


@pytest.mark.xfail(reason="issue 14, open: PX4's SIH quadrotor needs 31 deg of tilt at the car's 6 m/s and flies 10-20 % "
                          "below its speed command; with a camera fixed for hover and cruise it falls 10-30 m behind "
                          "(measured: in frame 100 %, distance error 15-20 m against the mock's 7.8 m, 9.8 m before it "
                          "modelled PX4's PI velocity loop; one of three runs "
                          "lost the small, distant car at 26 s)", strict=False)
def test_px4_sih_fixed_camera_keeps_the_target_in_frame(px4_sitl: SitlProcess, tmp_path: Path) -> None:
    # Before: 17 % in frame (the SIH quadrotor holds 24 deg of tilt at 4.5 m/s).
    assert_follows_the_default_scenario(px4_sitl, tmp_path, TUNING / "fixed_camera_px4_sih.toml")
