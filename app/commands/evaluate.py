"""``sglafollow evaluate``: score result folders on a dataset with the standard one-pass evaluation (OPE).

Each ``--results DIR`` holds one ``<sequence>.txt`` (x,y,w,h pixels per line) per sequence: ours from
``sglafollow benchmark``/``track``, or other trackers' raw results. Prints AUC, precision at 20 px, normalised
precision (and per attribute where the dataset has attributes); ``--plots DIR`` writes success/precision plots.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from app.commands.dataset_options import add_dataset_arguments, load_from_args, output_report
from common.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="score tracking results on a benchmark dataset (AUC, precision, plots)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_dataset_arguments(p)
    p.add_argument("--results", action="append", required=True, metavar="DIR",
                   help="result folder (repeat to compare several trackers)")
    p.add_argument("--names", nargs="+", metavar="NAME", help="display names of the result folders, in order")
    p.add_argument("--skip-missing", action="store_true",
                   help="leave out sequences without a result in some folder (for all trackers)")
    p.set_defaults(func=run)


def result_names(results: list[str], names: list[str] | None) -> dict[str, Path]:
    """``{display name: folder}``; default names are the folder names (made unique)."""
    if names is not None and len(names) != len(results):
        raise UserError(f"--names gives {len(names)} names for {len(results)} --results folders")
    out: dict[str, Path] = {}
    for i, folder in enumerate(results):
        name = names[i] if names else (Path(folder).resolve().name or folder)
        base, k = name, 2
        while name in out:
            name, k = f"{base}-{k}", k + 1
        out[name] = Path(folder)
    return out


def run(args: argparse.Namespace) -> int:
    from app.output_paths import check_output_dir
    from sim_replay.evaluation.report import evaluate_results

    if args.plots:
        check_output_dir(args.plots, "--plots", "plots")
    results = result_names(args.results, args.names)
    dataset = load_from_args(args)
    report = evaluate_results(dataset, results, policy=args.invalid_gt, skip_missing=args.skip_missing)
    output_report(report, args, {"skipped_sequences": dict(dataset.skipped)})
    return 0
