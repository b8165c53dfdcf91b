"""The flight's verdict: each goal a flight should meet, its measured value and a pass / fail / not-measured mark.

The goals (:data:`FLIGHT_GOALS`) are the follow-quality goals of issue 16 (target in frame, centring, distance,
lost episodes) and a loop latency goal (capture to sent setpoint); each is one :class:`Goal` with its unit,
threshold and how it is measured from :class:`sim_replay.report.metrics.FlightMetrics`. A goal whose metric the
flight did not give (a real flight has no ground truth; a record without latencies) is marked ``not measured``
with the reason, never passed. Definitions: ``docs/report.md`` ("Verdict").
"""
from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Callable, Optional

from sim_replay.report.metrics import FlightMetrics


class Mark(str, enum.Enum):
    """How a flight did against one goal."""

    PASS = "pass"
    FAIL = "fail"
    NOT_MEASURED = "not measured"


@dataclass(frozen=True)
class Measurement:
    """What a flight measured for one goal.

    Attributes:
        value: the value compared with the goal, in the goal's unit; None when not measured.
        shown: the value as the page shows it (may carry more than ``value``, e.g. p50 and p99).
        detail: what was counted (frames, episodes) or, when not measured, why.
    """

    value: Optional[float]
    shown: str
    detail: str


@dataclass(frozen=True)
class Goal:
    """One named goal.

    Attributes:
        key: short identifier (``target_in_frame``, ...).
        label: the name shown on the page.
        unit: the unit of ``threshold`` and of the measured value.
        comparison: ``">="`` (the value must be at least ``threshold``) or ``"<="`` (at most).
        threshold: the goal, in ``unit``.
        definition: what is measured, in one sentence.
        measure: reads the measurement from the flight's metrics.
    """

    key: str
    label: str
    unit: str
    comparison: str
    threshold: float
    definition: str
    measure: Callable[[FlightMetrics], Measurement]

    def __post_init__(self) -> None:
        if self.comparison not in (">=", "<="):
            raise ValueError(f"goal {self.key}: comparison must be '>=' or '<=', got {self.comparison!r}")

    @property
    def shown(self) -> str:
        """The goal as text, e.g. ``≥ 99 % of visible time``, ``0 outside occlusions``."""
        if self.comparison == "<=" and self.threshold == 0:
            return f"0 {self.unit}"
        return f"{'≥' if self.comparison == '>=' else '≤'} {self.threshold:g} {self.unit}"

    def met_by(self, value: float) -> bool:
        """Whether ``value`` (in :attr:`unit`) meets the goal."""
        return value >= self.threshold if self.comparison == ">=" else value <= self.threshold


@dataclass(frozen=True)
class GoalCheck:
    """One row of the verdict: the goal, what the flight measured and the mark."""

    goal: Goal
    measurement: Measurement
    mark: Mark


def _episodes(count: int) -> str:
    return f"{count} lost episode{'' if count == 1 else 's'}"


def _not_measured(metrics: FlightMetrics, key: str) -> Measurement:
    """Not measured, with the reason ``metrics.unavailable`` gives for ``key``."""
    return Measurement(None, "not measured", metrics.unavailable.get(key, f"the record gives no {key}"))


def _percent(fraction: float, detail: str) -> Measurement:
    return Measurement(100.0 * fraction, f"{100.0 * fraction:.2f} %", detail)


def _in_frame(m: FlightMetrics) -> Measurement:
    r = m.target_in_frame_of_visible
    if r is None:
        return _not_measured(m, "target_in_frame_of_visible")
    return _percent(r.ratio, f"{r.in_frame_frames} of {r.frames} frames; {r.occluded_frames} occluded frames left out")


def _centring(m: FlightMetrics) -> Measurement:
    c = m.centring_error
    if c is None:
        return _not_measured(m, "centring_error")
    return _percent(c.mean_fraction, f"mean {c.mean_px:.1f} px, p95 {c.p95_px:.1f} px over {c.frames} frames in frame")


def _distance(m: FlightMetrics) -> Measurement:
    d = m.distance_error
    if d is None:
        return _not_measured(m, "distance_error")
    follow = f"{d.desired_distance_m:g} m" if d.desired_distance_m is not None else "each frame's truth"
    return _percent(d.mean_fraction_of_desired,
                    f"mean {d.mean_m:.2f} m of a {follow} follow distance over {d.frames} following frames")


def _lost(m: FlightMetrics) -> Measurement:
    lost = m.lost_outside_occlusion
    if lost is not None:
        return Measurement(float(lost.outside_occlusion), str(lost.outside_occlusion),
                           f"{_episodes(lost.total)}, {lost.after_occlusion} after an occlusion")
    if m.lost_episodes.count == 0:  # none at all: none outside occlusions, with or without ground truth
        return Measurement(0.0, "0", "no lost episode")
    return Measurement(None, "not measured",
                       f"{_episodes(m.lost_episodes.count)}; whether an occlusion explains them needs ground "
                       f"truth ({m.unavailable.get('lost_outside_occlusion', 'none in the record')})")


def _latency(m: FlightMetrics) -> Measurement:
    total = m.latency.get("total")
    if total is None or total.p99_ms is None:
        return Measurement(None, "not measured", m.unavailable.get("latency", "no frame reports latency_ms.total"))
    return Measurement(total.p99_ms, f"p50 {total.p50_ms:.2f} ms · p99 {total.p99_ms:.2f} ms",
                       f"capture to sent setpoint (latency_ms.total) over {total.frames} frames")


