"""Speed of ``track()`` per frame at batch 1, measured in one run on this machine.

Prints median milliseconds and FPS per tracker / inference mode and the ratio full / direct (the paper's
layer adaptation: about 1.28x on GPU; MACs predict about 1.4x). Timing is of ``Tracker.track`` on the frames of
the built-in ``default`` scenario rendered by the synthetic camera (crop + network + decode), after warm-up
frames. Use ``--checkpoint`` (e.g. the shipped weights): with random weights the box drifts and crops grow.

    python benchmarks/tracker_speed.py [--frames 60] [--warmup 5] [--checkpoint CKPT] [--device cpu]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_replay.synthetic.open_loop import render_sequence  # noqa: E402
from sim_replay.synthetic.scenario import load_scenario  # noqa: E402
from tracker.classical import available_classical_trackers, OpenCVTracker  # noqa: E402
from tracker.checkpoint import load_into  # noqa: E402
from tracker.models import build_sglatrack  # noqa: E402
from tracker.sglatrack import SGLATrackConfig, SGLATrackTracker  # noqa: E402


def time_tracker(tracker, frames, init_box, warmup: int) -> list[float]:
    tracker.initialize(frames[0], init_box)
    times = []
    for i, f in enumerate(frames[1:]):
        t0 = time.perf_counter()
        tracker.track(f)
        dt = (time.perf_counter() - t0) * 1e3
        if i >= warmup:
            times.append(dt)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--checkpoint", help="SGLATrack checkpoint (default: random weights, seed 0)")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    seq = render_sequence(load_scenario("default"), num_frames=args.frames + args.warmup + 1, seed=0)
    frames = seq.frames
    init_box = tuple(float(v) for v in seq.gt_boxes[0])
    torch.manual_seed(0)
    net = build_sglatrack("deit")
    if args.checkpoint:
        load_into(net, args.checkpoint, variant="deit")
    rows = []
    for mode, fused in (("direct", False), ("full", False), ("fixed", False), ("adaptive", False),
                        ("direct", True), ("full", True)):
        t = SGLATrackTracker(net, SGLATrackConfig(mode=mode, fused_attn=fused, device=args.device))
        ms = statistics.median(time_tracker(t, frames, init_box, args.warmup))
        rows.append((f"sglatrack {mode}" + (" (fused attn)" if fused else ""), ms))
    for name in available_classical_trackers():
        ms = statistics.median(time_tracker(OpenCVTracker(name), frames, init_box, args.warmup))
        rows.append((name, ms))
    print(f"device {args.device}, torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"{args.frames} timed frames, batch 1")
    print(f"| {'tracker / mode':<30} | {'median ms':>9} | {'FPS':>6} |")
    print(f"|{'-' * 32}|{'-' * 11}|{'-' * 8}|")
    for name, ms in rows:
        print(f"| {name:<30} | {ms:>9.1f} | {1000 / ms:>6.1f} |")
    by = dict(rows)
    print(f"\nratio full / direct (explicit attention): {by['sglatrack full'] / by['sglatrack direct']:.2f}x; "
          f"(fused attention): {by['sglatrack full (fused attn)'] / by['sglatrack direct (fused attn)']:.2f}x")


if __name__ == "__main__":
    main()
