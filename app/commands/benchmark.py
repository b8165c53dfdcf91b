"""``sglafollow benchmark``: run a tracker over every sequence of a dataset, write results, evaluate, report FPS.

Results go to ``--out DIR`` in the toolkit format (``<seq>.txt``, ``<seq>_time.txt``, ``<seq>_score.txt``).
Finished sequences in ``DIR`` are not run again (resume after an interruption by re-running the command).
``--workers N`` runs N sequences in parallel processes, one torch thread each.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from app.commands.dataset_options import add_dataset_arguments, load_from_args, output_report
from app.errors import UserError
from tracker.factory import TRACKER_NAMES
from tracker.models import INFERENCE_MODES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("benchmark", help="run a tracker over a benchmark dataset, evaluate it and report FPS",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_dataset_arguments(p)
    p.add_argument("--tracker", default="sglatrack", choices=TRACKER_NAMES, help="tracker (default: sglatrack)")
    p.add_argument("--checkpoint", metavar="CKPT", help="SGLATrack checkpoint (official {'net': ...} format)")
    p.add_argument("--variant", default="deit", choices=("deit", "vit", "eva"), help="SGLATrack variant")
    p.add_argument("--mode", default="direct", choices=INFERENCE_MODES, help="SGLATrack inference mode")
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    p.add_argument("--out", required=True, metavar="DIR", help="result folder (resumable)")
    p.add_argument("--workers", type=int, default=1, metavar="N", help="parallel processes (default 1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim_replay.benchmark import BenchmarkConfig, SequenceRun, run_benchmark
    from sim_replay.evaluation.report import evaluate_results
    from tracker.sglatrack import SGLATrackConfig

    if args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    dataset = load_from_args(args)
    config = BenchmarkConfig(tracker=args.tracker, checkpoint=args.checkpoint,
                             tracker_config=SGLATrackConfig(variant=args.variant, mode=args.mode,
                                                            device=args.device),
                             workers=args.workers, skip_bad=args.skip_bad)
    out = Path(args.out)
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
    report = evaluate_results(dataset, {args.tracker: out}, policy=args.invalid_gt)
    fps = summary.fps
    print(f"{args.tracker}: {len(finished)} sequences, {sum(r.tracked_frames for r in summary.finished)} frames "
          f"tracked, {fps:.1f} FPS (tracker time only, frames 1..N-1)", file=sys.stderr)
    extra = {"fps": fps if math.isfinite(fps) else None,
             "runs": [{"sequence": r.name, "status": r.status, "num_frames": r.num_frames,
                       "fps": r.fps if math.isfinite(r.fps) else None, "error": r.error} for r in summary.runs],
             "skipped_sequences": dict(dataset.skipped) | {r.name: r.error for r in summary.failed}}
    output_report(report, args, extra)
    return 0