#: The goals every flight is checked against, in the order the page shows them.
FLIGHT_GOALS: tuple[Goal, ...] = (
    Goal("target_in_frame", "Target in frame", "% of visible time", ">=", 99.0,
         "frames with the target in the image, of the frames after tracking started in which it was not occluded",
         _in_frame),
    Goal("centring", "Centring error", "% of image diagonal", "<=", 1.5,
         "mean distance of the true target centre from the image centre while the target is in frame",
         _centring),
    Goal("distance", "Distance error", "% of follow distance", "<=", 8.0,
         "mean |true distance - follow distance| while following, relative to the follow distance", _distance),
    Goal("lost_episodes", "Lost episodes", "outside occlusions", "<=", 0.0,
         "runs of state lost that no occlusion (in the run or the coasting before it) explains", _lost),
    Goal("loop_latency", "Loop latency", "ms (p99)", "<=", 10.0,
         "capture to sent setpoint, 99th percentile over the frames (p50 shown too)", _latency),
)


def _steady(m: FlightMetrics, attr: str, unit: str) -> Measurement:
    """A follow-quality value measured over the frames of steady following (``attr`` of ``follow_quality``)."""
    q = m.follow_quality
    if q is None:
        return _not_measured(m, "follow_quality")
    v = getattr(q, attr)
    if v is None:
        return Measurement(None, "not measured", "no frame of steady following (steady target, settled)")
    return Measurement(v, f"{v:.2f} {unit}", f"over {q.steady_frames} frames of steady following")


def _jerk_steady(m: FlightMetrics) -> Measurement:
    return _steady(m, "velocity_jerk_rms_steady_m_s3", "m/s^3")


def _gimbal_noise(m: FlightMetrics) -> Measurement:
    return _steady(m, "gimbal_rate_noise_rms_deg_s", "deg/s")


def _reacquired(m: FlightMetrics) -> Measurement:
    q = m.follow_quality
    if q is None:
        return _not_measured(m, "follow_quality")
    if q.occlusions == 0:
        return Measurement(None, "no occlusion", "the target was never occluded after tracking started")
    value = 100.0 if q.occlusions_reacquired == q.occlusions else 0.0
    return Measurement(value, "yes" if value else "no",
                       f"{q.occlusions_reacquired} of {q.occlusions} occlusions re-acquired")


def _engage_transient(m: FlightMetrics) -> Measurement:
    q = m.follow_quality
    if q is None:
        return _not_measured(m, "follow_quality")
    if q.engagements == 0:
        return Measurement(None, "not measured", "follow never engaged")
    return Measurement(float(q.engage_against_frames), str(q.engage_against_frames),
                       f"{q.engagements} engagement{'' if q.engagements == 1 else 's'}; largest opposing forward "
                       f"setpoint {q.engage_worst_against_m_s:.2f} m/s")


#: Follow-quality goals of issue 16 beyond :data:`FLIGHT_GOALS` (their metrics need ground truth; definitions
#: in :mod:`sim_replay.report.follow_quality`). ``reacquired`` measures 100 (all occlusions of the flight
#: re-acquired) or 0 per flight; over several seeds the mean is the share of seeds that re-acquired.
FOLLOW_QUALITY_GOALS: tuple[Goal, ...] = (
    Goal("velocity_jerk_steady", "Velocity jerk (steady)", "m/s^3 RMS", "<=", 5.0,
         "RMS jerk of the commanded velocity while following a steady target", _jerk_steady),
    Goal("gimbal_rate_noise", "Gimbal-rate noise", "deg/s RMS", "<=", 2.0,
         "RMS of the commanded gimbal rates minus their 1 s moving mean while following a steady target",
         _gimbal_noise),
    Goal("reacquired", "Re-acquired after occlusion", "% of seeds", ">=", 90.0,
         "following again within 3 s after every occlusion of the flight", _reacquired),
    Goal("engage_transient", "Engagement transient", "setpoints against the needed motion", "<=", 0.0,
         "frames in the 3 s after engagement commanding a forward speed against the needed closing speed",
         _engage_transient),
)

#: The columns of the follow-quality matrix (``sglafollow fly-matrix``), in order: the flight goals that
#: concern following, then :data:`FOLLOW_QUALITY_GOALS`.
MATRIX_GOALS: tuple[Goal, ...] = (
    *(g for g in FLIGHT_GOALS if g.key in ("target_in_frame", "centring", "distance")),
    *FOLLOW_QUALITY_GOALS,
)


def check_goal(goal: Goal, metrics: FlightMetrics) -> GoalCheck:
    """Measure ``goal`` on ``metrics`` and mark it."""
    measured = goal.measure(metrics)
    if measured.value is None:
        mark = Mark.NOT_MEASURED
    else:
        mark = Mark.PASS if goal.met_by(measured.value) else Mark.FAIL
    return GoalCheck(goal, measured, mark)


def flight_verdict(metrics: FlightMetrics, goals: tuple[Goal, ...] = FLIGHT_GOALS) -> list[GoalCheck]:
    """Every goal of ``goals`` checked on the flight's metrics, in order."""
    return [check_goal(goal, metrics) for goal in goals]
