"""The Optuna study of ``sglafollow tune`` and its local backend (parallel processes on this machine).

* Storage: an Optuna RDB storage, by default the SQLite file ``study.db`` in the output folder; no service to
  start. The study records the settings it was started with (setup, space, objective); re-running the same
  command loads it and runs only the trials still missing from ``trials`` (finished, pruned and failed
  trials count; a trial that was running when a previous run stopped is marked failed, ``interrupted``, and
  does not count). Running it with other settings is refused (they would not be comparable).
* Sampler: TPE (multivariate, constant liar for parallel workers; seeded, each worker and each resumption
  with its own seed).
  Pruner: :mod:`sim_replay.tuning.pruning` on the intermediate scores a trial reports at its checkpoints.
* A new study first evaluates the base configuration (when the space can draw its values), so the best
  trial is never worse than the starting point on the tuned flights.
* Local backend: ``workers`` processes ("spawn", one torch and one OpenCV thread each), each running its share
  of the trials against the shared storage (``workers == 1``: in this process; queued trials always run in
  this process first).
"""
from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing as mp
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

from common.errors import UserError
from sim_replay.tuning.space import SearchSpace, values_of
from sim_replay.tuning.trial import TrialSetup, run_trial
from sim_replay.worker_process import init_quiet_worker

SETUP_ATTR = "sglafollow_setup"
DEFAULT_STUDY_NAME = "sglafollow-tune"
#: User attribute of a trial that a previous run left running (it is marked failed and not counted).
INTERRUPTED_ATTR = "interrupted"
FAILURE_ATTR = "failure_reason"
PRUNED_AT_ATTR = "pruned_at_checkpoint"


class TuningError(UserError):
    """A study cannot be opened or run as asked (storage, settings that differ from the stored study, ...)."""


@dataclass(frozen=True)
class StudyOptions:
    """Where the study lives and how much of it to run.

    Attributes:
        storage: Optuna storage URL (``sqlite:///PATH``, ``postgresql://...``).
        study_name: the study's name in the storage.
        trials: total trials the study should have (those already run count).
        workers: parallel trial processes (local backend) or concurrent Ray trials (None: as Ray's resources
            allow).
        sampler_seed: seed of the TPE samplers (see :func:`worker_seed`).
    """

    storage: str
    study_name: str = DEFAULT_STUDY_NAME
    trials: int = 30
    workers: Optional[int] = 1
    sampler_seed: int = 0


def default_storage(out_dir: Path) -> str:
    """The SQLite storage URL of ``<out_dir>/study.db``."""
    return f"sqlite:///{(Path(out_dir) / 'study.db').resolve()}"


