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


def fly_default_scenario(sitl: SitlProcess | None, out: Path, duration_s: float | None = None,
                         config: Path | None = None, personality: str = "ardupilot") -> dict[str, object]:
    """``replay --connect [--config config]`` of the default scenario against ``sitl``; the metrics as a dict.
    ``sitl`` None: the same flight on the mock of ``personality`` with the loop's own latency (``replay
    --mock-latency real``), the mock a real-time SITL flight is compared with."""
    scenario = load_scenario("default")
    control = control_for_scenario(simulation_base_config(str(config) if config else None), scenario)
    tracker, name = _tracker()
    out.mkdir(parents=True, exist_ok=True)
    record = out / "record.jsonl"
    where = (dict(connect=sitl.url, target_system=sitl.system_id) if sitl is not None
             else dict(personality=personality, mock_latency_s=None))
    result = fly(scenario, tracker, name, control,
                 FlightOptions(duration_s=duration_s, record_path=record, **where))
    m = compute_metrics(read_record(record))
    return {"frames": result.frames, "final_state": result.final_state,
            "in_frame": m.target_in_frame_ratio,
            "distance_error_m": m.distance_error.mean_m if m.distance_error is not None else math.nan,
            "lost_episodes": m.lost_episodes.count}


#: Done-when of issue 14: the SITL's distance error at most this multiple of the mock's on the same flight (the mock
#: with the loop's own latency, ``replay --mock-latency real``, as a real-time SITL flight has it).
MAX_DISTANCE_ERROR_VS_MOCK = 1.5


def assert_follows_the_default_scenario(sitl: SitlProcess, out: Path, config: Path | None = None,
                                        personality: str = "ardupilot",
                                        open_gap: str | None = None) -> dict[str, object]:
    """Fly the default scenario against ``sitl``: the target stays in frame and following lasts to the end; then the
    same flight on the mock of ``personality``: the SITL's distance error is within
    :data:`MAX_DISTANCE_ERROR_VS_MOCK` of the mock's. ``open_gap``: where that is still open (issue 14), why; the
    test then xfails on the ratio alone, after the in-frame and following checks passed."""
    m = fly_default_scenario(sitl, out / "sitl", config=config)
    print(m)
    assert m["in_frame"] >= MIN_IN_FRAME, m
    assert m["final_state"] == "following", m
    mock = fly_default_scenario(None, out / "mock", config=config, personality=personality)
    print("mock", mock)
    within = m["distance_error_m"] <= MAX_DISTANCE_ERROR_VS_MOCK * mock["distance_error_m"]
    if not within and open_gap is not None:
        pytest.xfail(f"issue 14, open: distance error {m['distance_error_m']:.1f} m, more than "
                     f"{MAX_DISTANCE_ERROR_VS_MOCK}x the mock's {mock['distance_error_m']:.1f} m: {open_gap}")
    assert within, (m, mock)
    return m


@pytest.mark.parametrize("ardupilot_sitl", [True], indirect=True, ids=["gimbal"])
def test_ardupilot_with_servo_gimbal_keeps_the_target_in_frame(ardupilot_sitl: SitlProcess, tmp_path: Path) -> None:
    # Before: the gimbal pitch oscillated at +-40 deg/s, the target was lost after 2 s (in frame 7 %).
    assert_follows_the_default_scenario(ardupilot_sitl, tmp_path)


def test_ardupilot_fixed_camera_keeps_the_target_in_frame(ardupilot_sitl: SitlProcess, tmp_path: Path) -> None:
    # Before: 17-30 % in frame: the camera fixed at -45 deg looked 12-23 deg further down whenever the vehicle
    # accelerated or cruised (ArduPilot SITL holds 12 deg of tilt at 5 m/s), the target left the top of the image.
    # December 18: 93-96 % (a 2-9 m/s limit cycle behind the 6 m/s car), fixed by steering each frame with the pose
    # at its capture time and the guard's response time of following a ramp. December 19: 1.8-2.8 m, 2.1-2.6x the
    # mock's, until the frame's capture time became the moment its pose was read (not after the rendering).
    # December 24, 12 runs: 0.74-1.82x the mock's (10 of 12 within 1.5x; the SITL's own spread, 0.77-1.46 m).
    assert_follows_the_default_scenario(ardupilot_sitl, tmp_path, TUNING / "fixed_camera.toml")


def test_px4_sih_fixed_camera_keeps_the_target_in_frame(px4_sitl: SitlProcess, tmp_path: Path) -> None:
    # Before: 17 % in frame (the SIH quadrotor holds 24 deg of tilt at 4.5 m/s); then in frame but 15-20 m behind
    # (the mock: 7.8 m), before the pose at capture time and the guard's ramp response time. Then 6.0-7.1 m,
    # 1.5-1.8x the mock's, until the link kept home's height while armed (PX4 re-sends it with +-1 m of noise) and
    # the guard modelled the climb's vertical drag: 3.2-5.5 m, 0.61-1.33x (December 24, 5 runs).
    assert_follows_the_default_scenario(px4_sitl, tmp_path, TUNING / "fixed_camera_px4_sih.toml", personality="px4")


@pytest.mark.parametrize("px4_sitl", [True], indirect=True, ids=["gimbal"])
def test_px4_sih_with_its_gimbal_keeps_the_target_in_frame(px4_sitl: SitlProcess, tmp_path: Path) -> None:
    # Before: the link took gimbal control with the protocol's "-2 = set itself", which PX4 gives to the autopilot
    # itself, and streamed GIMBAL_MANAGER_SET_PITCHYAW, which PX4 does not handle: set-up failed ("timed out after
    # 20 s waiting for the gimbal to reach its start angle"). December 19: PX4's navigator took gimbal control and
    # released it to nobody, every later pitch/yaw command was DENIED (the link now takes control back); the
    # camera's height stepped with GLOBAL_POSITION_INT's relative_alt (now the local position's height).
    assert_follows_the_default_scenario(
        px4_sitl, tmp_path, personality="px4",
        open_gap="PX4 SIH with its gimbal flies 1.18-1.42x the mock's distance error (1.48-1.55 m against "
                 "1.08-1.25 m, December 24), close to the bound; this set-up is not one of issue 14's three "
                 "(docs/sitl.md)")
