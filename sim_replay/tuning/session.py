"""A whole ``sglafollow tune`` run: open or resume the study, run the missing trials (locally or on Ray), write
the outputs, compare base and tuned gains on the held-out flights, write ``summary.json``."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

from control.config import ControlConfig
from sim_replay.tuning.comparison import Comparison, compare, write_comparison
from sim_replay.tuning.outputs import (BEST_CONFIG, TRIALS_CSV, best_trial, pareto_front, write_best_config,
                                       write_plots, write_trials_csv)
from sim_replay.tuning.space import SearchSpace, apply_values
from sim_replay.tuning.study import FAILURE_ATTR, PRUNED_AT_ATTR, StudyOptions, prepare_study, run_local

SUMMARY = "summary.json"


@dataclass(frozen=True)
class TuneRequest:
    """What to run.

    Attributes:
        setup: the flights of a trial (closed loop or offline).
        space: the search space.
        options: storage, study name, number of trials, workers, sampler seed.
        out_dir: the output folder (created).
        ray_address: run the trials through Ray Tune on this cluster (None: local processes).
        holdout: a setup with the held-out flights for the comparison (None: no comparison).
        holdout_what: how the comparison names its flights.
        comparison_workers: processes for the comparison flights.
    """

    setup: Any
    space: SearchSpace
    options: StudyOptions
    out_dir: Path
    ray_address: Optional[str] = None
    holdout: Any = None
    holdout_what: str = ""
    comparison_workers: int = 1


@dataclass
class TuneResult:
    """What the run produced (paths in the output folder), the best trial and the comparison."""

    counted_before: int
    ran: int
    best: Any
    best_config: Optional[Path]
    trials_csv: Path
    plots: list[Path]
    comparison: Optional[Comparison]
    pareto: list[Any] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def best_values(space: SearchSpace, trial: Any) -> dict[str, Any]:
    """The values a trial set: the space's fixed values and the trial's parameters."""
    return {**space.fixed_values(), **trial.params}


def trial_line(t: Any, multi: bool) -> str:
    """One progress line for a finished trial."""
    state = t.state.name
    if state == "COMPLETE":
        extra = f"score {t.user_attrs.get('score', float('nan')):.4f}"
        if multi:
            extra += " (" + ", ".join(f"{v:.4g}" for v in t.values) + ")"
    elif state == "PRUNED":
        extra = f"pruned at checkpoint {t.user_attrs.get(PRUNED_AT_ATTR, '?')}"
    else:
        extra = t.user_attrs.get(FAILURE_ATTR, "")
    wall = t.user_attrs.get("wall_s")
    if wall is None and t.datetime_start and t.datetime_complete:
        wall = (t.datetime_complete - t.datetime_start).total_seconds()
    state = {"FAIL": "FAILED"}.get(state, state)
    return f"trial {t.number:>3} {state:<8} {extra}" + (f"  [{wall:.0f} s]" if wall is not None else "")


def run_tuning(req: TuneRequest, log: Callable[[str], None]) -> TuneResult:
    """Run the study of ``req`` (see the module doc); ``log`` gets the progress lines."""
    req.out_dir.mkdir(parents=True, exist_ok=True)
    prepared = prepare_study(req.setup, req.space, req.options)
    for note in prepared.notes:
        log(f"note: {note}")
    log(f"study {req.options.study_name!r} ({req.options.storage}): {prepared.counted} trials done, "
        f"{prepared.remaining} to run")
    multi = req.setup.objective.multi.enabled

    def on_trial(t: Any) -> None:
        log(trial_line(t, multi))

    if prepared.remaining:
        if req.ray_address is not None:
            from sim_replay.tuning.ray_backend import run_on_ray

            run_on_ray(req.ray_address, req.setup, req.space, req.options, prepared, req.out_dir, on_trial)
        else:
            run_local(req.setup, req.space, req.options, prepared, on_trial)
    study = prepared.study
    keys = [p.key for p in req.space.searched]
    csv_path = write_trials_csv(study, req.setup, keys, req.out_dir / TRIALS_CSV)
    plots, notes = write_plots(study, req.setup, req.out_dir)
    best = best_trial(study)
    best_path = None
    comparison = None
    if best is not None:
        cfg: ControlConfig = apply_values(req.setup.base, best_values(req.space, best), f"trial {best.number}")
        best_path = write_best_config(cfg, req.out_dir / BEST_CONFIG, best, req.options.study_name)
        if req.holdout is not None:
            log(f"comparing base and tuned gains on {req.holdout_what} ...")
            comparison = compare(req.holdout, best_values(req.space, best), req.holdout_what, req.comparison_workers)
            write_comparison(comparison, req.out_dir)
    else:
        notes.append("no trial completed: no best configuration and no comparison")
    result = TuneResult(prepared.counted, prepared.remaining, best, best_path, csv_path, plots, comparison,
                        pareto_front(study), notes)
    _write_summary(req, result, study)
    return result


def _write_summary(req: TuneRequest, result: TuneResult, study: Any) -> Path:
    states: dict[str, int] = {}
    for t in study.get_trials(deepcopy=False):
        states[t.state.name] = states.get(t.state.name, 0) + 1
    best = result.best
    summary = {
        "study_name": req.options.study_name, "storage": req.options.storage, "trials": len(study.trials),
        "states": states, "backend": f"ray ({req.ray_address})" if req.ray_address else "local",
        "setup": req.setup.describe(), "space": req.space.to_dict(),
        "best": None if best is None else {"number": best.number, "score": best.user_attrs.get("score"),
                                           "values": list(best.values), "params": best.params},
        "best_config": None if result.best_config is None else str(result.best_config),
        "pareto_front": [{"number": t.number, "values": dict(zip(req.setup.objective.objective_names, t.values)),
                          "score": t.user_attrs.get("score"), "params": t.params} for t in result.pareto],
        "comparison": None if result.comparison is None else result.comparison.to_dict(),
        "plots": [str(p) for p in result.plots], "notes": result.notes,
    }
    path = req.out_dir / SUMMARY
    path.write_text(json.dumps(summary, indent=2, default=str) + "\n", encoding="utf-8")
    return path
