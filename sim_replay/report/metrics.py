"""All report metrics of one flight record, as a dataclass and as ``metrics.json``.

A metric the record cannot give (a real flight has no ground truth; a record without footer has no dropped
frame count) is ``None`` (JSON ``null``) and listed in ``unavailable`` with the reason; the JSON never holds
NaN. The exact definitions are in ``docs/report.md`` and in the docstrings of :mod:`.truth_metrics`,
:mod:`.episodes` and :mod:`.smoothness`.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from common.errors import UserError
from app.flight_record import FlightRecord, json_safe
from control.state_machine import FollowState
from sim_replay.report.episodes import Episodes, Reacquisitions, episodes, reacquisitions, time_in_state_s
from sim_replay.report.follow_quality import FollowQuality, follow_quality
from sim_replay.report.series import FlightSeries, flight_series
from sim_replay.report.smoothness import Smoothness, smoothness
from sim_replay.report.stats import finite, percentile_or_none
from sim_replay.report.truth_metrics import (CentringError, DistanceError, InFrameOfVisible, LostOutsideOcclusion,
                                             TrackingAccuracy, centring_error, distance_error, lost_outside_occlusion,
                                             target_in_frame_of_visible, target_in_frame_ratio, tracking_accuracy)

METRICS_FILE = "metrics.json"


@dataclass(frozen=True)
class StageLatency:
    """Latency of one stage of ``latency_ms`` (milliseconds) over the frames that report it."""

    frames: int
    p50_ms: Optional[float]
    p99_ms: Optional[float]


@dataclass(frozen=True)
class Overview:
    """Record-level numbers.

    Attributes:
        frames: frame lines in the record.
        dropped_frames: frames the loop dropped (from the footer; None without footer).
        duration_s: last minus first capture time, s.
        ended: why the loop stopped (footer), or None without footer.
        time_in_state_s: seconds in each follow state (all states listed).
    """

    frames: int
    dropped_frames: Optional[int]
    duration_s: float
    ended: Optional[str]
    time_in_state_s: dict[str, float]


@dataclass(frozen=True)
class FlightMetrics:
    """Everything ``metrics.json`` holds. ``None`` fields are listed with the reason in ``unavailable``."""

    record: str
    tracker: Optional[str]
    scenario: Optional[str]
    image_size_px: list[int]
    overview: Overview
    tracking: Optional[TrackingAccuracy]
    tracking_filtered: Optional[TrackingAccuracy]
    target_in_frame_ratio: Optional[float]
    target_in_frame_of_visible: Optional[InFrameOfVisible]
    centring_error: Optional[CentringError]
    distance_error: Optional[DistanceError]
    lost_episodes: Episodes
    lost_outside_occlusion: Optional[LostOutsideOcclusion]
    coasting_episodes: Episodes
    reacquisitions: Reacquisitions
    smoothness: Smoothness
    latency: dict[str, StageLatency]
    unavailable: dict[str, str]
    follow_quality: Optional[FollowQuality] = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready nested dict (NaN/inf become None)."""
        return json_safe(dataclasses.asdict(self))


def stage_latency(series: FlightSeries) -> dict[str, StageLatency]:
    """p50/p99 (numpy linear percentiles) of every ``latency_ms`` key found in the record."""
    return {name: StageLatency(frames=int(finite(v).size), p50_ms=percentile_or_none(v, 50),
                               p99_ms=percentile_or_none(v, 99)) for name, v in series.latency_ms.items()}


def _overview(record: FlightRecord, series: FlightSeries, unavailable: dict[str, str]) -> Overview:
    footer = record.footer
    dropped = footer.get("dropped_frames") if footer else None
    if footer is None:
        unavailable["overview.dropped_frames"] = "the record has no footer (the flight was interrupted?)"
    elif not isinstance(dropped, int) or isinstance(dropped, bool):
        unavailable["overview.dropped_frames"] = f"the footer's dropped_frames is {dropped!r}, not a count"
        dropped = None
    return Overview(frames=series.num_frames, dropped_frames=dropped,
                    duration_s=float(series.t_s[-1] - series.t_s[0]),
                    ended=str(footer.get("ended")) if footer else None, time_in_state_s=time_in_state_s(series))


def compute_metrics(record: FlightRecord, series: Optional[FlightSeries] = None) -> FlightMetrics:
    """All metrics of ``record`` (``series``: its :func:`flight_series`, when already extracted); raises
    :class:`UserError` for a malformed or empty record."""
    series = flight_series(record) if series is None else series
    header = record.header
    control_config = header.get("control_config")
    if not isinstance(control_config, dict):
        raise UserError(f"flight record {record.path}: header control_config must be an object, "
                        f"got {control_config!r}")
    unavailable: dict[str, str] = {}

    def keep(name: str, result: tuple[Any, Optional[str]]) -> Any:
        value, reason = result
        if reason is not None:
            unavailable[name] = reason
        return value

    smooth = smoothness(series, control_config)
    for name, reason in smooth.saturation_unavailable.items():
        unavailable[f"smoothness.saturation_fraction.{name}"] = reason
    if smooth.follow_frames == 0:
        unavailable["smoothness.saturation_fraction"] = "no frame in command mode follow"
    if smooth.yaw_rate_zero_crossings_per_min is None:
        unavailable["smoothness.yaw_rate_zero_crossings_per_min"] = "the record spans no time"
    if smooth.velocity_jerk_rms_m_s3 is None:
        unavailable["smoothness.jerk"] = "fewer than 3 frames with distinct timestamps"
    if not series.latency_ms:
        unavailable["latency"] = "no frame has latency_ms entries"
    scenario = header.get("scenario")
    return FlightMetrics(
        record=str(record.path),
        tracker=None if header.get("tracker") is None else str(header.get("tracker")),
        scenario=None if scenario is None else (scenario if isinstance(scenario, str) else json.dumps(scenario)),
        image_size_px=list(series.image_size_px),
        overview=_overview(record, series, unavailable),
        tracking=keep("tracking", tracking_accuracy(series, series.tracker_box_xywh)),
        tracking_filtered=keep("tracking_filtered", tracking_accuracy(series, series.filtered_box_xywh)),
        target_in_frame_ratio=keep("target_in_frame_ratio", target_in_frame_ratio(series)),
        target_in_frame_of_visible=keep("target_in_frame_of_visible", target_in_frame_of_visible(series)),
        centring_error=keep("centring_error", centring_error(series)),
        distance_error=keep("distance_error", distance_error(series, header)),
        lost_episodes=episodes(series, FollowState.LOST),
        lost_outside_occlusion=keep("lost_outside_occlusion", lost_outside_occlusion(series)),
        coasting_episodes=episodes(series, FollowState.COASTING),
        reacquisitions=reacquisitions(series),
        smoothness=smooth,
        latency=stage_latency(series),
        unavailable=unavailable,
        follow_quality=keep("follow_quality", follow_quality(series)),
    )


def write_metrics_json(metrics: FlightMetrics, out_dir: Path) -> Path:
    """Write ``metrics.json`` (indented, NaN-free) into ``out_dir``; returns its path."""
    path = Path(out_dir) / METRICS_FILE
    text = json.dumps(metrics.to_dict(), indent=2, allow_nan=False)
    try:
        path.write_text(text + "\n", encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror}") from None
    return path
