"""``sglafollow report``: turn a flight record (JSON Lines from ``run``/``replay``) into a report folder.

Writes ``metrics.json`` (tracking accuracy against ground truth where the record has it, target in frame,
centring and distance error, lost/coasting episodes, re-acquisitions, command smoothness, latency), PNG plots
(top-down trajectories, image error and setpoints, tracker score and follow state) and ``index.html`` showing
them together with the annotated video when ``--video`` is given. Definitions and units: docs/report.md.
"""
from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="metrics, plots and an HTML page from a flight record",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--record", required=True, metavar="FILE", help="flight record (JSON Lines)")
    p.add_argument("--out", required=True, metavar="DIR", help="report folder (created if needed)")
    p.add_argument("--video", metavar="FILE", help="annotated video to show and link from index.html")
    p.set_defaults(func=run)


def _fmt(value: float | None, spec: str, unit: str = "") -> str:
    return "n/a" if value is None else f"{value:{spec}}{unit}"


def run(args: argparse.Namespace) -> int:
    # The CLI is the composition root: app imports sim_replay only here, lazily, never at module level.
    from app.output_paths import check_output_dir
    from sim_replay.report import write_report

    check_output_dir(args.out, "--out", "report")
    summary = write_report(args.record, args.out, video_path=args.video)
    m = summary.metrics
    tracking = m.tracking
    print(f"report written to {summary.out_dir}")
    print(f"  frames {m.overview.frames}, duration {m.overview.duration_s:.1f} s, "
          f"lost episodes {m.lost_episodes.count}, re-acquisitions {m.reacquisitions.total}")
    print(f"  tracking AUC {_fmt(tracking.success_auc if tracking else None, '.3f')}, "
          f"P@20 {_fmt(tracking.precision_20px if tracking else None, '.3f')}, "
          f"target in frame {_fmt(m.target_in_frame_ratio, '.1%')}")
    if m.unavailable:
        print(f"  not available: {', '.join(m.unavailable)} (see index.html)")
    print(f"  open {summary.html_path}")
    return 0
