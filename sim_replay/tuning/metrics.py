"""The numbers a tuning objective can weigh, taken from a flight's report metrics (:mod:`sim_replay.report`).

Every metric is a cost (lower is better) of one flight, read from :class:`sim_replay.report.FlightMetrics`
(the same numbers ``metrics.json`` holds; nothing is recomputed here), with a stated value for a flight
where the report cannot give it (e.g. no centring error when the target was never in frame after tracking
started): the worst the metric can be, so a flight that goes wrong never scores better than one that does not.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Optional

from sim_replay.report.metrics import FlightMetrics
from sim_replay.report.series import FlightSeries


@dataclass(frozen=True)
class FlightReport:
    """What the metrics of one flight are read from: its report metrics, its per-frame series and the follow
    distance it was asked to hold (m)."""

    metrics: FlightMetrics
    series: FlightSeries
    desired_distance_m: float


@dataclass(frozen=True)
class Metric:
    """One cost of a flight.

    Attributes:
        name: the name used in objective files.
        unit: unit of the value (``-`` for a ratio or fraction, ``count``).
        doc: what the value is, and its value when the report cannot give it.
        read: the value of one flight (None when the flight cannot give it at all, e.g. a truth-only metric
            of a real flight's record; such a metric cannot be weighed for that flight).
    """

    name: str
    unit: str
    doc: str
    read: Callable[[FlightReport], Optional[float]]


def _or(value: Optional[float], fallback: float) -> float:
    return fallback if value is None or not math.isfinite(value) else float(value)


def _half_diagonal_px(f: FlightReport) -> float:
    return math.hypot(*f.metrics.image_size_px) / 2.0


def _centring(f: FlightReport, field: str, fallback: float) -> float:
    c = f.metrics.centring_error
    return fallback if c is None else _or(getattr(c, field), fallback)


def _distance_m(f: FlightReport) -> float:
    d = f.metrics.distance_error
    return f.desired_distance_m if d is None else _or(d.mean_m, f.desired_distance_m)


CLOSED_LOOP_METRICS: tuple[Metric, ...] = (
    Metric("centring_error_mean_fraction", "-",
           "mean distance of the true target centre from the image centre, as a fraction of the image diagonal "
           "(report: centring_error.mean_fraction); 0.5 (half the diagonal) when the target is never in frame",
           lambda f: _centring(f, "mean_fraction", 0.5)),
    Metric("centring_error_p95_fraction", "-",
           "95th percentile of the same distance (report: centring_error.p95_fraction); 0.5 when unavailable",
           lambda f: _centring(f, "p95_fraction", 0.5)),
    Metric("centring_error_mean_px", "px",
           "mean centring error in pixels (report: centring_error.mean_px); half the image diagonal when unavailable",
           lambda f: _centring(f, "mean_px", _half_diagonal_px(f))),
    Metric("distance_error_mean_m", "m",
           "mean |true distance - desired distance| while following (report: distance_error.mean_m); the "
           "desired distance itself when the flight never reached state following",
           lambda f: _distance_m(f)),
    Metric("distance_error_mean_fraction", "-",
           "distance_error_mean_m divided by the desired follow distance (comparable across scenarios); 1 when "
           "the flight never reached state following",
           lambda f: _distance_m(f) / f.desired_distance_m),
    Metric("target_out_of_frame_ratio", "-",
           "1 - target_in_frame_ratio: fraction of the frames after tracking started in which the target was "
           "not in the image (report: target_in_frame_ratio); 1 when unavailable",
           lambda f: 1.0 - _or(f.metrics.target_in_frame_ratio, 0.0)),
    Metric("lost_episodes", "count", "number of episodes in state lost (report: lost_episodes.count)",
           lambda f: float(f.metrics.lost_episodes.count)),
    Metric("lost_time_s", "s", "seconds in state lost (report: lost_episodes.total_s)",
           lambda f: float(f.metrics.lost_episodes.total_s)),
    Metric("coasting_episodes", "count", "number of episodes in state coasting (report: coasting_episodes.count)",
           lambda f: float(f.metrics.coasting_episodes.count)),
    Metric("coasting_time_s", "s", "seconds in state coasting (report: coasting_episodes.total_s)",
           lambda f: float(f.metrics.coasting_episodes.total_s)),
    Metric("yaw_rate_zero_crossings_per_min", "1/min",
           "sign changes of the commanded yaw rate per minute (report: smoothness); 0 for a record spanning no time",
           lambda f: _or(f.metrics.smoothness.yaw_rate_zero_crossings_per_min, 0.0)),
    Metric("velocity_jerk_rms_m_s3", "m/s^3",
           "RMS jerk of the commanded body velocity (report: smoothness.velocity_jerk_rms_m_s3); 0 with fewer "
           "than 3 frames",
           lambda f: _or(f.metrics.smoothness.velocity_jerk_rms_m_s3, 0.0)),
    Metric("yaw_rate_jerk_rms_rad_s3", "rad/s^3",
           "RMS second derivative of the commanded yaw rate (report: smoothness.yaw_rate_jerk_rms_rad_s3); 0 with "
           "fewer than 3 frames",
           lambda f: _or(f.metrics.smoothness.yaw_rate_jerk_rms_rad_s3, 0.0)),
    Metric("saturation_any_fraction", "-",
           "fraction of the following frames with a command at its limit (report: "
           "smoothness.saturation_any_fraction); 0 without following frames",
           lambda f: _or(f.metrics.smoothness.saturation_any_fraction, 0.0)),
)


def metric_table(metrics: tuple[Metric, ...]) -> Mapping[str, Metric]:
    """Name -> metric."""
    return {m.name: m for m in metrics}


def read_metrics(metrics: tuple[Metric, ...], flight: FlightReport) -> dict[str, float]:
    """Every metric the flight can give: name -> value."""
    values = {m.name: m.read(flight) for m in metrics}
    return {name: v for name, v in values.items() if v is not None}