def quiet_optuna() -> None:
    """Optuna's per-trial INFO lines and experimental-feature warnings off (the command prints its own)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


def open_storage(url: str) -> Any:
    """An Optuna RDB storage for ``url`` (SQLite waits up to 60 s for a lock held by another worker)."""
    import optuna
    import sqlalchemy.exc

    kwargs = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}
    try:
        return optuna.storages.RDBStorage(url, engine_kwargs=kwargs)
    except (sqlalchemy.exc.SQLAlchemyError, ValueError, ImportError, ModuleNotFoundError) as exc:
        raise TuningError(f"--storage {url}: cannot open the study storage: {' '.join(str(exc).split())}") from None


def worker_seed(sampler_seed: int, trials_before: int, worker: int) -> int:
    """The sampler seed of one worker: different for every worker and for every resumption of the study (the
    same seed again would draw the same random start-up points again), yet reproducible."""
    import numpy as np

    return int(np.random.SeedSequence([sampler_seed, trials_before, worker]).generate_state(1)[0])


def make_sampler(seed: int) -> Any:
    import optuna

    quiet_optuna()
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)


def make_pruner(setup: TrialSetup) -> Any:
    """The pruner of the objective's pruning settings (:mod:`sim_replay.tuning.pruning`; none for
    multi-objective studies)."""
    import optuna

    from sim_replay.tuning.pruning import score_so_far_pruner

    if not setup.objective.prunes:
        return optuna.pruners.NopPruner()
    return score_so_far_pruner(setup.objective.pruning)


def study_settings(setup: Any, space: SearchSpace) -> dict[str, Any]:
    """What the study stores about itself and compares on resume."""
    return {"setup": setup.describe(), "space": space.to_dict()}


@dataclass(frozen=True)
class PreparedStudy:
    """An opened study: how many trials count already, how many to run now, notes for the user."""

    study: Any
    counted: int
    remaining: int
    notes: tuple[str, ...]


def counted_trials(study: Any) -> int:
    """Finished trials that count towards ``--trials`` (complete, pruned, failed; not interrupted ones)."""
    from optuna.trial import TrialState

    done = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
    return sum(1 for t in study.get_trials(deepcopy=False, states=done) if not t.user_attrs.get(INTERRUPTED_ATTR))


def prepare_study(setup: Any, space: SearchSpace, options: StudyOptions) -> PreparedStudy:
    """Create or load the study, check its stored settings, mark interrupted trials, queue the base config."""
    import optuna
    from optuna.trial import TrialState

    quiet_optuna()
    storage = open_storage(options.storage)
    directions = setup.objective.directions
    try:
        study = optuna.create_study(storage=storage, study_name=options.study_name, directions=directions,
                                    load_if_exists=True, sampler=make_sampler(options.sampler_seed),
                                    pruner=make_pruner(setup))
    except ValueError as exc:
        raise TuningError(f"study {options.study_name!r} in {options.storage}: {exc}") from None
    settings = study_settings(setup, space)
    stored = study.user_attrs.get(SETUP_ATTR)
    notes: list[str] = []
    if stored is None and not study.trials:
        study.set_user_attr(SETUP_ATTR, settings)
    elif stored != settings:
        raise TuningError(_settings_differ(options, stored, settings))
    if [d.name.lower() for d in study.directions] != directions:
        raise TuningError(f"study {options.study_name!r} in {options.storage} has directions "
                          f"{[d.name.lower() for d in study.directions]}, this run needs {directions}")
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        storage.set_trial_user_attr(t._trial_id, INTERRUPTED_ATTR, True)
        storage.set_trial_user_attr(t._trial_id, FAILURE_ATTR, "interrupted: the tune command stopped while this "
                                                               "trial ran (it does not count towards --trials)")
        study.tell(t.number, state=TrialState.FAIL)
        notes.append(f"trial {t.number} was interrupted by the previous run: marked failed, not counted")
    if not study.trials:
        notes.extend(_enqueue_base(study, setup, space))
    counted = counted_trials(study)
    return PreparedStudy(study, counted, max(0, options.trials - counted), tuple(notes))


def _settings_differ(options: StudyOptions, stored: Any, settings: dict[str, Any]) -> str:
    stored = stored if isinstance(stored, dict) else {}
    parts = []
    for group in ("setup", "space"):
        old, new = stored.get(group) or {}, settings[group]
        for key in sorted(set(old) | set(new)):
            if old.get(key) != new.get(key):
                parts.append(f"{group}.{key}: stored {old.get(key)!r}, now {new.get(key)!r}")
    return (f"the study {options.study_name!r} in {options.storage} was started with other settings, so its "
            f"trials would not be comparable: {'; '.join(parts) or 'no stored settings'}. Use another --out "
            "(or --study-name), or re-run with the same settings to continue it")


def _enqueue_base(study: Any, setup: Any, space: SearchSpace) -> list[str]:
    keys = [p.key for p in space.searched]
    base_values = values_of(setup.base, keys)
    outside = space.outside(base_values)
    if outside:
        return [f"the base configuration is not a point of the space ({'; '.join(outside)}), so it is not run as a "
                "trial; the comparison still starts from it"]
    study.enqueue_trial(base_values)
    return ["trial 0 runs the base configuration (the starting point)"]


def tell_outcome(study: Any, trial: Any, setup: TrialSetup, space: SearchSpace) -> Any:
    """Run one asked trial with :func:`run_trial` and tell the study; returns the frozen trial.

    The reporter reports each checkpoint to Optuna and raises ``TrialPruned`` when the pruner says so; an
    exception of the trial is recorded as a failed trial with the message in ``failure_reason``.
    """
    import optuna
    from optuna.trial import TrialState

    values = {**space.fixed_values(), **space.suggest(trial)}

    def report(step: int, value: float) -> None:
        trial.report(value, step)
        if trial.should_prune():
            trial.set_user_attr(PRUNED_AT_ATTR, step)
            raise optuna.TrialPruned(f"pruned at checkpoint {step}")

    try:
        result = run_trial(setup, values, report if setup.objective.prunes else None)
    except optuna.TrialPruned:
        return study.tell(trial, state=TrialState.PRUNED)
    except Exception as exc:  # a failed replay must not stop the study: record it and go on
        trial.set_user_attr(FAILURE_ATTR, failure_reason(exc))
        return study.tell(trial, state=TrialState.FAIL)
    for key, value in result.user_attrs().items():
        trial.set_user_attr(key, value)
    return study.tell(trial, list(result.objectives) if setup.objective.multi.enabled else result.score)


def failure_reason(exc: BaseException) -> str:
    """``Type: message`` on one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_worker(setup: TrialSetup, space: SearchSpace, options: StudyOptions, trials: int, seed: int,
               on_trial: Optional[Callable[[Any], None]] = None) -> None:
    """Run ``trials`` trials of the stored study (in this process)."""
    import optuna

    quiet_optuna()
    logging.getLogger().setLevel(logging.ERROR)
    study = optuna.load_study(study_name=options.study_name, storage=open_storage(options.storage),
                              sampler=make_sampler(seed), pruner=make_pruner(setup))
    for _ in range(trials):
        frozen = tell_outcome(study, study.ask(), setup, space)
        if on_trial is not None:
            on_trial(frozen)


