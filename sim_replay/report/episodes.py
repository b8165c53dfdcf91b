"""Follow-state statistics: time in each state, episodes (runs) of ``lost`` and ``coasting``, re-acquisitions.

Times are seconds of capture time: each frame's state holds from its capture time to the next frame's (the
last frame adds no time; see :func:`sim_replay.report.stats.frame_durations_s`).
"""
from __future__ import annotations

from dataclasses import dataclass

from control.state_machine import FollowState
from sim_replay.report.series import FlightSeries
from sim_replay.report.stats import frame_durations_s, runs

#: The transitions counted as re-acquisitions ``(from, to)``.
REACQUISITIONS: tuple[tuple[str, str], ...] = (
    (FollowState.COASTING.value, FollowState.FOLLOWING.value),
    (FollowState.LOST.value, FollowState.ACQUIRING.value),
    (FollowState.LOST.value, FollowState.FOLLOWING.value),
)


@dataclass(frozen=True)
class Episodes:
    """Maximal runs of consecutive frames in one state.

    Attributes:
        count: number of runs.
        lengths_s: length of each run, s (from its first frame's capture time to the next run's first frame).
        total_s: sum of the lengths, s.
        longest_s: longest run, s (None without runs).
        ongoing_at_end: the record ends inside a run (its length is then a lower bound).
    """

    count: int
    lengths_s: list[float]
    total_s: float
    longest_s: float | None
    ongoing_at_end: bool


@dataclass(frozen=True)
class Reacquisitions:
    """Transitions back towards following: ``coasting -> following``, ``lost -> acquiring``,
    ``lost -> following`` (counts), and their ``total``."""

    total: int
    coasting_to_following: int
    lost_to_acquiring: int
    lost_to_following: int


def time_in_state_s(series: FlightSeries) -> dict[str, float]:
    """Seconds spent in each :class:`FollowState` (every state listed, 0 when never entered)."""
    durations = frame_durations_s(series.t_s)
    return {s.value: float(durations[series.states == s.value].sum()) for s in FollowState}


def episodes(series: FlightSeries, state: FollowState) -> Episodes:
    """Runs of ``state`` in the per-frame follow states."""
    durations = frame_durations_s(series.t_s)
    labels = list(series.states)
    found = [(start, stop) for label, start, stop in runs(labels) if label == state.value]
    lengths = [float(durations[start:stop].sum()) for start, stop in found]
    return Episodes(count=len(found), lengths_s=lengths, total_s=float(sum(lengths)),
                    longest_s=max(lengths) if lengths else None,
                    ongoing_at_end=bool(found) and found[-1][1] == len(labels))


def state_changes(series: FlightSeries) -> list[tuple[str, str]]:
    """Every ``(from, to)`` state change in order: the frames' recorded transitions; where a frame's state
    differs from the previous frame's and the frame recorded no transition, the change between the two."""
    out: list[tuple[str, str]] = []
    for i, recorded in enumerate(series.transitions):
        if recorded:
            out.extend(recorded)
        elif i > 0 and series.states[i] != series.states[i - 1]:
            out.append((series.states[i - 1], series.states[i]))
    return out


def reacquisitions(series: FlightSeries) -> Reacquisitions:
    """Count the re-acquisition transitions (see :data:`REACQUISITIONS`)."""
    changes = state_changes(series)
    counts = [sum(1 for c in changes if c == kind) for kind in REACQUISITIONS]
    return Reacquisitions(total=sum(counts), coasting_to_following=counts[0], lost_to_acquiring=counts[1],
                          lost_to_following=counts[2])
