"""The Ray Tune backend of ``sglafollow tune --ray-address ADDRESS``.

Ray schedules the trials over the cluster (one CPU each); Ray's ``OptunaSearch`` proposes them from the same
Optuna study (same storage, same TPE sampler, same space) as the local backend, so a study can be started
locally and continued on a cluster or the other way round. Each Ray trial runs the same trial function
(:func:`sim_replay.tuning.trial.run_trial`) and reports its checkpoints with ``ray.tune.report``; a Ray Tune
stopper with the local backend's pruning rule (:mod:`sim_replay.tuning.pruning`) stops clearly bad trials,
and such a trial is stored as pruned.

Bookkeeping between Ray and the study (in the driver, :class:`StudySearch`): a finished trial's metrics go to
its user attributes before it is told; a stopped one is told ``PRUNED``; one whose function raised is told
``FAIL`` with the error message in ``failure_reason`` (taken from Ray's error record by
:class:`FailureReasons`).

What the cluster needs, as for ``benchmark --ray-address``: this project installed on every node (same
version; the shipped tracker weights are found in the installed package). Scenarios and records travel with
the trial (no shared files needed); the study storage is written only by the driver (this process).
"""
from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path
from typing import Any, Optional

from sim_replay.benchmarking.ray_cluster import ray_session
from sim_replay.tuning.pruning import ray_stopper
from sim_replay.tuning.space import SearchSpace
from sim_replay.tuning.study import (FAILURE_ATTR, PRUNED_AT_ATTR, PreparedStudy, StudyOptions, failure_reason,
                                     make_sampler, open_storage, worker_seed)
from sim_replay.tuning.trial import TrialSetup, run_trial

SCORE = "score"
#: Keys of the final result a Ray trial reports.
FINAL = "final"
ATTRS = "trial_attrs"


class TrialFailure(RuntimeError):
    """Raised by a Ray trial whose evaluation failed; the message is the reason recorded in the study."""


class _DefineSpace:
    """Define-by-run space for ``OptunaSearch`` (a picklable callable)."""

    def __init__(self, space: SearchSpace) -> None:
        self.space = space

    def __call__(self, trial: Any) -> None:
        self.space.suggest(trial)


def trainable(config: dict[str, Any], setup: TrialSetup, space: SearchSpace) -> None:
    """Body of one Ray trial: the study's trial function on the values Ray's ``OptunaSearch`` proposed."""
    from ray import tune

    from sim_replay.worker_process import init_worker

    init_worker()
    multi = setup.objective.multi.enabled

    def report(step: int, value: float) -> None:
        tune.report({SCORE: value})

    values = {**space.fixed_values(), **{p.key: config[p.key] for p in space.searched}}
    try:
        result = run_trial(setup, values, None if multi or not setup.objective.prunes else report)
    except Exception as exc:
        raise TrialFailure(failure_reason(exc)) from None
    final = dict(zip(setup.objective.objective_names, result.objectives))
    tune.report({**final, SCORE: result.score, FINAL: 1, ATTRS: json.dumps(result.user_attrs())})


