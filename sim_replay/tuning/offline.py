"""Offline tuning (``sglafollow tune --records FILES``): the filter and state machine against recorded flights.

For users with flight logs and no simulator. Each trial re-runs every record open loop through the follow
logic with the trial's configuration (:func:`app.record_replay.rerun`, as ``sglafollow replay --record``
does): the recorded tracker boxes, scores, telemetry and operator events go in, new filtered boxes, follow
states and commands come out, and the report package computes the metrics of the re-run record. The camera
did not move with the new gains, so only ``filter.*`` and ``state_machine.*`` keys are tuned, and the
tracker's own output is the recorded one (a re-run cannot show how a different filter prediction would have
steered the tracker's search region).

The offline metrics (all costs, lower is better):

* ``filtered_iou_loss``: 1 - mean IoU of the filtered box with the reference box over the frames from the
  tracking start on (the report's ``tracking_filtered``). Reference: the ground-truth box when the record has
  truth (a simulated flight); else the tracker's own box, where it gave one. 1 when no frame can be scored.
* ``filtered_box_accel_rms_px_s2``: RMS of the second time derivative of the filtered box centre (px/s^2), a
  roughness penalty that keeps the filter from echoing every jitter of the tracker (against the tracker
  boxes alone, the best "filter" would be none at all).
* ``lost_episodes``, ``lost_time_s``, ``coasting_episodes``, ``coasting_time_s``: as in closed loop.
* ``false_coasting_fraction`` (needs truth): frames in state coasting or lost while at least half of the target
  is visible, over the frames from the tracking start on.
* ``false_following_fraction`` (needs truth): frames in state following while none of the target is visible.
"""
from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from app.flight_record import FlightRecord
from app.record_replay import recorded_control_config, rerun, write_rerun_record
from control.config import ControlConfig
from control.state_machine import FollowState
from sim_replay.report.series import box_centres_px
from sim_replay.report.smoothness import second_derivative
from sim_replay.report.stats import rms_or_none
from sim_replay.report.truth_metrics import in_frame_mask, tracking_accuracy
from sim_replay.tuning.flights import read_flight
from sim_replay.tuning.metrics import CLOSED_LOOP_METRICS, FlightReport, Metric, metric_table
from sim_replay.tuning.objective import Objective
from sim_replay.tuning.space import apply_values
from sim_replay.tuning.trial import Checkpoints, FlightScore, Reporter, TrialOutcome, outcome, score_flight

#: Offline metrics that need the record's ground truth.
TRUTH_METRICS = ("false_coasting_fraction", "false_following_fraction")


def _filtered_iou_loss(f: FlightReport) -> float:
    acc = f.metrics.tracking_filtered
    if acc is None and not f.series.has_truth.any():
        s = f.series
        reference = dataclasses.replace(s, has_truth=np.isfinite(s.tracker_box_xywh).all(axis=1),
                                        truth_box_xywh=s.tracker_box_xywh)
        acc, _ = tracking_accuracy(reference, s.filtered_box_xywh)
    return 1.0 if acc is None else 1.0 - acc.mean_iou


def _filtered_accel(f: FlightReport) -> float:
    accel = second_derivative(f.series.t_s, box_centres_px(f.series.filtered_box_xywh))
    value = rms_or_none(np.linalg.norm(accel, axis=1)) if accel.size else None
    return 0.0 if value is None else value


def _state_fraction(f: FlightReport, states: tuple[FollowState, ...], visible: Any) -> Optional[float]:
    """Fraction of the frames from the tracking start on in ``states`` with ``visible(visible_fraction)``;
    None without truth (or before tracking started)."""
    denominator, _, _ = in_frame_mask(f.series)
    if denominator is None:
        return None
    in_state = np.isin(f.series.states, [s.value for s in states])
    with np.errstate(invalid="ignore"):
        seen = visible(np.nan_to_num(f.series.truth_visible_fraction, nan=0.0))
    return float((denominator & in_state & seen).sum() / denominator.sum())


_SHARED = metric_table(CLOSED_LOOP_METRICS)

