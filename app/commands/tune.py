"""``sglafollow tune``: find follow gains in simulation with Optuna (TPE sampler, pruning), locally or on Ray.

    sglafollow tune --scenarios turns,stop_and_go --trials 40 --out results/tune
    sglafollow tune --scenarios turns --personality both --space my_space.toml --objective my_objective.toml \\
                    --base-config gains.toml --holdout default,speed_changes --out results/tune2
    sglafollow tune --scenarios turns --trials 200 --ray-address auto --out results/tune-cluster
    sglafollow tune --records flight1.jsonl flight2.jsonl --trials 100 --out results/tune-offline

Each trial flies every scenario (with each personality) closed loop against the mocked autopilot, with the
scenario's fixed seed, and scores the flights' report metrics. Re-running the same command continues the
study (SQLite storage in --out). Writes best_config.toml (loads in `run --config` / `replay --config`),
trials.csv, PNG plots, comparison.md/.json (base vs tuned on held-out scenarios) and summary.json to --out.
See docs/tuning.md.
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import Any, Optional

from app.commands.control_options import load_control_config, simulation_base_config
from app.commands.number_options import check_positive
from app.commands.replay import MAX_DURATION_S
from app.commands.tracker_options import FOLLOW_TEMPLATE_UPDATE_FRAMES, add_tracker_options, tracker_spec
from common.errors import UserError

#: Held-out scenarios of the comparison when --holdout is not given: the first two not tuned on.
HOLDOUT_CANDIDATES = ("default", "speed_changes", "occlusion_trees", "straight_road", "stop_and_go", "turns",
                      "person_walk", "distractor_crossing", "occlusion_bridge", "leaves_fov")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tune", help="tune follow gains in closed-loop simulation (Optuna; Ray for clusters)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    what = p.add_mutually_exclusive_group()
    what.add_argument("--scenarios", nargs="+", metavar="NAME|FILE",
                      help="scenarios each trial flies: built-in names or .toml files (commas or spaces between)")
    what.add_argument("--records", nargs="+", metavar="FILE",
                      help="offline: tune the filter and state machine on these flight records (no simulator)")
    p.add_argument("--trials", type=int, default=30, metavar="N",
                   help="trials the study should have; those already in the storage count (default 30)")
    p.add_argument("--space", metavar="FILE", help="search space file (TOML; default: the built-in space)")
    p.add_argument("--objective", metavar="FILE", help="objective file (TOML; default: the built-in objective)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (holds the study: resumable)")
    p.add_argument("--base-config", metavar="FILE",
                   help="configuration the trials start from (default: replay's defaults; offline: each record's)")
    p.add_argument("--personality", default="ardupilot", choices=("ardupilot", "px4", "both"),
                   help="mocked autopilot(s) every scenario flies with (default ardupilot)")
    p.add_argument("--holdout", nargs="+", metavar="NAME|FILE",
                   help="held-out scenarios (offline: records) of the base-vs-tuned comparison; 'none' skips it "
                        "(default: two built-in scenarios not tuned on; offline: the tuned records)")
    p.add_argument("--duration", type=float, metavar="S", help="cap every flight at S simulated seconds")
    add_tracker_options(p, FOLLOW_TEMPLATE_UPDATE_FRAMES)
    p.add_argument("--workers", type=int, metavar="N",
                   help="parallel trial processes on this machine (default: the CPU cores, at most 8)")
    p.add_argument("--ray-address", metavar="ADDRESS",
                   help="run the trials with Ray Tune on this cluster (auto, HOST:6379, ray://HOST:10001, or "
                        "local to start Ray on this machine)")
    p.add_argument("--storage", metavar="URL", help="Optuna storage URL (default: sqlite:///DIR/study.db)")
    p.add_argument("--study-name", default="sglafollow-tune", metavar="NAME", help="study name in the storage")
    p.add_argument("--sampler-seed", type=int, default=0, metavar="N", help="seed of the TPE sampler (default 0)")
    p.add_argument("--speedup", type=float, default=20.0, help="mock's maximum time rate (default 20)")
    p.set_defaults(func=run)


def _split(items: Optional[list[str]]) -> list[str]:
    return [x for item in items or [] for x in item.split(",") if x.strip()]


def _default_workers() -> int:
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, 8))


def _check_numbers(args: argparse.Namespace) -> None:
    if args.trials < 1:
        raise UserError(f"--trials must be at least 1, got {args.trials}")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    if args.workers is not None and args.ray_address is not None:
        raise UserError("--workers and --ray-address exclude each other (Ray schedules the trials itself)")
    check_positive(args.duration, "--duration", "simulated seconds", MAX_DURATION_S)
    check_positive(args.speedup, "--speedup", "simulated seconds per real second")
    if not 0 <= args.sampler_seed < 2**32:
        raise UserError(f"--sampler-seed must be an integer 0..{2**32 - 1}, got {args.sampler_seed}")
    if args.records and (args.duration is not None or args.personality != "ardupilot"):
        raise UserError("--duration and --personality are for closed-loop tuning (--scenarios), not --records")
    if not args.scenarios and not args.records:
        raise UserError("give --scenarios NAMES|FILES (closed-loop tuning) or --records FILES (offline tuning)")


def _scenarios(names: list[str], option: str) -> tuple[Any, ...]:
    from sim_replay.synthetic.scenario import ScenarioError, load_scenario

    try:
        return tuple(load_scenario(n) for n in names)
    except ScenarioError as exc:
        raise UserError(f"{option}: {exc}") from None


def _holdout_scenarios(args: argparse.Namespace, tuned: tuple[Any, ...]) -> tuple[Any, ...]:
    names = _split(args.holdout)
    tuned_names = {s.name for s in tuned}
    if not names:
        names = [n for n in HOLDOUT_CANDIDATES if n not in tuned_names][:2]
    scenarios = _scenarios(names, "--holdout")
    both = sorted({s.name for s in scenarios} & tuned_names)
    if both:
        raise UserError(f"--holdout must not repeat tuned scenarios (a comparison on them is not held out): "
                        f"{', '.join(both)} in both --scenarios and --holdout")
    return scenarios


def _space_and_objective(args: argparse.Namespace, offline: bool, metrics: tuple[Any, ...]) -> tuple[Any, Any]:
    from sim_replay.tuning.objective import load_objective
    from sim_replay.tuning.space import load_space

    return load_space(args.space, offline=offline), load_objective(args.objective, metrics, offline=offline)


def _check_base(base: Any, space: Any, source: str) -> None:
    """The base configuration with the space's fixed values must itself be valid."""
    from sim_replay.tuning.space import apply_values

    apply_values(base, space.fixed_values(), f"{source} with the fixed values of {space.source}")


