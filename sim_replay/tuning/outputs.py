"""What a study leaves in its output folder: best configuration, trial table, plots, summary.

* ``best_config.toml``: the base configuration with the best trial's values, as an annotated control
  configuration (``sglafollow run --config`` / ``replay --config`` load it). Best: the complete trial with the
  lowest score; in a multi-objective study, of the Pareto-optimal trials the one with the lowest weighted
  score.
* ``trials.csv``: one row per trial: number, state (COMPLETE, PRUNED, FAILED, RUNNING, WAITING), score (the
  weighted score), the objective values and whether the trial is on the Pareto front (multi-objective), every
  searched parameter, every metric (mean over the flights), the
  checkpoint a pruned trial stopped at and its last intermediate score, the failure reason, wall time.
* ``history.png`` (optimisation history), ``importance.png`` (parameter importance, Optuna's default PED-ANOVA),
  ``intermediate.png`` (intermediate scores: pruned trials end early), ``pareto_front.png`` (multi-objective):
  Optuna's matplotlib plots.
"""
from __future__ import annotations

import csv
import warnings
from pathlib import Path
from typing import Any, Optional

from control.config import ControlConfig
from control.config_io import config_to_toml
from sim_replay.tuning.study import FAILURE_ATTR, PRUNED_AT_ATTR
from sim_replay.tuning.trial import TrialSetup

BEST_CONFIG = "best_config.toml"
TRIALS_CSV = "trials.csv"
#: Above this many trials the intermediate-values plot has no legend (one line per trial).
LEGEND_MAX_TRIALS = 12
STATE_NAMES = {"COMPLETE": "COMPLETE", "PRUNED": "PRUNED", "FAIL": "FAILED", "RUNNING": "RUNNING",
               "WAITING": "WAITING"}


def best_trial(study: Any) -> Optional[Any]:
    """The best complete trial (see the module doc), or None when no trial completed."""
    from optuna.trial import TrialState

    if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        return None
    if len(study.directions) == 1:
        return study.best_trial
    return min(study.best_trials, key=lambda t: (t.user_attrs.get("score", float("inf")), t.number))


def pareto_front(study: Any) -> list[Any]:
    """The Pareto-optimal complete trials of a multi-objective study, by number (empty for one objective)."""
    if len(study.directions) == 1:
        return []
    return sorted(study.best_trials, key=lambda t: t.number)


def write_best_config(cfg: ControlConfig, path: Path, trial: Any, study_name: str) -> Path:
    """Write ``cfg`` as annotated TOML with a header naming the trial it comes from."""
    head = (f"# sglafollow tune: study {study_name!r}, best trial {trial.number} "
            f"(score {trial.user_attrs.get('score', float('nan')):.4f}; lower is better).\n"
            "# Keys marked [default: ...] were changed by the tuning or the base configuration.\n"
            "# Use it with: sglafollow replay --config FILE  /  sglafollow run --config FILE ...\n\n")
    path.write_text(head + config_to_toml(cfg), encoding="utf-8")
    return path


def write_trials_csv(study: Any, setup: TrialSetup, param_keys: list[str], path: Path) -> Path:
    """One row per trial (see the module doc)."""
    metric_names = [m.name for m in setup.metrics]
    objective_names = setup.objective.objective_names if setup.objective.multi.enabled else []
    pareto = {t.number for t in pareto_front(study)}
    header = (["number", "state", "score", *objective_names, *(["pareto_optimal"] if objective_names else []),
               *(f"param.{k}" for k in param_keys),
               *(f"metric.{n}" for n in metric_names), "pruned_at_checkpoint", "last_intermediate_score",
               "failure_reason", "wall_s"])
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for t in study.get_trials(deepcopy=False):
            attrs = t.user_attrs
            metrics = attrs.get("metrics") or {}
            values = list(t.values) if t.values is not None and objective_names else [""] * len(objective_names)
            last = t.intermediate_values[max(t.intermediate_values)] if t.intermediate_values else ""
            writer.writerow([t.number, STATE_NAMES.get(t.state.name, t.state.name), _num(attrs.get("score")),
                             *(_num(v) for v in values), *([_cell(t.number in pareto)] if objective_names else []),
                             *(_cell(t.params.get(k)) for k in param_keys),
                             *(_num(metrics.get(n)) for n in metric_names), _cell(attrs.get(PRUNED_AT_ATTR)),
                             _num(last), attrs.get(FAILURE_ATTR, ""), _num(attrs.get("wall_s"))])
    return path


def _num(v: Any) -> str:
    return "" if v is None or v == "" else f"{float(v):.6g}"


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def write_plots(study: Any, setup: TrialSetup, out_dir: Path) -> tuple[list[Path], list[str]]:
    """Write the PNG plots; returns the files written and a note for each plot that could not be drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna
    from optuna.trial import TrialState
    from optuna.visualization import matplotlib as ovm

    multi = setup.objective.multi.enabled
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    score_target = {"target": lambda t: t.user_attrs["score"], "target_name": "weighted score"} if multi else {}
    plots = [("history.png", lambda: ovm.plot_optimization_history(study, **score_target), 1),
             ("importance.png", lambda: ovm.plot_param_importances(study, **score_target), 2)]
    if multi:
        plots.append(("pareto_front.png",
                      lambda: ovm.plot_pareto_front(study, target_names=setup.objective.objective_names), 1))
    elif any(t.intermediate_values for t in study.get_trials(deepcopy=False)):
        plots.append(("intermediate.png", lambda: ovm.plot_intermediate_values(study), 1))
    written, notes = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        # The importance of a custom target (multi-objective: the weighted score) is for low values, as meant.
        warnings.filterwarnings("ignore", message="PedAnovaImportanceEvaluator computes")
        for name, draw, needed in plots:
            if len(complete) < needed:
                notes.append(f"{name}: needs at least {needed} complete trials, the study has {len(complete)}")
                continue
            try:
                ax = draw()
            except (ValueError, RuntimeError, ZeroDivisionError) as exc:
                notes.append(f"{name}: not drawn ({' '.join(str(exc).split())})")
                continue
            first = ax.flat[0] if hasattr(ax, "flat") else ax
            if name == "intermediate.png" and len(study.trials) > LEGEND_MAX_TRIALS and first.get_legend():
                first.get_legend().remove()  # one entry per trial: taller than the plot
            fig = first.figure
            fig.set_size_inches(8, 5)
            path = out_dir / name
            fig.savefig(path, dpi=100, bbox_inches="tight")
            plt.close(fig)
            written.append(path)
    return written, notes