OFFLINE_METRICS: tuple[Metric, ...] = (
    Metric("filtered_iou_loss", "-",
           "1 - mean IoU of the filtered box with the truth box (records with truth) or with the tracker's box "
           "(records without), from the tracking start on; 1 when no frame can be scored", _filtered_iou_loss),
    Metric("filtered_box_accel_rms_px_s2", "px/s^2",
           "RMS second time derivative of the filtered box centre (roughness); 0 with fewer than 3 frames",
           _filtered_accel),
    *(_SHARED[n] for n in ("lost_episodes", "lost_time_s", "coasting_episodes", "coasting_time_s")),
    Metric("false_coasting_fraction", "-",
           "needs truth: fraction of the frames from the tracking start on in state coasting or lost while at "
           "least half of the target is visible",
           lambda f: _state_fraction(f, (FollowState.COASTING, FollowState.LOST), lambda v: v >= 0.5)),
    Metric("false_following_fraction", "-",
           "needs truth: fraction of the frames from the tracking start on in state following while none of "
           "the target is visible",
           lambda f: _state_fraction(f, (FollowState.FOLLOWING,), lambda v: v <= 0.0)),
)


def records_without_truth(records: tuple[FlightRecord, ...]) -> list[str]:
    """Paths of the records that have no ground truth (real flights)."""
    return [str(r.path) for r in records if not any("truth" in f for f in r.frames)]


def objective_uses(objective: Objective) -> set[str]:
    """Metric names the objective weighs or optimises."""
    return set(objective.weights) | (set(objective.multi.metrics) if objective.multi.enabled else set())


def without_truth_metrics(objective: Objective) -> Objective:
    """The objective with the truth-only metrics' weights removed (for records without truth)."""
    weights = {k: v for k, v in objective.weights.items() if k not in TRUTH_METRICS}
    return dataclasses.replace(objective, weights=weights)


@dataclass(frozen=True)
class OfflineSetup:
    """Everything an offline trial needs (picklable).

    Attributes:
        records: the flight records re-run by every trial.
        bases: per record, the configuration the trial's values are applied to: ``--base-config`` if given,
            else the configuration the record was flown with (its header).
        base: the configuration the best values are written on (``--base-config``, else the first record's).
        objective: scoring and pruning (one checkpoint per record).
    """

    records: tuple[FlightRecord, ...]
    bases: tuple[ControlConfig, ...]
    base: ControlConfig
    objective: Objective

    @classmethod
    def create(cls, records: tuple[FlightRecord, ...], base: Optional[ControlConfig],
               objective: Objective) -> "OfflineSetup":
        bases = tuple(base or recorded_control_config(r) for r in records)
        return cls(records, bases, base or bases[0], objective)

    @property
    def metrics(self) -> tuple[Metric, ...]:
        return OFFLINE_METRICS

    def flight_names(self) -> list[str]:
        return [str(r.path) for r in self.records]

    def split(self) -> list["OfflineSetup"]:
        return [OfflineSetup((r,), (b,), self.base, self.objective) for r, b in zip(self.records, self.bases)]

    def describe(self) -> dict[str, Any]:
        return {"kind": "offline", "records": [[str(r.path), len(r.frames)] for r in self.records],
                "objective": self.objective.to_dict()}

    def evaluate(self, values: Mapping[str, Any], report: Optional[Reporter] = None) -> TrialOutcome:
        """Re-run every record with its base + ``values``; see :func:`sim_replay.tuning.trial.run_trial`."""
        started = time.monotonic()
        checkpoints = Checkpoints(len(self.records), 1, report)
        scores: list[FlightScore] = []
        with tempfile.TemporaryDirectory(prefix="sglafollow-tune-") as tmp:
            for i, (record, base) in enumerate(zip(self.records, self.bases)):
                control = apply_values(base, values, f"{record.path}: trial configuration")
                path = write_rerun_record(record, rerun(record, control), Path(tmp) / f"rerun{i}.jsonl", control)
                score = score_flight(self.objective, self.metrics, str(record.path),
                                     read_flight(path, control.follow.desired_distance_m))
                step = checkpoints.due(i, 1, 1)
                if step is not None:
                    checkpoints.send(step, score.score)
                checkpoints.finished(score.score)
                scores.append(score)
        return outcome(self.objective, scores, started)
