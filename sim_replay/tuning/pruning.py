"""Pruning: stop a trial whose score so far is clearly worse than the finished trials' at the same checkpoint.

A trial reports, at each checkpoint, its score so far (the mean over the flights flown and the current flight
on its frames up to now). That value is not a learning curve that only improves: errors pile up during a
flight, so every trial's value tends to rise from checkpoint to checkpoint. Optuna's median pruner and Ray's
median stopping rule compare a trial's *best* value so far, which for such curves is its first one, so they
would almost never stop anything. The rule here compares the *current* value with the values the complete
trials had at the same checkpoint:

    prune at checkpoint s  if  s > warmup_checkpoints,
                               at least startup_trials complete trials reported checkpoint s, and
                               value > the percentile-th percentile of their values at s.

One rule, two adapters: :class:`ScoreSoFarPruner` (an Optuna pruner, local backend) and
:func:`ray_stopper` (a Ray Tune stopper, Ray backend); both read the complete trials from the study.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from sim_replay.tuning.objective import Pruning


def clearly_worse(value: float, step: int, complete: Sequence[Any], pruning: Pruning) -> bool:
    """The rule of the module doc; ``complete``: the study's complete trials (Optuna frozen trials)."""
    if not pruning.enabled or step <= pruning.warmup_checkpoints:
        return False
    others = [t.intermediate_values[step] for t in complete if step in t.intermediate_values]
    if len(others) < max(1, pruning.startup_trials):
        return False
    return bool(value > np.percentile(others, pruning.percentile))


def _complete(study: Any) -> list[Any]:
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def score_so_far_pruner(pruning: Pruning) -> Any:
    """The rule as an Optuna pruner (``trial.should_prune()`` after each ``trial.report``)."""
    import optuna

    class ScoreSoFarPruner(optuna.pruners.BasePruner):
        def prune(self, study: Any, trial: Any) -> bool:
            step = trial.last_step
            return step is not None and clearly_worse(trial.intermediate_values[step], step, _complete(study), pruning)

    return ScoreSoFarPruner()


def ray_stopper(study: Any, pruning: Pruning, score_key: str, final_key: str) -> Any:
    """The rule as a Ray Tune stopper, on the checkpoint results a Ray trial reports (``score_key`` at
    ``training_iteration``); the final result (``final_key`` set) is never stopped."""
    from ray.tune import Stopper

    class ScoreSoFarStopper(Stopper):
        def __call__(self, trial_id: str, result: dict) -> bool:
            if final_key in result or score_key not in result:
                return False
            return clearly_worse(float(result[score_key]), int(result["training_iteration"]), _complete(study),
                                 pruning)

        def stop_all(self) -> bool:
            return False

    return ScoreSoFarStopper()
