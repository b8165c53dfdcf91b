"""Closed-loop simulated flights: mocked autopilot (or a running SITL) + synthetic camera + the app's follow loop.

The whole product runs as in flight: the app's :class:`app.mavlink.link.AutopilotLink` talks MAVLink over
loopback UDP to the vehicle; the synthetic camera renders what the vehicle's camera sees from the vehicle's
pose; :class:`app.follow_loop.FollowLoop` tracks, filters, controls and sends setpoints.

Time: with the mock, the simulation is *paced* by the loop (the mock runs up to the next frame's instant and
waits), so a flight runs as fast as the machine renders and tracks, and never outruns the app. With
``connect`` (a real SITL) everything runs in real time. Scenario time 0 is the moment the ground station's
target selection is applied (after take-off); the target waits at its start until then.

World frames: the scenario is in its own NED frame; the vehicle's local NED frame (home = where it took off)
is placed at the scenario's start point and rotated by the start yaw, so the vehicle starts behind the target
looking at it.
"""
from __future__ import annotations

import contextlib
import logging
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from app.flight_record import FlightRecorder, RecordHeader
from app.follow_loop import FollowLoop, LoopConfig
from app.follow_session import FollowSession
from app.frame_sources import Frame
from app.link_setup import link_config_for
from app.mavlink.config import LinkConfig
from app.mavlink.config import DEFAULT_STREAM_RATES_HZ
from app.mavlink.errors import LinkError
from app.mavlink.link import AutopilotLink
from app.mavlink.modes import AutopilotKind
from app.mavlink.telemetry import Telemetry
from common.errors import UserError
from control.config import CameraConfig, ControlConfig
from sim_replay.flights.loopback import loopback_vehicle
from sim_replay.flights.simulation_commands import SimulationCommands, retry_refused
from sim_replay.mock_autopilot import MockAutopilot, MockConfig
from sim_replay.mock_autopilot.config import GimbalModelConfig
from sim_replay.synthetic.camera import CameraPose, SyntheticCamera
from sim_replay.synthetic.scenario import Scenario
from tracker.interface import Tracker

log = logging.getLogger(__name__)

#: Telemetry rates the replay asks for (Hz): the loop reads pose every frame.
REPLAY_STREAM_RATES_HZ = {**DEFAULT_STREAM_RATES_HZ, "ATTITUDE": 30.0, "LOCAL_POSITION_NED": 30.0,
                          "GIMBAL_DEVICE_ATTITUDE_STATUS": 30.0, "GLOBAL_POSITION_INT": 10.0}


@dataclass
class FlightOptions:
    """A closed-loop flight.

    Attributes:
        personality: ``ardupilot`` or ``px4`` (the mock's personality; ignored with ``connect``).
        connect: pymavlink URL of a running SITL / mock to fly instead of starting the mock.
        speedup: the mock's maximum simulated-time rate (the loop paces it anyway).
        duration_s: flight length (simulated seconds after the target selection); default: the scenario's.
        camera_stall_from_s, camera_stall_to_s: scenario times during which the camera delivers nothing.
        pilot_mode_change_at_s: scenario time at which the "pilot" switches the vehicle out of the follow mode.
        link_cut_at_s, link_restore_at_s: scenario times of a link cut / restore.
        record_path, video_path: outputs (``None``: not written).
        progress: print a progress line to stderr about once a second.
        on_frame: called after each processed frame with ``(frames processed, frames in the flight)``, once the
            frame's record line is written (a tuner scores the flight so far at checkpoints); an exception it
            raises ends the flight (shut down as at the end of the scenario) and propagates to the caller.
        target_system: MAVLink system id of the vehicle (``connect``; PX4 SITL instance N has N + 1).
        mock_gimbal: the mock's gimbal protocol: ``v2``, ``legacy`` or ``none`` (a vehicle without a gimbal: the
            camera is fixed to the body at the control configuration's ``camera.fixed_pitch_deg``).
        mock_latency_s: the paced mock only: how long (simulated s) after a frame's capture its setpoint reaches the
            vehicle. ``0`` (default): at once (the mock's clock waits for the loop). ``None``: the loop's own measured
            rendering and processing time, as on a real-time autopilot: the mock runs on by the frame's rendering time
            plus the previous frame's processing time before the loop reads telemetry and sends, and the frames that
            arrive while the loop is still busy are dropped (as ``connect`` drops them). A number: that fixed
            latency, frames dropped the same way.
    """

    personality: str = "ardupilot"
    connect: Optional[str] = None
    speedup: float = 20.0
    duration_s: Optional[float] = None
    camera_stall_from_s: Optional[float] = None
    camera_stall_to_s: Optional[float] = None
    pilot_mode_change_at_s: Optional[float] = None
    link_cut_at_s: Optional[float] = None
    link_restore_at_s: Optional[float] = None
    record_path: Optional[Path] = None
    video_path: Optional[Path] = None
    progress: bool = False
    loop: LoopConfig = field(default_factory=LoopConfig)
    on_frame: Optional[Callable[[int, int], None]] = None
    target_system: int = 1
    mock_gimbal: str = "v2"
    mock_latency_s: Optional[float] = 0.0


