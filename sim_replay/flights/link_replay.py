"""Benchmark replay through the mocked autopilot (``sglafollow benchmark --through-link``).

A recorded sequence runs through the whole product, open loop: the app's :class:`app.follow_loop.FollowLoop`
tracks every frame, filters the box, runs the follow state machine and the controllers, and sends the
setpoints over the app's MAVLink link (:class:`app.mavlink.link.AutopilotLink`, real MAVLink bytes over loopback
UDP) to a :class:`MockAutopilot` started for the sequence. The recorded video cannot react to the vehicle,
so the result says what the follow controller *would have done* on that footage.

Per sequence:

* the mock starts armed and airborne in GUIDED (ArduPilot personality) at the follow height (synthetic
  sequences: the scenario's ``vehicle.height_m``; else ``control.height.desired_height_m``), its gimbal pointed
  at the scenario's ``vehicle.gimbal_pitch_deg`` (else :attr:`LinkReplayConfig.gimbal_pitch_deg`);
* the mock's simulated clock is paced with :meth:`MockAutopilot.run_until` to each frame's capture time
  ``i / sequence.fps`` (seconds from the first frame), so telemetry and setpoints line up with the video;
* frame 0 initialises the tracker with the ground-truth box (as in one-pass evaluation: frame 0 is not
  tracked, and the search is never re-centred on the filter's prediction, ``prior_policy = "never"``), so the
  boxes are exactly a one-pass run and are written and scored like any benchmark result;
* the follow loop writes a flight record (:mod:`app.flight_record`); the statistics come from it through
  :mod:`sim_replay.report` (:func:`control_stats`).

Units: setpoints are body frame FRD (``vx`` forward, ``vy`` right, ``vz`` down, m/s), yaw rate rad/s; times s;
latency ms.
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Optional

import numpy as np

from app.flight_record import RecordHeader, read_record
from app.follow_loop import LoopConfig
from app.follow_session import FollowSession
from app.frame_sources import Frame
from app.mavlink.config import LinkConfig
from app.mavlink.errors import LinkError
from app.mavlink.link import AutopilotLink
from control.config import ControlConfig
from sim_replay.flights.closed_loop import advance_mock, control_for_scenario, point_gimbal, replay_link_config, wait_for
from sim_replay.datasets.errors import DatasetError
from sim_replay.datasets.sequence import Sequence
from sim_replay.datasets.synthetic import SyntheticSequence
from sim_replay.flights.loopback import loopback_vehicle
from sim_replay.mock_autopilot import MockAutopilot, MockConfig
from sim_replay.mock_autopilot.config import DEFAULT_TELEMETRY_RATES_HZ
from sim_replay.report.metrics import compute_metrics
from sim_replay.report.series import flight_series
from tracker.errors import TrackerInputError
from tracker.interface import Tracker


@dataclass
class LinkReplayConfig:
    """Options of a replay through the link.

    Attributes:
        control: control configuration (filter, state machine, controllers, limits); synthetic sequences take
            the follow distance, height and field of view from their scenario (as closed-loop flights do).
        gimbal_pitch_deg: start gimbal pitch (degrees, negative = down) for sequences that are not synthetic.
        speedup: the mock's maximum simulated-time rate (it is paced to the frames anyway).
        heartbeat_rate_hz: the mock's HEARTBEAT rate (simulated Hz); high so that a slow tracker (seconds of
            real time per simulated second) does not look like a lost link to the app.
        link_timeout_s: the app's link timeout (real seconds without HEARTBEAT), also its HEARTBEAT margin, so
            that a slow tracker holding the paced mock never counts as a link loss.
        setup_timeout_s: limit (real seconds) for the mock, the link and the gimbal to be ready.
    """

    control: ControlConfig = field(default_factory=ControlConfig)
    gimbal_pitch_deg: float = -45.0
    speedup: float = 20.0
    heartbeat_rate_hz: float = 10.0
    link_timeout_s: float = 10.0
    setup_timeout_s: float = 30.0


@dataclass(frozen=True)
class AxisStats:
    """Mean and maximum of ``|value|`` over the frames whose setpoint went on the wire (None without any)."""

    mean_abs: Optional[float]
    max_abs: Optional[float]


@dataclass(frozen=True)
class EpisodeStats:
    """Runs of one follow state: ``count``, ``total_s``, ``longest_s`` (None without runs), all seconds."""

    count: int
    total_s: float
    longest_s: Optional[float]


@dataclass(frozen=True)
class ControlStats:
    """What the follow controller would have done on one sequence.

    Attributes:
        frames: frame lines in the flight record (frames 1..N-1; frame 0 initialises the tracker).
        setpoints_sent: velocity setpoints the app put on the wire.
        setpoints_received: SET_POSITION_TARGET_LOCAL_NED messages the mock received during the sequence.
        setpoints_applied: of those, the ones the mock applied (GUIDED, velocity type mask).
        vx_m_s, vy_m_s, vz_m_s: body-frame velocity setpoints (FRD, m/s), over the sent setpoints.
        yaw_rate_rad_s: yaw-rate setpoints (rad/s), over the sent setpoints.
        saturation_time_s: seconds in command mode ``follow`` with at least one command at its configured
            limit (saturated frames / fps); ``saturation_fraction`` the same as a fraction of those frames.
        time_in_state_s: seconds in each follow state.
        coasting, lost: episodes of the ``coasting`` / ``lost`` states.
        latency_total_ms_p50 / _p99: end-to-end loop latency (capture to end of sending, ms).
        latency_tracker_ms_p50 / _p99: the tracker stage alone (ms).
        record: the flight record file (JSON Lines) the numbers come from.
    """

    frames: int
    setpoints_sent: int
    setpoints_received: int
    setpoints_applied: int
    vx_m_s: AxisStats
    vy_m_s: AxisStats
    vz_m_s: AxisStats
    yaw_rate_rad_s: AxisStats
    saturation_time_s: Optional[float]
    saturation_fraction: Optional[float]
    time_in_state_s: dict[str, float]
    coasting: EpisodeStats
    lost: EpisodeStats
    latency_total_ms_p50: Optional[float]
    latency_total_ms_p99: Optional[float]
    latency_tracker_ms_p50: Optional[float]
    latency_tracker_ms_p99: Optional[float]
    record: str

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(data: dict[str, Any]) -> "ControlStats":
        d = dict(data)
        for key in ("vx_m_s", "vy_m_s", "vz_m_s", "yaw_rate_rad_s"):
            d[key] = AxisStats(**d[key])
        for key in ("coasting", "lost"):
            d[key] = EpisodeStats(**d[key])
        return ControlStats(**d)


def _axis(values: np.ndarray) -> AxisStats:
    a = np.abs(values[np.isfinite(values)])
    return AxisStats(float(a.mean()), float(a.max())) if a.size else AxisStats(None, None)


def control_stats(record_path: Path, fps: float, received: int, applied: int) -> ControlStats:
    """The statistics of a replay's flight record, computed with :mod:`sim_replay.report`.

    Args:
        record_path: the flight record written by the follow loop.
        fps: the sequence's frame rate (Hz), to turn saturated frames into seconds.
        received, applied: setpoints the mock received / applied.
    """
    record = read_record(record_path)
    series = flight_series(record)
    metrics = compute_metrics(record, series)
    sent = np.array([bool((f.get("sent") or {}).get("setpoint")) for f in record.frames], dtype=bool)
    c = series.command
    smooth = metrics.smoothness
    sat_fraction = smooth.saturation_any_fraction
    sat_time = (round(sat_fraction * smooth.follow_frames) / fps) if sat_fraction is not None else None
    lat = metrics.latency

    def p(stage: str, which: str) -> Optional[float]:
        return getattr(lat[stage], which) if stage in lat else None

    def ep(e: Any) -> EpisodeStats:
        return EpisodeStats(e.count, e.total_s, e.longest_s)

    return ControlStats(
        frames=series.num_frames, setpoints_sent=int(sent.sum()), setpoints_received=received,
        setpoints_applied=applied, vx_m_s=_axis(c["vx_body_m_s"][sent]), vy_m_s=_axis(c["vy_body_m_s"][sent]),
        vz_m_s=_axis(c["vz_body_m_s"][sent]), yaw_rate_rad_s=_axis(c["yaw_rate_rad_s"][sent]),
        saturation_time_s=sat_time, saturation_fraction=sat_fraction,
        time_in_state_s=metrics.overview.time_in_state_s, coasting=ep(metrics.coasting_episodes),
        lost=ep(metrics.lost_episodes), latency_total_ms_p50=p("total", "p50_ms"),
        latency_total_ms_p99=p("total", "p99_ms"), latency_tracker_ms_p50=p("tracker", "p50_ms"),
        latency_tracker_ms_p99=p("tracker", "p99_ms"), record=str(record_path))


def _geometry(sequence: Sequence, config: LinkReplayConfig) -> tuple[ControlConfig, float, float]:
    """(control configuration, start height m, start gimbal pitch deg) for the sequence."""
    if isinstance(sequence, SyntheticSequence):
        sc = sequence.scenario
        return control_for_scenario(config.control, sc), sc.vehicle.height_m, sc.vehicle.gimbal_pitch_deg
    return config.control, config.control.height.desired_height_m, config.gimbal_pitch_deg


@contextmanager
def _airborne_vehicle(config: LinkReplayConfig, control: ControlConfig, height_m: float,
                      gimbal_pitch_deg: float) -> Iterator[tuple[MockAutopilot, AutopilotLink]]:
    """A mock airborne in GUIDED at ``height_m`` and the app's link to it, gimbal at its start angle; both are
    closed on exit. Raises :class:`LinkError` when they cannot be set up in ``config.setup_timeout_s``."""
    rates = dict(DEFAULT_TELEMETRY_RATES_HZ, HEARTBEAT=config.heartbeat_rate_hz)
    mock_config = MockConfig(personality="ardupilot", speedup=config.speedup, telemetry_rates_hz=rates,
                             start_armed_in_air_alt_m=height_m, start_mode="GUIDED")

    def link_config(url: str) -> LinkConfig:
        return replay_link_config(url, control, discovery_timeout_s=config.setup_timeout_s,
                                  link_timeout_s=config.link_timeout_s, heartbeat_margin_s=config.link_timeout_s)

    with loopback_vehicle(mock_config, link_config) as (mock, link):
        point_gimbal(link, gimbal_pitch_deg, config.setup_timeout_s)
        wait_for(lambda: link.can_command.ok, config.setup_timeout_s,
                 f"the mock to be airborne in GUIDED (mode {link.telemetry.mode})")
        yield mock, link


def track_through_link(sequence: Sequence, tracker: Tracker, tracker_name: str, record_path: Path,
                       config: LinkReplayConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, ControlStats]:
    """One-pass run of ``sequence`` through the follow loop, the link and a mock started for it.

    Returns ``(boxes (N, 4) pixels, times (N,) s, scores (N,), ControlStats)``: frame 0 is the ground-truth
    init box (time = ``initialize``), later times are the loop's tracker stage. A frame the tracker gave no
    result for (the follow loop caught a :class:`TrackerInputError`) gets a NaN box and score 0, which the
    evaluation treats like any broken prediction. Raises :class:`TrackerInputError` when the init box is
    rejected and :class:`DatasetError` when the mock or link cannot be set up.
    """
    control, height_m, pitch_deg = _geometry(sequence, config)
    n = sequence.num_frames
    boxes = np.full((n, 4), np.nan)
    times = np.zeros(n)
    scores = np.zeros(n)
    with contextlib.ExitStack() as stack:  # closes the link, then stops the mock
        try:
            mock, link = stack.enter_context(_airborne_vehicle(config, control, height_m, pitch_deg))
        except LinkError as exc:
            raise DatasetError(f"sequence {sequence.name}: --through-link: {exc}", sequence.name) from None
        first = sequence.frame(0)
        header = RecordHeader(image_size=(int(first.shape[1]), int(first.shape[0])), tracker=tracker_name,
                              source=f"benchmark sequence {sequence.name} (open loop through the link)",
                              control=control, personality="ardupilot")
        session = FollowSession(tracker, header, link, loop_config=LoopConfig(prior_policy="never"),
                                record_path=record_path)
        loop = session.loop
        t0_sim = mock.sim_time_s
        ended = "end of sequence"
        try:
            t = time.perf_counter()
            if not loop.select_target(Frame(0, 0.0, first, time.monotonic()), sequence.init_box,
                                      "benchmark ground truth"):
                raise TrackerInputError(f"the tracker rejected the init box {sequence.init_box}")
            times[0], boxes[0], scores[0] = time.perf_counter() - t, sequence.init_box, 1.0
            for i in range(1, n):
                t_s = i / sequence.fps
                advance_mock(mock, t0_sim + t_s)
                image = sequence.frame(i)
                gt = sequence.ground_truth[i]
                truth = {"box_xywh": gt.tolist() if sequence.valid[i] else None}
                step = loop.process(Frame(i, t_s, image, capture_monotonic_s=time.monotonic(), truth=truth))
                times[i] = step.latency_ms["tracker"] / 1e3
                if step.track is not None:
                    boxes[i], scores[i] = step.track.box_xywh, step.track.score
        except BaseException:
            ended = "interrupted"
            raise
        finally:
            # The paced mock runs free again after the loop's brake, so it applies it.
            session.end((n - 1) / sequence.fps, ended, f"benchmark replay ended: {ended}",
                        then=lambda: mock.run_until(None))
            received = mock.setpoints_since(t0_sim)
    stats = control_stats(record_path, sequence.fps, len(received), sum(1 for s in received if s.applied))
    return boxes, times, scores, stats


def _num(v: Optional[float], fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def format_control_table(rows: list[tuple[str, ControlStats]]) -> str:
    """A text table of the controller statistics, one row per sequence (speeds m/s, yaw rate deg/s, s, ms)."""
    head = (f"{'sequence':<22} {'sent':>5} {'recv':>5} {'|vx| mean/max':>13} {'|vy| mean/max':>13} "
            f"{'|vz| mean/max':>13} {'|yaw| deg/s':>12} {'sat s':>6} {'coast n/s':>10} {'lost n/s':>10} "
            f"{'lat p50/p99 ms':>15}")
    lines = ["Controller through the link (open loop; body FRD setpoints, means over the sent setpoints)", head,
             "-" * len(head)]
    for name, c in rows:
        def mm(a: AxisStats, scale: float = 1.0) -> str:
            if a.mean_abs is None:
                return "-"
            return f"{a.mean_abs * scale:.2f}/{a.max_abs * scale:.2f}"

        lines.append(
            f"{name[:22]:<22} {c.setpoints_sent:>5} {c.setpoints_received:>5} {mm(c.vx_m_s):>13} {mm(c.vy_m_s):>13} "
            f"{mm(c.vz_m_s):>13} {mm(c.yaw_rate_rad_s, 180.0 / math.pi):>12} {_num(c.saturation_time_s, '.1f'):>6} "
            f"{f'{c.coasting.count}/{c.coasting.total_s:.1f}':>10} {f'{c.lost.count}/{c.lost.total_s:.1f}':>10} "
            f"{_num(c.latency_total_ms_p50, '.1f') + '/' + _num(c.latency_total_ms_p99, '.1f'):>15}")
    return "\n".join(lines)