def _search_class() -> type:
    """:class:`StudySearch`, defined when Ray is importable."""
    from optuna.trial import TrialState
    from ray.tune.search.optuna import OptunaSearch

    class StudySearch(OptunaSearch):
        """``OptunaSearch`` that stores metrics, pruning and failure reasons with the study's trials."""

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.pending_failures: dict[str, Any] = {}

        def on_trial_result(self, trial_id: str, result: dict) -> None:
            if FINAL not in result:  # a checkpoint: Optuna's intermediate value
                super().on_trial_result(trial_id, result)

        def on_trial_complete(self, trial_id: str, result: Optional[dict] = None, error: bool = False) -> None:
            if trial_id in self._completed_trials:
                return super().on_trial_complete(trial_id, result, error)  # Ray's warning about a repeat
            ot_trial = self._ot_trials[trial_id]
            self._completed_trials.add(trial_id)
            if error:  # told once the reason is known (FailureReasons.on_trial_error, right after this call)
                self.pending_failures[trial_id] = ot_trial
            elif not result or FINAL not in result:  # stopped at a checkpoint (pruned)
                if result and SCORE in result:
                    step = int(result["training_iteration"])
                    ot_trial.report(float(result[SCORE]), step)  # the result that stopped it
                    ot_trial.set_user_attr(PRUNED_AT_ATTR, step)
                self._ot_study.tell(ot_trial, state=TrialState.PRUNED)
            else:
                for key, value in json.loads(result[ATTRS]).items():
                    ot_trial.set_user_attr(key, value)
                values = [result[n] for n in self.metric] if isinstance(self.metric, list) else result[self.metric]
                self._ot_study.tell(ot_trial, values)
            return None

        def fail(self, trial_id: str, reason: str) -> None:
            """Tell a failed trial, with its reason."""
            ot_trial = self.pending_failures.pop(trial_id, None)
            if ot_trial is not None:
                ot_trial.set_user_attr(FAILURE_ATTR, reason)
                self._ot_study.tell(ot_trial, state=TrialState.FAIL)

        def fail_rest(self) -> None:
            for trial_id in list(self.pending_failures):
                self.fail(trial_id, "the Ray trial failed (no error message was recorded)")

    return StudySearch


def _reason_from_ray(trial: Any) -> str:
    """The :class:`TrialFailure` message from a Ray trial's error file (else the file's last line)."""
    path = Path(trial.error_file) if trial.error_file else None
    text = path.read_text(encoding="utf-8", errors="replace") if path is not None and path.is_file() else ""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    marker = f"{TrialFailure.__name__}: "
    for line in reversed(lines):
        if marker in line:
            return line.split(marker, 1)[1]
    return lines[-1] if lines else "the Ray trial failed (no error message was recorded)"


def _callbacks(search: Any, on_trial: Any, study: Any) -> list[Any]:
    from ray.tune import Callback

    class FailureReasons(Callback):
        """Passes a failed trial's error message to the study, and the finished trials to ``on_trial``."""

        def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            search.fail(trial.trial_id, _reason_from_ray(trial))
            self._report(trial)

        def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            self._report(trial)

        def _report(self, trial: Any) -> None:
            ot_trial = search._ot_trials.get(trial.trial_id)
            if ot_trial is not None:
                frozen = study.get_trials(deepcopy=False)[ot_trial.number]
                if frozen.state.is_finished():
                    on_trial(frozen)

    return [FailureReasons()]


def run_on_ray(address: str, setup: TrialSetup, space: SearchSpace, options: StudyOptions,
               prepared: PreparedStudy, out_dir: Path, on_trial: Any) -> None:
    """Run the remaining trials of the prepared study as Ray Tune trials on the cluster at ``address``."""
    with ray_session(address):
        from ray import tune

        objective = setup.objective
        names = objective.objective_names
        seed = worker_seed(options.sampler_seed, len(prepared.study.trials), 0)
        search = _search_class()(
            space=_DefineSpace(space), metric=names if objective.multi.enabled else SCORE,
            mode=["min"] * len(names) if objective.multi.enabled else "min", sampler=make_sampler(seed),
            study_name=options.study_name, storage=open_storage(options.storage))
        stopper = ray_stopper(prepared.study, objective.pruning, SCORE, FINAL) if objective.prunes else None
        fn = tune.with_resources(tune.with_parameters(trainable, setup=setup, space=space), {"cpu": 1})
        tuner = tune.Tuner(
            fn,
            tune_config=tune.TuneConfig(search_alg=search, num_samples=prepared.remaining,
                                        max_concurrent_trials=options.workers),
            run_config=tune.RunConfig(name=options.study_name, storage_path=str((out_dir / "ray").resolve()),
                                      verbose=0, stop=stopper, callbacks=_callbacks(search, on_trial, prepared.study),
                                      failure_config=tune.FailureConfig(max_failures=0)),
        )
        with contextlib.redirect_stdout(sys.stderr):  # Ray's own lines are progress, not the command's output
            tuner.fit()
        search.fail_rest()