@dataclass
class FlightResult:
    """What a flight produced: frames processed, wall time, final follow state, and per-frame summaries."""

    frames: int
    wall_s: float
    sim_s: float
    final_state: str
    states: list[str]
    distances_m: list[float]
    vehicle_speeds_m_s: list[float]
    target_in_frame: list[bool]
    setpoints_sent: int
    events: list[str]
    record_path: Optional[Path]
    video_path: Optional[Path]


def replay_link_config(url: str, control: ControlConfig, **overrides: Any) -> LinkConfig:
    """The link configuration of a simulated flight: limits from ``control``, telemetry at the replay rates
    (pose every frame), a 2 s setpoint timeout (the paced simulation may run slower than real time) and a
    1 s HEARTBEAT margin: the paced mock is held while the app computes a frame, so its HEARTBEATs pause
    for as long as a slow frame takes (a real autopilot's would not)."""
    overrides.setdefault("heartbeat_margin_s", 1.0)
    return link_config_for(url, control, stream_rates_hz=dict(REPLAY_STREAM_RATES_HZ), setpoint_timeout_s=2.0,
                           **overrides)


def point_gimbal(link: AutopilotLink, pitch_deg: float, timeout_s: float) -> None:
    """Simulation set-up: point the gimbal to ``pitch_deg`` (body-relative, degrees) and wait until it is there
    (nothing to do on a vehicle without a gimbal protocol)."""
    if link.gimbal.protocol not in ("v2", "legacy"):
        return
    target = math.radians(pitch_deg)
    link.gimbal.set_angles(target, 0.0)
    wait_for(lambda: link.telemetry.gimbal_pitch_rad is not None and abs(link.telemetry.gimbal_pitch_rad - target) < 0.02,
             timeout_s, "the gimbal to reach its start angle")


#: ``FlightOptions.mock_latency_s = None``: a measured processing time above this (s) is taken as this (a stall, e.g.
#: the tracker's first call, is not a latency the vehicle would keep flying blind through).
MAX_MOCK_LATENCY_S = 0.5


def advance_mock(mock: MockAutopilot, sim_time_s: float) -> None:
    """Let the paced mock run up to ``sim_time_s`` (simulated seconds), wait until it is there, and give the
    telemetry of that instant a moment to reach the link."""
    mock.run_until(sim_time_s)
    wait_for(lambda: mock.sim_time_s >= sim_time_s - 1e-6, 10.0, "the simulation clock")
    time.sleep(0.002)


def control_for_scenario(base: ControlConfig, scenario: Scenario) -> ControlConfig:
    """The scenario fixes the mission geometry: follow distance and height (and the camera's field of view);
    speeds are raised to the scenario's ``vehicle.max_speed_m_s`` if the base configuration is slower; and, unless
    ``base`` sets one, ``follow.ground_point_offset_m`` is half the target's length (the ground-plane distance is
    measured to the box's bottom edge, the target's near end; the follow distance is to its centre).
    Everything else (gains, filter, state machine, limits) comes from ``base``."""
    import dataclasses

    from control.config_io import validate_config

    v = scenario.vehicle
    limits = base.limits
    speed = max(base.follow.max_speed_m_s, v.max_speed_m_s)
    limits = dataclasses.replace(limits, max_horizontal_speed_m_s=max(limits.max_horizontal_speed_m_s, speed))
    offset = base.follow.ground_point_offset_m or scenario.target.dimensions_m()[0] / 2.0
    follow = dataclasses.replace(base.follow, desired_distance_m=v.follow_distance_m, max_speed_m_s=speed,
                                 ground_point_offset_m=offset)
    height = dataclasses.replace(base.height, desired_height_m=v.height_m)
    camera = dataclasses.replace(base.camera, hfov_deg=scenario.camera.hfov_deg, vfov_deg=0.0)
    return validate_config(dataclasses.replace(base, follow=follow, height=height, camera=camera, limits=limits),
                           f"scenario {scenario.name}")


