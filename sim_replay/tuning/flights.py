"""Closed-loop trials: each configuration flies every scenario with every autopilot personality.

A flight is :func:`sim_replay.flights.closed_loop.fly` as ``sglafollow replay`` flies it: the mocked autopilot on its
own free loopback UDP port (so parallel trials do not meet), the synthetic camera with the scenario's fixed
seed, the app's follow loop, the flight record; its metrics come from the report package
(:func:`sim_replay.report.compute_metrics`). The scenario sets the mission geometry (follow distance, height,
field of view) on top of the trial's configuration (:func:`sim_replay.flights.closed_loop.control_for_scenario`).
"""
from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

from app.flight_record import read_record
from control.config import ControlConfig
from sim_replay.flights.closed_loop import FlightOptions, control_for_scenario, fly
from sim_replay.report.metrics import compute_metrics
from sim_replay.report.series import flight_series
from sim_replay.synthetic.scenario import Scenario
from sim_replay.tuning.metrics import CLOSED_LOOP_METRICS, FlightReport, Metric
from sim_replay.tuning.objective import Objective
from sim_replay.tuning.space import apply_values
from sim_replay.tuning.trial import Checkpoints, FlightScore, Reporter, TrialOutcome, outcome, score_flight
from sim_replay.worker_process import cached_tracker
from tracker.interface import Tracker
from tracker.spec import TrackerSpec

PERSONALITIES = ("ardupilot", "px4")

def read_flight(record_path: Path, desired_distance_m: float) -> FlightReport:
    """Report metrics and series of a (possibly still growing) flight record."""
    record = read_record(record_path)
    series = flight_series(record)
    return FlightReport(compute_metrics(record, series), series, desired_distance_m)


@dataclass(frozen=True)
class ClosedLoopSetup:
    """Everything a closed-loop trial needs (picklable: it travels to worker processes and Ray tasks).

    Attributes:
        scenarios: the scenarios flown, each with its own fixed seed.
        personalities: mocked autopilots (``ardupilot``, ``px4``); every scenario flies with each.
        tracker: the tracker flown (:class:`tracker.spec.TrackerSpec`, built once per process).
        base: the configuration the trial's values are applied to.
        objective: scoring and pruning.
        duration_s: flight length cap in simulated seconds (None: each scenario's whole duration).
        speedup: the mock's maximum simulated-time rate (the loop paces it anyway).
    """

    scenarios: tuple[Scenario, ...]
    personalities: tuple[str, ...]
    tracker: TrackerSpec
    base: ControlConfig
    objective: Objective
    duration_s: Optional[float] = None
    speedup: float = 20.0

    @property
    def metrics(self) -> tuple[Metric, ...]:
        return CLOSED_LOOP_METRICS

    def flights(self) -> list[tuple[Scenario, str]]:
        """``(scenario, personality)`` of every flight of a trial, in order."""
        return [(s, p) for s in self.scenarios for p in self.personalities]

    def flight_names(self) -> list[str]:
        return [f"{s.name}/{p}" for s, p in self.flights()]

    def split(self) -> list["ClosedLoopSetup"]:
        """One setup per flight (to fly them in parallel)."""
        return [dataclasses.replace(self, scenarios=(s,), personalities=(p,)) for s, p in self.flights()]

    def describe(self) -> dict[str, Any]:
        """The settings that make two studies comparable (stored with the study, checked on resume)."""
        return {"kind": "closed_loop", "scenarios": [[s.name, s.seed] for s in self.scenarios],
                "personalities": list(self.personalities), **self.tracker.describe(),
                "duration_s": self.duration_s, "objective": self.objective.to_dict()}

    def evaluate(self, values: Mapping[str, Any], report: Optional[Reporter] = None) -> TrialOutcome:
        """Fly every flight with ``base`` + ``values``; see :func:`sim_replay.tuning.trial.run_trial`."""
        started = time.monotonic()
        control = apply_values(self.base, values, "trial configuration")
        tracker = cached_tracker(self.tracker)
        flights = self.flights()
        checkpoints = Checkpoints(len(flights), self.objective.pruning.checkpoints_per_flight, report)
        scores: list[FlightScore] = []
        with tempfile.TemporaryDirectory(prefix="sglafollow-tune-") as tmp:
            for i, (scenario, personality) in enumerate(flights):
                score = self._fly(i, scenario, personality, control, tracker, checkpoints, Path(tmp))
                checkpoints.finished(score.score)
                scores.append(score)
        return outcome(self.objective, scores, started)

    def _fly(self, index: int, scenario: Scenario, personality: str, control: ControlConfig, tracker: Tracker,
             checkpoints: Checkpoints, tmp: Path) -> FlightScore:
        flight_control = control_for_scenario(control, scenario)
        desired = flight_control.follow.desired_distance_m
        record = tmp / f"flight{index}.jsonl"
        name = f"{scenario.name}/{personality}"

        def on_frame(done: int, total: int) -> None:
            step = checkpoints.due(index, done, total)
            if step is not None:
                partial = score_flight(self.objective, self.metrics, name, read_flight(record, desired))
                checkpoints.send(step, partial.score)

        fly(scenario, tracker, self.tracker.name, flight_control,
            FlightOptions(personality=personality, speedup=self.speedup, duration_s=self.duration_s,
                          record_path=record, on_frame=on_frame))
        return score_flight(self.objective, self.metrics, name, read_flight(record, desired))
