"""One trial of a study: a set of control-configuration values in, the flights' scores out.

The same function, :func:`run_trial`, is the trial of every backend (local processes and Ray Tune): it
applies the values to the study's base configuration, evaluates it on every flight of the study's setup
(:class:`sim_replay.tuning.flights.ClosedLoopSetup` or :class:`sim_replay.tuning.offline.OfflineSetup`) and
returns a :class:`TrialOutcome`. While it runs it reports intermediate scores at checkpoints through a
``report(step, value)`` callback, which may raise to stop the trial (pruning).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional, Protocol, Sequence

from sim_replay.tuning.metrics import FlightReport, Metric, read_metrics
from sim_replay.tuning.objective import Objective

#: ``report(step, value)``: intermediate score (mean over the flights so far, the current one partly flown) at
#: checkpoint ``step`` (1, 2, ... over the whole trial). May raise to stop the trial.
Reporter = Callable[[int, float], None]


class TrialSetup(Protocol):
    """What a study evaluates: its objective and metrics, and the flights of one trial."""

    objective: Objective

    @property
    def metrics(self) -> tuple[Metric, ...]: ...

    def evaluate(self, values: Mapping[str, Any], report: Optional[Reporter] = None) -> "TrialOutcome": ...


@dataclass(frozen=True)
class FlightScore:
    """One flight of a trial: its name (``scenario/personality`` or a record file), metric values, score."""

    name: str
    values: dict[str, float]
    score: float

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "score": self.score, "metrics": dict(self.values)}


@dataclass(frozen=True)
class TrialOutcome:
    """A finished trial.

    Attributes:
        flights: every flight's score, in the setup's order.
        score: mean of the flights' weighted scores (lower is better).
        means: metric name -> mean over the flights (that can give the metric).
        objectives: the values the study minimises: ``(score,)``, or the two metric means of a
            multi-objective study.
        wall_s: wall time of the trial, s.
    """

    flights: tuple[FlightScore, ...]
    score: float
    means: dict[str, float]
    objectives: tuple[float, ...]
    wall_s: float

    def user_attrs(self) -> dict[str, Any]:
        """What the study stores with the trial (JSON values): score, metric means, per-flight scores."""
        return {"score": self.score, "metrics": dict(self.means), "flights": [f.to_dict() for f in self.flights],
                "wall_s": self.wall_s}


def score_flight(objective: Objective, metrics: tuple[Metric, ...], name: str, flight: FlightReport) -> FlightScore:
    """Metric values and weighted score of one flight."""
    values = read_metrics(metrics, flight)
    return FlightScore(name, values, objective.score(values))


def outcome(objective: Objective, flights: Sequence[FlightScore], started_s: float) -> TrialOutcome:
    """Combine the flights of a trial (``started_s``: its ``time.monotonic()`` start)."""
    names = list(dict.fromkeys(n for f in flights for n in f.values))
    means = {n: sum(f.values[n] for f in flights if n in f.values) / sum(1 for f in flights if n in f.values)
             for n in names}
    score = sum(f.score for f in flights) / len(flights)
    objectives = tuple(means[n] for n in objective.multi.metrics) if objective.multi.enabled else (score,)
    return TrialOutcome(tuple(flights), score, means, objectives, time.monotonic() - started_s)


class Checkpoints:
    """Where a trial reports: ``per_flight`` evenly spaced frames of each of ``flights`` flights.

    Step numbers run 1, 2, ... over the whole trial; the last checkpoint (the end of the last flight) is not
    reported, because the trial's final score follows at once."""

    def __init__(self, flights: int, per_flight: int, report: Optional[Reporter]) -> None:
        self.flights = flights
        self.per_flight = per_flight
        self.report = report
        self.done_scores: list[float] = []

    def due(self, flight: int, done: int, total: int) -> Optional[int]:
        """The trial-wide step when frame ``done`` of the ``total`` frames of flight ``flight`` (0-based) is a
        reported checkpoint, else None."""
        if self.report is None:
            return None
        for j in range(1, self.per_flight + 1):
            if done == max(1, round(total * j / self.per_flight)):
                step = flight * self.per_flight + j
                return step if step < self.flights * self.per_flight else None
        return None

    def send(self, step: int, partial_score: float) -> None:
        """Report the mean of the finished flights' scores and the current flight's score so far."""
        assert self.report is not None
        scores = self.done_scores + [partial_score]
        self.report(step, sum(scores) / len(scores))

    def finished(self, score: float) -> None:
        self.done_scores.append(score)


def run_trial(setup: TrialSetup, values: Mapping[str, Any], report: Optional[Reporter] = None) -> TrialOutcome:
    """The trial function of every backend: evaluate ``values`` (dotted control keys -> value, the space's
    fixed values included) on ``setup``. Exceptions (an invalid combination of values, a replay that fails)
    propagate; the backend records the trial as failed with the message."""
    return setup.evaluate(values, report)