class _Placement:
    """Vehicle local NED (home at take-off) <-> scenario world NED.

    Until :meth:`anchor` the vehicle's local origin is the scenario's start point and its local north the scenario's
    start heading; :meth:`anchor` maps the vehicle's pose when the flight starts (after take-off) onto that start
    point and heading instead, so a vehicle that took off facing elsewhere (ArduPilot SITL's home heading is 353
    deg) or drifted starts the flight as the scenario describes, target ahead, as the mock does."""

    def __init__(self, scenario: Scenario) -> None:
        tgt = scenario.target
        motion = tgt.path_motion()
        st = motion.state(0.0)
        v = scenario.vehicle
        heading = math.radians(v.yaw_deg) if v.yaw_deg is not None else st.heading_rad
        if v.start_north_m is not None:
            n0, e0 = v.start_north_m, v.start_east_m or 0.0
        else:
            n0 = st.north_m - v.follow_distance_m * math.cos(heading)
            e0 = st.east_m - v.follow_distance_m * math.sin(heading)
        self.start_ne = np.array([n0, e0])
        self.heading = heading
        self.anchor(0.0, 0.0, 0.0)

    def anchor(self, north_m: float, east_m: float, yaw_rad: float) -> None:
        """The vehicle's local pose (m, rad) that is the scenario's start point and heading."""
        self.local_ne = np.array([north_m, east_m])
        self.yaw0 = self.heading - yaw_rad  # world yaw = local yaw + yaw0
        c, s = math.cos(self.yaw0), math.sin(self.yaw0)
        self.rot = np.array([[c, -s], [s, c]])

    def to_world(self, north_m: float, east_m: float) -> tuple[float, float]:
        w = self.start_ne + self.rot @ (np.array([north_m, east_m]) - self.local_ne)
        return float(w[0]), float(w[1])