def run_local(setup: TrialSetup, space: SearchSpace, options: StudyOptions, prepared: PreparedStudy,
              on_trial: Callable[[Any], None]) -> None:
    """Run the remaining trials on this machine with ``options.workers`` processes; ``on_trial(frozen)`` is
    called for every finished trial (polled from the storage when the trials run in other processes).

    Queued trials (the base configuration of a new study) run first, in this process: with SQLite two
    processes asking at the same moment could both take the same queued trial."""
    from optuna.trial import TrialState

    study = prepared.study
    remaining = prepared.remaining
    workers = max(1, min(options.workers or 1, remaining))
    waiting = len(study.get_trials(deepcopy=False, states=(TrialState.WAITING,)))
    first = remaining if workers == 1 else min(waiting, remaining)
    if first:
        run_worker(setup, space, options, first, worker_seed(options.sampler_seed, len(study.trials), 0), on_trial)
    remaining -= first
    if not remaining:
        return
    workers = min(workers, remaining)
    share = [remaining // workers + (1 if i < remaining % workers else 0) for i in range(workers)]
    before = len(study.trials)
    seen = {t.number for t in study.get_trials(deepcopy=False) if t.state.is_finished()}
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                initializer=init_quiet_worker) as pool:
        futures = [pool.submit(run_worker, setup, space, options, n, worker_seed(options.sampler_seed, before, i))
                   for i, n in enumerate(share)]
        try:
            pending = set(futures)
            while pending:
                _, pending = cf.wait(pending, timeout=2.0)
                _poll(study, seen, on_trial)
            for f in futures:
                f.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    _poll(study, seen, on_trial)


def _poll(study: Any, seen: set[int], on_trial: Callable[[Any], None]) -> None:
    for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number):
        if t.state.is_finished() and t.number not in seen:
            seen.add(t.number)
            on_trial(t)
