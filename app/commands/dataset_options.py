"""Command-line options shared by ``sglafollow evaluate`` and ``sglafollow benchmark`` (not a subcommand)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sim_replay.datasets import FORMATS, Dataset, load_dataset
from sim_replay.evaluation.ope import InvalidGTPolicy
from sim_replay.evaluation.report import EvaluationReport, format_tables


def add_dataset_arguments(p: argparse.ArgumentParser) -> None:
    """``--dataset``, ``--root``, ``--seed``, ``--max-frames``, ``--sequences``, ``--skip-bad``, ``--invalid-gt``,
    ``--json``, ``--plots``."""
    p.add_argument("--dataset", required=True, metavar="FORMAT",
                   help=f"dataset format: {', '.join(FORMATS)}")
    p.add_argument("--root", metavar="DIR", help="dataset folder (layouts: docs/benchmarks.md); synthetic: a "
                                                 "folder of scenario .toml files (default: the built-in scenarios)")
    p.add_argument("--seed", type=int, metavar="N",
                   help="synthetic only: render seed (default 0; seeds >= 1000 are for training data)")
    p.add_argument("--max-frames", type=int, metavar="N",
                   help="synthetic only: at most N frames per sequence (default: the scenario's whole duration)")
    p.add_argument("--sequences", nargs="+", metavar="NAME", help="only these sequences")
    p.add_argument("--skip-bad", action="store_true",
                   help="report and skip malformed sequences instead of stopping")
    p.add_argument("--invalid-gt", choices=[m.value for m in InvalidGTPolicy],
                   help="how frames without valid ground truth count (default: the toolkit's for the format: "
                        "uav_toolkit for uav123/uav123_10fps, count_as_failure for lasot, else exclude)")
    p.add_argument("--json", action="store_true", help="print the report as JSON on stdout instead of tables")
    p.add_argument("--plots", metavar="DIR", help="write success/precision plots (PNG) and report.json here")
    p.add_argument("--per-sequence", action="store_true", help="also print the AUC of every sequence")


def load_from_args(args: argparse.Namespace) -> Dataset:
    """Load the dataset named by the arguments, printing skipped sequences to stderr."""
    from sim_replay.datasets.errors import DatasetError

    if args.dataset not in FORMATS:
        raise DatasetError(f"--dataset {args.dataset!r} is not a known format; choose one of: {', '.join(FORMATS)}")

    def skipped(name: str, reason: str) -> None:
        print(f"skipped sequence {name}: {reason}", file=sys.stderr)

    return load_dataset(args.dataset, args.root, sequences=args.sequences, skip_bad=args.skip_bad, on_skip=skipped,
                        options=dataset_options(args))


def dataset_options(args: argparse.Namespace) -> dict[str, int]:
    """The reader options given on the command line (``--seed``, ``--max-frames``); an error for a format
    that takes none of them."""
    from sim_replay.datasets import FORMAT_OPTIONS
    from sim_replay.datasets.errors import DatasetError

    given = {"seed": ("--seed", args.seed), "max_frames": ("--max-frames", args.max_frames)}
    options = {key: value for key, (_, value) in given.items() if value is not None}
    for key in options:
        if key not in FORMAT_OPTIONS.get(args.dataset, ()):
            takes = [f for f, k in FORMAT_OPTIONS.items() if key in k]
            raise DatasetError(f"{given[key][0]} applies only to --dataset {' / '.join(takes)}, not {args.dataset}")
    return options


def output_report(report: EvaluationReport, args: argparse.Namespace, extra: dict | None = None) -> None:
    """Print tables (or JSON with ``--json``); with ``--plots DIR`` write the PNGs and ``DIR/report.json``."""
    data = report.to_dict()
    if extra:
        data.update(extra)
    if args.plots:
        from sim_replay.evaluation.plots import save_plots

        folder = Path(args.plots)
        written = save_plots(report, folder)
        for attr in dict.fromkeys(a for t in report.trackers for a in t.per_attribute):
            written += save_plots(report, folder, attribute=attr)
        (folder / "report.json").write_text(json.dumps(data, indent=1, allow_nan=True) + "\n")
        print(f"plots and report.json written to {folder} ({len(written)} PNG files)", file=sys.stderr)
    if args.json:
        print(json.dumps(data, indent=1, allow_nan=True))
    else:
        print(format_tables(report, per_sequence=args.per_sequence))
