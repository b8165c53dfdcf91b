"""The objective of a study: metric weights, the optional second objective, and pruning.

An objective file (TOML; every table optional, a table given replaces the default one)::

    [weights]                    # metric name -> weight (>= 0); a metric left out weighs 0
    centring_error_mean_fraction = 5.0
    distance_error_mean_fraction = 1.0

    [multi_objective]            # optional: a Pareto search over two metrics instead of the weighted score
    enabled = true
    metrics = ["centring_error_mean_fraction", "velocity_jerk_rms_m_s3"]

    [pruning]                    # stop clearly bad trials early (single objective only)
    enabled = true
    checkpoints_per_flight = 4   # intermediate scores per flight
    startup_trials = 5           # complete trials needed at a checkpoint before pruning there
    warmup_checkpoints = 2       # no pruning at the first checkpoints of a trial
    percentile = 75.0            # pruned when worse than this percentile of the complete trials

A flight's score is the weighted sum of its metrics (:mod:`sim_replay.tuning.metrics`); a trial's score is
the mean over its flights (every scenario x personality). Lower is better. Problems raise
:class:`ObjectiveError` naming the file, the key and the value.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional

from common.errors import UserError
from sim_replay.tuning.metrics import Metric
from common.strict_config import build_dataclass, raise_problems, read_config_file

BUILTIN_DIR = Path(__file__).parent
DEFAULT_OBJECTIVE = BUILTIN_DIR / "default_objective.toml"
DEFAULT_OFFLINE_OBJECTIVE = BUILTIN_DIR / "default_offline_objective.toml"


class ObjectiveError(UserError, ValueError):
    """An objective file is invalid; the message names the file, the key and the value (a user error:
    the command line prints it and exits 2)."""


@dataclass(frozen=True)
class MultiObjective:
    """Pareto search over ``metrics`` (each the mean over the trial's flights, minimised) when ``enabled``."""

    enabled: bool = False
    metrics: list[str] = field(default_factory=lambda: ["centring_error_mean_fraction", "velocity_jerk_rms_m_s3"])


@dataclass(frozen=True)
class Pruning:
    """Early stopping of trials that score clearly worse than the others at the same point of the flights
    (the rule: :mod:`sim_replay.tuning.pruning`).

    Attributes:
        enabled: prune at all (only with a single objective: Optuna cannot prune multi-objective trials).
        checkpoints_per_flight: intermediate scores per flight, evenly spaced in its frames (>= 1).
        startup_trials: complete trials that must have reached a checkpoint before a trial is pruned there (>= 1).
        warmup_checkpoints: checkpoints (counted over the whole trial) at which a trial is never pruned (>= 0).
        percentile: a trial is pruned when its score so far is worse than this percentile of the complete
            trials' scores at the same checkpoint (0 < percentile < 100; 50 = worse than the median).
    """

    enabled: bool = True
    checkpoints_per_flight: int = 4
    startup_trials: int = 5
    warmup_checkpoints: int = 2
    percentile: float = 75.0


@dataclass(frozen=True)
class _ObjectiveFile:
    weights: Optional[dict] = None
    multi_objective: Optional[MultiObjective] = None
    pruning: Optional[Pruning] = None


@dataclass(frozen=True)
class Objective:
    """A checked objective: weights by metric name (all > 0), the multi-objective and pruning settings."""

    weights: dict[str, float]
    multi: MultiObjective
    pruning: Pruning
    source: str

    @property
    def directions(self) -> list[str]:
        """Optuna study directions: one per objective, all ``minimize``."""
        return ["minimize"] * (len(self.multi.metrics) if self.multi.enabled else 1)

    @property
    def objective_names(self) -> list[str]:
        """The name of each objective value: ``score``, or the two metrics of a multi-objective study."""
        return list(self.multi.metrics) if self.multi.enabled else ["score"]

    @property
    def prunes(self) -> bool:
        return self.pruning.enabled and not self.multi.enabled

    def score(self, values: Mapping[str, float]) -> float:
        """Weighted sum of one flight's metric values."""
        missing = [name for name in self.weights if name not in values]
        if missing:
            raise ValueError(f"the flight cannot give the weighted metric(s) {', '.join(missing)}")
        return float(sum(w * values[name] for name, w in self.weights.items()))

    def to_dict(self) -> dict[str, Any]:
        return {"weights": dict(self.weights), "multi_objective": {"enabled": self.multi.enabled,
                                                                    "metrics": list(self.multi.metrics)},
                "pruning": vars(self.pruning).copy()}


def load_objective(path: Optional[str | Path], metrics: tuple[Metric, ...], *, offline: bool = False) -> Objective:
    """Read an objective file (``None``: the built-in default for closed-loop or offline tuning).

    ``metrics`` are the metrics this kind of study computes (closed loop or offline); a weight or objective
    naming another one is an error that lists them."""
    default_path = DEFAULT_OFFLINE_OBJECTIVE if offline else DEFAULT_OBJECTIVE
    default = read_config_file(default_path, "objective file", ObjectiveError)
    data = default if path is None else read_config_file(path, "objective file", ObjectiveError)
    source = str(default_path if path is None else path)
    merged = {**default, **data}
    return objective_from_dict(merged, source, metrics)


def objective_from_dict(data: Mapping[str, Any], source: str, metrics: tuple[Metric, ...]) -> Objective:
    """Build and check an :class:`Objective`; every problem is reported together."""
    errors: list[str] = []
    parsed = build_dataclass(_ObjectiveFile, dict(data), "", errors)
    known = [m.name for m in metrics]
    weights: dict[str, float] = {}
    if parsed is not None:
        weights = _weights(parsed.weights, known, errors)
        multi = parsed.multi_objective or MultiObjective()
        pruning = parsed.pruning or Pruning()
        if multi.enabled:
            _check_multi(multi, known, errors)
        _check_pruning(pruning, errors)
    raise_problems(errors, source, ObjectiveError)
    return Objective(weights, multi, pruning, source)


def _unknown_metric(name: str, where: str, known: list[str]) -> str:
    hint = difflib.get_close_matches(name, known, n=1)
    return (f"{where}: unknown metric {name!r}" + (f" (did you mean {hint[0]!r}?)" if hint else "")
            + f"; metrics: {', '.join(known)}")


def _weights(raw: Any, known: list[str], errors: list[str]) -> dict[str, float]:
    if not isinstance(raw, dict):
        errors.append(f"weights: expected a table of metric = weight, got {raw!r}")
        return {}
    out = {}
    for name, w in raw.items():
        if name not in known:
            errors.append(_unknown_metric(name, f"weights.{name}", known))
        elif isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
            errors.append(f"weights.{name}: {w!r} is not a weight (a number >= 0)")
        elif w > 0:
            out[name] = float(w)
    if not errors and not out:
        errors.append("weights: at least one metric needs a weight > 0")
    return out


def _check_multi(multi: MultiObjective, known: list[str], errors: list[str]) -> None:
    if not isinstance(multi.metrics, list) or len(multi.metrics) != 2:
        errors.append(f"multi_objective.metrics: expected a list of two metric names, got {multi.metrics!r}")
        return
    for i, name in enumerate(multi.metrics):
        if name not in known:
            errors.append(_unknown_metric(str(name), f"multi_objective.metrics[{i}]", known))
    if multi.metrics[0] == multi.metrics[1]:
        errors.append(f"multi_objective.metrics: the two metrics must differ, got {multi.metrics[0]!r} twice")


def _check_pruning(p: Pruning, errors: list[str]) -> None:
    for name, lowest in (("checkpoints_per_flight", 1), ("startup_trials", 1), ("warmup_checkpoints", 0)):
        value = getattr(p, name)
        if isinstance(value, int) and not isinstance(value, bool) and value < lowest:
            errors.append(f"pruning.{name}: {value} must be >= {lowest}")
    if isinstance(p.percentile, (int, float)) and not isinstance(p.percentile, bool) and not 0 < p.percentile < 100:
        errors.append(f"pruning.percentile: {p.percentile:g} must be between 0 and 100 (exclusive)")
