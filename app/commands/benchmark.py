"""``sglafollow benchmark``: run a tracker over every sequence of a dataset, write results, evaluate, report FPS.

Results go to ``--out DIR`` in the toolkit format (``<seq>.txt``, ``<seq>_time.txt``, ``<seq>_score.txt``).
Finished sequences in ``DIR`` are not run again (resume after an interruption by re-running the command).
``--workers N`` runs N sequences in parallel processes, one torch thread each; ``--ray-address ADDRESS`` runs
them as Ray tasks on a cluster (optional package: ``pip install sglafollow[cluster]``).
``--through-link`` also runs the follow loop on every sequence and sends its setpoints over MAVLink to a mocked
autopilot (open loop), reporting what the follow controller would have done.
``--dataset synthetic`` renders the synthetic scenarios (no download; ``--seed``, ``--max-frames``).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from app.commands.dataset_options import add_dataset_arguments, dataset_options, load_from_args, output_report
from app.commands.tracker_options import add_tracker_options, tracker_spec
from common.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("benchmark", help="run a tracker over a benchmark dataset, evaluate it and report FPS",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_dataset_arguments(p)
    add_tracker_options(p)
    p.add_argument("--out", required=True, metavar="DIR", help="result folder (resumable)")
    p.add_argument("--workers", type=int, default=1, metavar="N", help="parallel processes (default 1)")
    p.add_argument("--ray-address", metavar="ADDRESS",
                   help="run sequences as Ray tasks on this cluster (auto, HOST:6379, ray://HOST:10001, or local)")
    p.add_argument("--through-link", action="store_true",
                   help="also run the follow loop and send its setpoints over MAVLink to a mocked autopilot")
    p.add_argument("--config", metavar="FILE",
                   help="control configuration for --through-link (TOML/YAML, see `sglafollow config`)")
    p.set_defaults(func=run)


def _link_config(args: argparse.Namespace):
    from control.config import ControlConfig
    from control.config_io import load_config
    from sim_replay.flights.link_replay import LinkReplayConfig

    if not args.through_link:
        if args.config:
            raise UserError("--config is the control configuration of --through-link; give --through-link too")
        return None
    control = load_config(args.config) if args.config else ControlConfig()
    return LinkReplayConfig(control=control)


def run(args: argparse.Namespace) -> int:
    from sim_replay.benchmarking.benchmark import BenchmarkConfig, SequenceRun, check_dataset_identity, run_benchmark
    from sim_replay.evaluation.report import evaluate_results
    from sim_replay.flights.link_replay import format_control_table
    from sim_replay.benchmarking.ray_cluster import require_ray
    from tracker.factory import build_tracker

    from app.output_paths import check_output_dir

    check_output_dir(args.out, "--out", "results")
    if args.plots:
        check_output_dir(args.plots, "--plots", "plots")
    if args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    if args.ray_address is not None:
        if args.workers != 1:
            raise UserError("--workers and --ray-address exclude each other (Ray schedules the sequences itself)")
        require_ray()
    spec = tracker_spec(args)
    if spec.note:
        print(spec.note, file=sys.stderr)
    build_tracker(spec)  # fail before any data is read or rendered: a missing or wrong model is a user error
    link = _link_config(args)
    dataset = load_from_args(args)
    config = BenchmarkConfig(tracker=spec, workers=args.workers, skip_bad=args.skip_bad, through_link=link,
                             ray_address=args.ray_address)
    out = Path(args.out)
    check_dataset_identity(out, {"format": args.dataset, "options": dataset_options(args)})
    total = len(dataset)
    count = [0]

    def progress(r: SequenceRun) -> None:
        count[0] += 1
        what = {"done": f"{r.num_frames} frames, {r.fps:.1f} FPS", "resumed": "already complete, not rerun",
                "failed": f"FAILED, skipped: {r.error}"}[r.status]
        print(f"[{count[0]}/{total}] {r.name}: {what}", file=sys.stderr, flush=True)

    summary = run_benchmark(dataset, out, config, on_sequence=progress)
    finished = [r.name for r in summary.finished]
    if not finished:
        raise UserError("no sequence could be run (all failed); see the messages above")
    dataset.sequences = [s for s in dataset.sequences if s.name in set(finished)]
    report = evaluate_results(dataset, {spec.name: out}, policy=args.invalid_gt)
    fps = summary.fps
    print(f"{spec.name}: {len(finished)} sequences, {sum(r.tracked_frames for r in summary.finished)} frames "
          f"tracked, {fps:.1f} FPS (tracker time only, frames 1..N-1)", file=sys.stderr)
    extra = {"fps": fps if math.isfinite(fps) else None,
             "runs": [{"sequence": r.name, "status": r.status, "num_frames": r.num_frames,
                       "fps": r.fps if math.isfinite(r.fps) else None, "error": r.error} for r in summary.runs],
             "skipped_sequences": dict(dataset.skipped) | {r.name: r.error for r in summary.failed}}
    controlled = [(r.name, r.control) for r in summary.finished if r.control is not None]
    if link is not None:
        extra["through_link"] = {name: c.to_dict() for name, c in controlled}
    output_report(report, args, extra)
    if link is not None and not args.json:
        print()
        print(format_control_table(controlled))
    return 0