def wait_for(predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Poll ``predicate`` every 10 ms; :class:`LinkError` naming ``what`` after ``timeout_s`` seconds."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.01)
    raise LinkError(f"simulation setup: timed out after {timeout_s:.0f} s waiting for {what}")


def fly(scenario: Scenario, tracker: Tracker, tracker_name: str, control: ControlConfig,
        options: FlightOptions) -> FlightResult:
    """Fly ``scenario`` closed loop and return the result (the record and video are written as it flies)."""
    placement = _Placement(scenario)
    camera = SyntheticCamera(scenario)

    def link_config(url: str) -> LinkConfig:
        return replay_link_config(url, control, discovery_timeout_s=15.0, link_timeout_s=3.0,
                                  target_system=options.target_system)

    with contextlib.ExitStack() as stack:  # closes the link, then stops the mock
        mock: Optional[MockAutopilot] = None
        try:
            if options.connect is None:
                mock, link = stack.enter_context(loopback_vehicle(
                    MockConfig(personality=options.personality, speedup=options.speedup,
                               gimbal=GimbalModelConfig(protocol=options.mock_gimbal)), link_config))
            else:
                link = stack.enter_context(contextlib.closing(
                    AutopilotLink.connect(options.connect, link_config(options.connect))))
        except LinkError as exc:
            where = f"at {options.connect}" if options.connect is not None else "(the mocked autopilot)"
            raise UserError(f"cannot connect to the vehicle {where}: {exc}") from None
        def before_follow_mode() -> None:
            _anchor(placement, link, mock)
            if mock is None:  # now, not once in OFFBOARD: PX4 fails safe after COM_OF_LOSS_T without setpoints
                _warm_up(tracker, camera, _pose_from_link(link, placement, control.camera))

        take_off(link, mock, scenario, before_follow_mode)
        return _fly_loop(scenario, camera, placement, tracker, tracker_name, control, options, link, mock)


def _anchor(placement: _Placement, link: AutopilotLink, mock: Optional[MockAutopilot]) -> None:
    """Anchor the scenario on the vehicle's pose after take-off: the mock's true state, or the real autopilot's
    reported position and heading."""
    if mock is not None:
        _, _, st = mock.snapshot()
        placement.anchor(st.position_ned_m[0], st.position_ned_m[1], st.yaw_rad)
        return
    t = link.telemetry
    pos = t.position_ned_m or (0.0, 0.0, 0.0)
    placement.anchor(pos[0], pos[1], t.yaw_rad or 0.0)


#: The vehicle counts as hovering (before a flight starts) within these of its height (m) and below this speed (m/s).
SETTLED_HEIGHT_M = 0.5
SETTLED_SPEED_M_S = 0.3


def _settled(t: Telemetry, height_m: float) -> bool:
    """True while the vehicle hovers at ``height_m`` (m above home): within :data:`SETTLED_HEIGHT_M` of it and
    slower than :data:`SETTLED_SPEED_M_S` in every axis."""
    v = t.velocity_ned_m_s
    h = t.height_above_home_m
    return (h is not None and abs(h - height_m) <= SETTLED_HEIGHT_M
            and v is not None and max(abs(c) for c in v) < SETTLED_SPEED_M_S)


def take_off(link: AutopilotLink, mock: Optional[MockAutopilot], scenario: Scenario,
             before_follow_mode: Optional[Callable[[], None]] = None) -> None:
    """Simulation only: arm, take off to the scenario height, point the gimbal, then (PX4) enter the follow mode
    (ArduPilot's GUIDED comes before arming). ``before_follow_mode`` runs once the vehicle hovers, before PX4's
    OFFBOARD: anything slow belongs there, since from OFFBOARD on the flight loop must stream setpoints (PX4 SITL
    failed safe to Return within 1 s of the harness warming its tracker up there, and its navigator then took
    gimbal control to neutralise the gimbal)."""
    sim = SimulationCommands(link)
    height = scenario.vehicle.height_m
    kind = link.autopilot
    if kind is AutopilotKind.ARDUPILOT:
        retry_refused(lambda: sim.set_mode("GUIDED"), 90.0, "GUIDED mode (ArduPilot needs a position estimate)")
    sim.arm(retry_for_s=90.0)
    sim.takeoff(height)
    pace = mock.cfg.speedup if mock is not None else 1.0
    sim.wait_until(lambda t: (t.height_above_home_m or 0.0) > height - 0.5, 60.0 + 2 * height / pace)
    point_gimbal(link, scenario.vehicle.gimbal_pitch_deg, 20.0)
    if kind is AutopilotKind.PX4:
        # PX4 ends its Takeoff mode itself (then Hold); the link offers setpoints only to an airborne vehicle,
        # which a vehicle still taking off is not.
        sim.wait_until(lambda t: t.mode != "TAKEOFF", 20.0 + 10.0 / pace)
        # PX4 SIH overshoots its take-off altitude by up to 2 m and is still moving when Takeoff ends: settle in Hold
        # first, as a pilot would before handing over (the flight otherwise starts climbing and drifting).
        try:
            sim.wait_until(lambda t: _settled(t, height), 30.0 + 10.0 / pace)
        except LinkError as exc:
            t = link.telemetry
            raise LinkError(f"{exc}: the vehicle did not settle in Hold at {height:.1f} +- {SETTLED_HEIGHT_M} m "
                            f"(height {t.height_above_home_m} m, velocity {t.velocity_ned_m_s} m/s NED)") from None
    if before_follow_mode is not None:
        before_follow_mode()
    if kind is AutopilotKind.PX4:
        # PX4 accepts OFFBOARD only after setpoints have streamed (> 2 Hz) for about 1 s, and leaves it again after
        # COM_OF_LOSS_T without one: the zero setpoints go on until the link sees OFFBOARD (between PX4's ACK and
        # the HEARTBEAT that shows the mode nothing else streams).
        if mock is not None:
            # The mock stays paced: its clock steps with the offers, and is held where the link saw OFFBOARD, for
            # the flight loop to go on from. (It free-ran here before, at fly-matrix's 20x: a pause of 50 ms on a
            # loaded host was a second without setpoints, and PX4's failsafe took the vehicle to Hold, or, once
            # the link had seen OFFBOARD, to Return before the first frame.)
            t = mock.sim_time_s
            for _ in range(16):  # stream densely in simulated time
                t += 0.1
                advance_mock(mock, t)
                link.offer_offboard()
            sim.set_mode("OFFBOARD")
        else:
            sim.enter_offboard()
    wait_for(_offering(link, mock if kind is AutopilotKind.PX4 else None), 20.0,
             f"the follow mode to be active (mode {link.telemetry.mode})")


#: While waiting for PX4's OFFBOARD, a zero setpoint is offered at most this often (s; simulated for the mock):
#: PX4 wants > 2 Hz.
OFFER_INTERVAL_S = 0.05


def _offering(link: AutopilotLink, mock: Optional[MockAutopilot]) -> Callable[[], bool]:
    """A :func:`wait_for` predicate: whether the link may command, offering a zero setpoint while it may not
    (:meth:`AutopilotLink.offer_offboard`: PX4 outside OFFBOARD only) every :data:`OFFER_INTERVAL_S`: of real time,
    or with ``mock`` of the paced mock's simulated time, its clock stepped by as much per poll."""
    last = [mock.sim_time_s if mock is not None else -math.inf]

    def ready() -> bool:
        if link.can_command.ok:
            return True
        if mock is not None:
            last[0] += OFFER_INTERVAL_S
            advance_mock(mock, last[0])
        elif time.monotonic() - last[0] < OFFER_INTERVAL_S:
            return False
        else:
            last[0] = time.monotonic()
        link.offer_offboard()
        return False

    return ready


def _pose_from_mock(mock: MockAutopilot, placement: _Placement, camera: CameraConfig) -> tuple[CameraPose, float]:
    """Camera pose from the mock's true state, and the vehicle's true horizontal speed (m/s). Without a gimbal
    (``gimbal.protocol = "none"``) or with ``camera.mount = "fixed"`` the camera is fixed to the body at
    ``camera.fixed_pitch_deg``."""
    _, _, st = mock.snapshot()
    gp, gy = mock.gimbal_attitude()
    if mock.cfg.gimbal.protocol == "none" or camera.mount == "fixed":
        gp, gy = camera.fixed_pitch_rad, 0.0
    n, e = placement.to_world(st.position_ned_m[0], st.position_ned_m[1])
    # The camera model the app uses: body attitude then body-relative gimbal angles (what the mock reports).
    pose = CameraPose(n, e, max(0.1, -st.position_ned_m[2]), st.yaw_rad + placement.yaw0, gp, roll_rad=st.roll_rad,
                      pitch_rad=st.pitch_rad, gimbal_yaw_rad=gy, stabilised=False, yaw_rate_rad_s=st.yaw_rate_rad_s)
    return pose, math.hypot(st.velocity_ned_m_s[0], st.velocity_ned_m_s[1])


def _pose_from_link(link: AutopilotLink, placement: _Placement, camera: CameraConfig) -> CameraPose:
    """Camera pose from what the real autopilot reports (nothing from the harness's own state).

    With a v2 gimbal: the attitude of GIMBAL_DEVICE_ATTITUDE_STATUS as decoded per its flags (pitch relative
    to the horizon, yaw relative to the heading), i.e. a stabilised camera. With a legacy mount: MOUNT_STATUS
    angles, stabilised. Without a gimbal, or with ``camera.mount = "fixed"``: a camera fixed to the body at
    ``camera.fixed_pitch_deg`` that tilts with the vehicle's reported roll and pitch.
    """
    t = link.telemetry
    pos = t.position_ned_m or (0.0, 0.0, -(t.relative_alt_m or 10.0))
    n, e = placement.to_world(pos[0], pos[1])
    height = max(0.1, t.height_above_home_m if t.height_above_home_m is not None else -pos[2])
    yaw = (t.yaw_rad or 0.0) + placement.yaw0
    rate = t.yaw_rate_rad_s or 0.0
    if not link.gimbal.present or camera.mount == "fixed":
        return CameraPose(n, e, height, yaw, camera.fixed_pitch_rad, roll_rad=t.roll_rad or 0.0,
                          pitch_rad=t.pitch_rad or 0.0, stabilised=False, yaw_rate_rad_s=rate)
    if t.gimbal_source == "v2" and t.gimbal_pitch_horizon_rad is not None:
        return CameraPose(n, e, height, yaw, t.gimbal_pitch_horizon_rad, gimbal_yaw_rad=t.gimbal_yaw_heading_rad or 0.0,
                          stabilised=True, yaw_rate_rad_s=rate)
    return CameraPose(n, e, height, yaw, t.gimbal_pitch_rad if t.gimbal_pitch_rad is not None
                      else camera.fixed_pitch_rad, gimbal_yaw_rad=t.gimbal_yaw_rad or 0.0,
                      stabilised=True, yaw_rate_rad_s=rate)


def _fly_loop(scenario: Scenario, camera: SyntheticCamera, placement: _Placement, tracker: Tracker,
              tracker_name: str, control: ControlConfig, options: FlightOptions, link: AutopilotLink,
              mock: Optional[MockAutopilot]) -> FlightResult:
    fps = scenario.camera.fps
    duration = options.duration_s if options.duration_s is not None else scenario.duration_s
    n_frames = int(round(duration * fps))
    header = RecordHeader(image_size=(scenario.camera.width_px, scenario.camera.height_px), tracker=tracker_name,
                          source=f"synthetic camera, scenario {scenario.name}", control=control, scenario=scenario.name,
                          personality=options.personality if options.connect is None else None,
                          connect=options.connect)
    session = FollowSession(tracker, header, link, loop_config=options.loop, record_path=options.record_path,
                            video_path=options.video_path, video_fps=fps)
    loop, recorder = session.loop, session.recorder
    desired = control.follow.desired_distance_m
    t0_sim = mock.sim_time_s if mock is not None else 0.0
    t0_wall = time.monotonic()
    states: list[str] = []
    distances: list[float] = []
    speeds: list[float] = []
    in_frame: list[bool] = []
    events: list[str] = []
    last_progress = t0_wall
    ended = "end of scenario"
    latency_s = options.mock_latency_s if options.mock_latency_s is not None else 0.0  # capture to setpoint, s
    processing_s = 0.0  # mock_latency_s None: the previous frame's processing time (the prediction for this one)
    flown_s = 0.0
    busy_until_s = -math.inf  # paced mock with a latency: the loop's scenario time of its next free moment
    try:
        for k in range(n_frames):
            t_s = k / fps
            flown_s = (k + 1) / fps  # frames dropped as a real-time camera drops them still pass
            if mock is not None:
                advance_mock(mock, t0_sim + t_s)
                if t_s < busy_until_s - 1e-9:  # the loop is still working on an earlier frame: a real-time camera
                    _inject(k, t_s, fps, options, mock, link, events, recorder)  # drops this one; faults still come
                    continue
            else:
                # A real autopilot runs in real time: like a real camera, frames the loop had no time for are
                # dropped (scenario time stays wall time, so the target and the vehicle share one clock).
                lag = t0_wall + t_s - time.monotonic()
                if lag < -1.0 / fps:
                    continue
                if lag > 0:
                    time.sleep(lag)
            _inject(k, t_s, fps, options, mock, link, events, recorder)
            # The exposure: the pose the camera renders from is read now, so the frame's capture time is now (not
            # after the rendering, while a real autopilot's telemetry runs on): the loop then pairs the frame with
            # the very pose it was rendered from (a body-fixed camera pitches by degrees in 50 ms).
            exposure_s = time.monotonic()
            if mock is not None:
                pose, speed = _pose_from_mock(mock, placement, control.camera)
            else:
                pose = _pose_from_link(link, placement, control.camera)
                v = link.telemetry.velocity_ned_m_s
                speed = math.hypot(v[0], v[1]) if v else math.nan
            stalled = (options.camera_stall_from_s is not None and t_s >= options.camera_stall_from_s
                       and (options.camera_stall_to_s is None or t_s < options.camera_stall_to_s))
            render_started = time.monotonic()
            rendered = camera.render(t_s, pose)
            render_s = time.monotonic() - render_started
            tgt = rendered.target
            dist = math.hypot(tgt.state.north_m - pose.north_m, tgt.state.east_m - pose.east_m)
            truth = {"box_xywh": list(tgt.box_xywh) if tgt.box_xywh else None,
                     "visible_fraction": tgt.visible_fraction, "target_ne_m": [tgt.state.north_m, tgt.state.east_m],
                     "vehicle_ne_m": [pose.north_m, pose.east_m], "vehicle_height_m": pose.height_m,
                     "distance_m": dist, "desired_distance_m": desired, "vehicle_speed_m_s": speed}
            frame = Frame(k, t_s, rendered.image, capture_monotonic_s=exposure_s, truth=truth)
            if k == 0:
                if tgt.box_xywh is None:
                    raise UserError(f"scenario {scenario.name}: the target is not visible in the first frame")
                _select_from_ground_station(loop, frame, tgt.box_xywh)
            measured = mock is not None and options.mock_latency_s is None
            if measured:  # this frame's rendering (the camera's share) and the previous frame's processing time
                latency_s = min(render_s + processing_s, MAX_MOCK_LATENCY_S)
            if mock is not None and latency_s > 0.0:
                # the loop reads telemetry and its setpoint lands one latency after the capture
                advance_mock(mock, t0_sim + t_s + latency_s)
            step = loop.process(None if stalled else frame, t_s)
            if measured:
                lat = step.latency_ms
                processing_s = max(0.0, lat.get("total", 0.0) - lat.get("capture_to_tracker", 0.0)) / 1e3
                latency_s = min(render_s + processing_s, MAX_MOCK_LATENCY_S)
            if mock is not None and latency_s > 0.0:
                busy_until_s = t_s + latency_s
            states.append(step.follow.state.value)
            distances.append(dist)
            speeds.append(speed)
            in_frame.append(tgt.visible_fraction > 0)
            if options.on_frame is not None:
                options.on_frame(len(states), n_frames)
            now = time.monotonic()
            if options.progress and now - last_progress > 1.0:
                last_progress = now
                rate = t_s / max(now - t0_wall, 1e-6)
                print(f"\r  t {t_s:5.1f}/{duration:.0f} s  {step.follow.state.value:<9}  distance {dist:5.1f} m  "
                      f"{rate:4.1f}x real time", end="", file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        ended = "interrupted"
        raise
    finally:
        # The paced mock runs free again after the loop's brake, so it applies it.
        session.end(flown_s, ended, f"flight ended: {ended}",
                    then=(lambda: mock.run_until(None)) if mock is not None else None)
        if options.progress:
            print(file=sys.stderr)
    return FlightResult(frames=len(states), wall_s=time.monotonic() - t0_wall, sim_s=flown_s,
                        final_state=states[-1] if states else "idle", states=states, distances_m=distances, vehicle_speeds_m_s=speeds,
                        target_in_frame=in_frame, setpoints_sent=loop.setpoints_sent, events=events,
                        record_path=options.record_path, video_path=options.video_path)


def _warm_up(tracker: Tracker, camera: SyntheticCamera, pose: CameraPose) -> None:
    """Real time only: one initialise + two track calls on the start view before the clock starts, so the
    tracker's one-off set-up (graph compilation, caches: up to seconds here) does not stall the first frames of
    a flight the autopilot flies in real time. The ground station's selection re-initialises it."""
    rendered = camera.render(0.0, pose)
    if rendered.target.box_xywh is None:
        return
    tracker.initialize(rendered.image, rendered.target.box_xywh)
    for _ in range(2):
        tracker.track(rendered.image)


def _select_from_ground_station(loop: FollowLoop, frame: Frame, box: tuple[float, float, float, float]) -> None:
    """Apply the first-frame ground-truth box as a ground station's TRACK_RECTANGLE would arrive: normalised
    top-left / bottom-right corners through the link's camera-tracking event queue."""
    from app.mavlink.camera_tracking import TrackRectangleRequest

    h, w = frame.image.shape[:2]
    x, y, bw, bh = box
    req = TrackRectangleRequest(x / w, y / h, (x + bw) / w, (y + bh) / h, source_system=255, source_component=190)
    loop.link.camera_tracking.events.put(req)


def _inject(k: int, t_s: float, fps: float, options: FlightOptions, mock: Optional[MockAutopilot],
            link: AutopilotLink, events: list[str], recorder: Optional[FlightRecorder]) -> None:
    """Faults at scenario times (mock only, except the camera stall which is the harness's own)."""
    def at(when: Optional[float]) -> bool:
        # On exactly one frame, the one nearest ``when`` (a time halfway between two frames fired on both).
        return when is not None and k == int(round(when * fps))

    def note(text: str) -> None:
        events.append(f"{t_s:.2f} s: {text}")
        if recorder is not None:
            recorder.event(t_s, "fault", text)

    if options.camera_stall_from_s is not None and at(options.camera_stall_from_s):
        note("camera stalls")
    if mock is None:
        return
    if at(options.pilot_mode_change_at_s):
        mode = "LOITER" if mock.cfg.personality == "ardupilot" else "POSCTL"
        mock.pilot_set_mode(mode)
        note(f"pilot switches to {mode}")
    if at(options.link_cut_at_s):
        mock.cut_link()
        note("link cut")
    if at(options.link_restore_at_s):
        mock.restore_link()
        note("link restored")