def _closed_loop(args: argparse.Namespace) -> tuple[Any, Any, Any, str, list[str]]:
    from sim_replay.tuning.flights import PERSONALITIES, ClosedLoopSetup
    from sim_replay.tuning.metrics import CLOSED_LOOP_METRICS
    from tracker.factory import build_tracker

    scenarios = _scenarios(_split(args.scenarios), "--scenarios")
    space, objective = _space_and_objective(args, False, CLOSED_LOOP_METRICS)
    base = simulation_base_config(args.base_config)
    _check_base(base, space, args.base_config or "the default configuration")
    held = None if [n.lower() for n in _split(args.holdout)] == ["none"] else _holdout_scenarios(args, scenarios)
    spec = tracker_spec(args)
    build_tracker(spec)  # a bad checkpoint or model folder fails here, before any trial
    personalities = PERSONALITIES if args.personality == "both" else (args.personality,)

    def setup_for(flown: tuple[Any, ...]) -> ClosedLoopSetup:
        return ClosedLoopSetup(flown, personalities, spec, base, objective,
                               duration_s=args.duration, speedup=args.speedup)

    notes = [spec.note] if spec.note else []
    if held is None:
        return setup_for(scenarios), space, None, "", notes
    return setup_for(scenarios), space, setup_for(held), "held-out scenarios " + ", ".join(s.name for s in held), notes


