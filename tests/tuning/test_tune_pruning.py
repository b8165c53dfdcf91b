"""The pruning rule: the current score so far against the complete trials' scores at the same checkpoint."""
from __future__ import annotations

import optuna
from optuna.distributions import FloatDistribution
from optuna.trial import TrialState, create_trial

from sim_replay.tuning.objective import Pruning
from sim_replay.tuning.pruning import clearly_worse, score_so_far_pruner


def _complete(curves: list[list[float]]) -> list[optuna.trial.FrozenTrial]:
    return [create_trial(state=TrialState.COMPLETE, value=c[-1], params={"x": 0.5},
                         distributions={"x": FloatDistribution(0, 1)},
                         intermediate_values={i + 1: v for i, v in enumerate(c)}) for c in curves]


# Scores so far rise during the flights, as they do in closed loop.
DONE = _complete([[0.3, 0.5, 0.7, 0.8], [0.35, 0.55, 0.75, 0.85], [0.3, 0.6, 0.8, 0.9], [0.4, 0.6, 0.9, 1.0]])
RULE = Pruning(startup_trials=3, warmup_checkpoints=1, percentile=75.0)


def test_a_trial_in_the_worst_quarter_at_a_checkpoint_is_pruned():
    # 75th percentile at checkpoint 3 of 0.7, 0.75, 0.8, 0.9 is 0.825.
    assert clearly_worse(0.83, 3, DONE, RULE)
    assert not clearly_worse(0.82, 3, DONE, RULE)


def test_the_current_value_counts_not_the_best_so_far():
    # A trial that started well (0.2 at checkpoint 1) and went bad is still pruned at checkpoint 3.
    study = optuna.create_study(pruner=score_so_far_pruner(RULE))
    for t in DONE:
        study.add_trial(t)
    trial = study.ask()
    trial.report(0.2, 1)
    assert not trial.should_prune()  # warm-up checkpoint
    trial.report(0.5, 2)
    assert not trial.should_prune()
    trial.report(1.2, 3)
    assert trial.should_prune()


def test_no_pruning_in_the_warm_up_without_enough_complete_trials_or_when_disabled():
    assert not clearly_worse(9.0, 1, DONE, RULE)  # warm-up
    assert not clearly_worse(9.0, 3, DONE[:2], RULE)  # 2 complete trials < startup_trials
    assert not clearly_worse(9.0, 7, DONE, RULE)  # no complete trial reached checkpoint 7
    assert not clearly_worse(9.0, 3, DONE, Pruning(enabled=False))
    # The median at checkpoint 3 is 0.775.
    assert clearly_worse(0.78, 3, DONE, Pruning(startup_trials=3, warmup_checkpoints=1, percentile=50.0))
