"""Real-footage validation table: SGLATrack (new weights in every mode and each fixed block, previous weights),
MIL and NanoTrack side by side on the project's real validation split, in one run.

The split is built by ``tools/real_corpus/build.py`` (``<root>/<sequence>/img`` + ``groundtruth_rect.txt``,
the OTB layout; sources in ``tools/real_corpus/manifest.toml``; none of them is used for training). Each row
is one-pass evaluation (initialised on frame 0 with the ground truth, no re-initialisation), frames without a
ground-truth box left out: success AUC and precision at 20 px (in %), FPS of ``track()`` alone, and for the
selection module the share of frames on which each candidate block was chosen.

    python benchmarks/real_validation.py --root ~/data/real_corpus/val --checkpoint NEW.pth.tar \\
        [--previous OLD.pth.tar] [--nano-models DIR] [--rows direct,full,fixed,previous,mil,nano] [--json FILE]

FPS is measured in this run on this machine; on a shared host compare rows of one run only.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_replay.datasets import load_dataset  # noqa: E402
from sim_replay.evaluation.ope import average_scores, evaluate_sequence  # noqa: E402
from tracker.factory import build_tracker  # noqa: E402
from tracker.sglatrack_config import SGLATrackConfig  # noqa: E402
from tracker.spec import TrackerSpec  # noqa: E402
from tracker.weights import project_weights  # noqa: E402

ROW_KINDS = ("direct", "full", "fixed", "adaptive", "previous", "mil", "nano")


@dataclass
class Row:
    """One tracker configuration's result over the whole split."""

    label: str
    auc: float
    precision_20: float
    fps: float
    frames: int
    blocks: dict[int, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"label": self.label, "auc": self.auc, "precision_20": self.precision_20, "fps": self.fps,
                "frames": self.frames, "blocks": {str(k): v for k, v in self.blocks.items()}}


def run_row(label: str, spec: TrackerSpec, sequences: list[Any]) -> Row:
    """Track every sequence with a fresh tracker from ``spec``; average the per-sequence curves (every sequence
    weighs the same, as the toolkits and ``sglafollow evaluate`` do)."""
    scores = []
    seconds, frames = 0.0, 0
    blocks: Counter[int] = Counter()
    for seq in sequences:
        tracker = build_tracker(spec)
        tracker.initialize(seq.frame(0), tuple(seq.ground_truth[0]))
        pred = [tuple(seq.ground_truth[0])]
        for i in range(1, seq.num_frames):
            frame = seq.frame(i)
            t0 = time.perf_counter()
            r = tracker.track(frame)
            seconds += time.perf_counter() - t0
            frames += 1
            pred.append(r.box_xywh)
            if r.selected_block is not None:
                blocks[r.selected_block] += 1
        s = evaluate_sequence(np.asarray(pred, float), seq.ground_truth, seq.valid)
        scores.append(s)
        print(f"  {label:<28} {seq.name:<28} AUC {100 * s.auc:5.1f}", file=sys.stderr, flush=True)
    total = sum(blocks.values())
    avg = average_scores(scores)
    return Row(label, 100 * avg.auc, 100 * avg.precision_20px,
               frames / seconds if seconds else float("nan"), frames,
               {k: blocks[k] / total for k in sorted(blocks)} if total else {})


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--root", required=True, help="the real validation split (OTB layout)")
    p.add_argument("--checkpoint", help="the new SGLATrack weights (rows direct, full, fixed, adaptive)")
    p.add_argument("--previous", help="previous SGLATrack weights (row previous; default: the shipped ones)")
    p.add_argument("--nano-models", help="NanoTrack model folder (row nano)")
    p.add_argument("--rows", default="direct,full,fixed,previous,mil,nano",
                   help=f"comma-separated rows out of {', '.join(ROW_KINDS)}")
    p.add_argument("--backend", default="auto", help="SGLATrack inference backend (default auto)")
    p.add_argument("--threads", type=int, default=2, help="SGLATrack threads (default 2)")
    p.add_argument("--sequences", nargs="*", help="only these sequences")
    p.add_argument("--json", help="also write the table as JSON here")
    args = p.parse_args(argv)
    rows = [r.strip() for r in args.rows.split(",") if r.strip()]
    unknown = [r for r in rows if r not in ROW_KINDS]
    if unknown:
        p.error(f"unknown row(s) {', '.join(unknown)}; choose from {', '.join(ROW_KINDS)}")
    if any(r in ("direct", "full", "fixed", "adaptive") for r in rows) and not args.checkpoint:
        p.error("rows direct/full/fixed/adaptive need --checkpoint")
    if "nano" in rows and not args.nano_models:
        p.error("row nano needs --nano-models")
    ds = load_dataset("otb", Path(args.root).expanduser(), sequences=args.sequences)
    sequences = list(ds.sequences)
    print(f"{len(sequences)} sequences, {sum(s.num_frames for s in sequences)} frames from {args.root}",
          file=sys.stderr)

    def sgla(ckpt: str, **kw: Any) -> TrackerSpec:
        mode_backend = args.backend if kw.get("mode", "direct") in ("direct", "full") else "auto"
        return TrackerSpec("sglatrack", checkpoint=ckpt,
                           sglatrack=SGLATrackConfig(backend=mode_backend, threads=args.threads, **kw))

    table: list[Row] = []
    for kind in rows:
        if kind in ("direct", "full", "adaptive"):
            table.append(run_row(f"SGLATrack new, {kind}", sgla(args.checkpoint, mode=kind), sequences))
        elif kind == "fixed":
            for k in range(6, 12):
                table.append(run_row(f"SGLATrack new, fixed block {k}", sgla(args.checkpoint, mode="fixed",
                                                                             fixed_block=k), sequences))
        elif kind == "previous":
            prev = args.previous or str(project_weights())
            table.append(run_row("SGLATrack previous, direct", sgla(prev, mode="direct"), sequences))
        elif kind == "mil":
            table.append(run_row("MIL", TrackerSpec("mil"), sequences))
        else:
            table.append(run_row("NanoTrack v2 (nano)", TrackerSpec("nano", nano_models=args.nano_models), sequences))
    print()
    print(f"Real validation split: {len(sequences)} sequences, {table[0].frames if table else 0} tracked frames")
    print()
    print("| tracker | AUC | P@20 | FPS | blocks chosen |")
    print("|---|---:|---:|---:|---|")
    for r in table:
        blocks = ", ".join(f"{k}: {100 * v:.0f} %" for k, v in r.blocks.items() if v >= 0.005) or "-"
        print(f"| {r.label} | {r.auc:.1f} | {r.precision_20:.1f} | {r.fps:.0f} | {blocks} |")
    if args.json:
        Path(args.json).write_text(json.dumps([r.as_dict() for r in table], indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