def _offline(args: argparse.Namespace) -> tuple[Any, Any, Any, str, list[str]]:
    from app.flight_record import read_record
    from sim_replay.tuning.offline import (OFFLINE_METRICS, TRUTH_METRICS, OfflineSetup, objective_uses,
                                           records_without_truth, without_truth_metrics)

    records = tuple(read_record(p) for p in _split(args.records))
    space, objective = _space_and_objective(args, True, OFFLINE_METRICS)
    notes = []
    no_truth = records_without_truth(records)
    truth_used = sorted(objective_uses(objective) & set(TRUTH_METRICS))
    if no_truth and truth_used:
        if args.objective is not None:
            raise UserError(f"{args.objective}: {', '.join(truth_used)} need ground truth, which these records "
                            f"lack: {', '.join(no_truth)} (real flights); weigh other metrics")
        objective = without_truth_metrics(objective)
        notes.append(f"records without ground truth ({', '.join(no_truth)}): the default objective leaves out "
                     f"{', '.join(truth_used)}")
    base = load_control_config(args.base_config)
    setup = OfflineSetup.create(records, base, objective)
    for b, r in zip(setup.bases, records):
        _check_base(b, space, args.base_config or f"{r.path} (recorded configuration)")
    names = _split(args.holdout)
    if [n.lower() for n in names] == ["none"]:
        return setup, space, None, "", notes
    if names:
        held = tuple(read_record(p) for p in names)
        both = sorted({str(r.path) for r in held} & {str(r.path) for r in records})
        if both:
            raise UserError(f"--holdout must not repeat tuned records: {', '.join(both)}")
        return setup, space, OfflineSetup.create(held, base, objective), "held-out records " + ", ".join(names), notes
    return setup, space, setup, "the tuned records (not held out: give --holdout FILES for held-out records)", notes


def run(args: argparse.Namespace) -> int:
    from app.output_paths import check_output_dir

    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(name)s: %(message)s")
    _check_numbers(args)
    check_output_dir(args.out, "--out", "study")
    from sim_replay.tuning.session import TuneRequest, run_tuning
    from sim_replay.tuning.study import StudyOptions, default_storage

    setup, space, holdout, what, notes = _closed_loop(args) if args.scenarios else _offline(args)
    if args.ray_address is not None:
        from sim_replay.benchmarking.ray_cluster import require_ray

        require_ray()
    out = Path(args.out)
    workers = args.workers or (None if args.ray_address else _default_workers())
    options = StudyOptions(storage=args.storage or default_storage(out), study_name=args.study_name,
                           trials=args.trials, workers=workers, sampler_seed=args.sampler_seed)
    request = TuneRequest(setup, space, options, out, args.ray_address, holdout, what,
                          comparison_workers=workers or _default_workers())

    def log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    for note in notes:
        log(note)
    flights = ", ".join(setup.flight_names())
    log(f"tune: {len(space.searched)} parameters from {space.source}; each trial: {flights}")
    try:
        result = run_tuning(request, log)
    except KeyboardInterrupt:
        log(f"tune: interrupted; re-run the same command to continue the study in {out}")
        raise
    return _print_result(result, out, setup.objective.objective_names)


def _print_result(result: Any, out: Path, objective_names: list[str]) -> int:
    """Print the outcome; the exit status: 0, or 1 when no trial of the study completed (nothing tuned)."""
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    best = result.best
    if best is None:
        print(f"sglafollow: error: tune: no trial of the study completed, so nothing was tuned; the failure reasons "
              f"are in {result.trials_csv} (and in the trial lines above)", file=sys.stderr)
        return 1
    print(f"best trial {best.number}: score {best.user_attrs.get('score', float('nan')):.4f}")
    for key, value in sorted(best.params.items()):
        print(f"  {key} = {value:.4g}" if isinstance(value, float) else f"  {key} = {value}")
    if result.pareto:
        print(f"Pareto front ({', '.join(objective_names)}; the best trial is the one with the lowest score):")
        for t in result.pareto:
            print(f"  trial {t.number}: " + ", ".join(f"{v:.4g}" for v in t.values)
                  + f"  (score {t.user_attrs.get('score', float('nan')):.4f})")
    if result.comparison is not None:
        print()
        print(result.comparison.markdown())
    print(f"best configuration: {result.best_config}")
    print(f"trials: {result.trials_csv}; plots: {', '.join(p.name for p in result.plots) or 'none'}; "
          f"summary: {out / 'summary.json'}")
    return 0
