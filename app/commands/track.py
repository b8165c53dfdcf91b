"""``sglafollow track``: run a tracker over a video / image sequence and write the UAV123/OTB result format.

Output: one ``x,y,w,h`` line per frame (pixels, top-left + size), frame 0 being the init box; optionally an
annotated video. ``--demo`` renders a short clip of the synthetic aerial camera with ground truth and tracks it.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np

from app.commands.number_options import check_frame_rate
from app.commands.tracker_options import add_tracker_options, tracker_spec
from common.errors import UserError

DEMO_DIR = Path("results/demo")


def parse_box(text: str) -> tuple[float, float, float, float]:
    """``"X,Y,W,H"`` (pixels) -> tuple; raises :class:`UserError` naming the value."""
    parts = text.replace(" ", "").split(",")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise UserError(f"--init-box must be X,Y,W,H in pixels, got {text!r}") from None
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals):
        raise UserError(f"--init-box must be four finite numbers X,Y,W,H in pixels, got {text!r}")
    if vals[2] <= 0 or vals[3] <= 0:
        raise UserError(f"--init-box width and height must be positive, got {text!r}")
    return vals  # type: ignore[return-value]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("track", help="track one target through a video or image sequence",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--input", metavar="SRC", help="video file, image directory, glob or printf pattern")
    p.add_argument("--init-box", metavar="X,Y,W,H", help="target box in the first frame (pixels, top-left + size)")
    add_tracker_options(p)
    p.add_argument("--output", metavar="FILE", help="result file (default: results/<input>_<tracker>.txt)")
    p.add_argument("--video", metavar="OUT.mp4", help="write the annotated frames to this video")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of image sequences (default 30)")
    p.add_argument("--demo", action="store_true",
                   help=f"generate a synthetic clip with ground truth in {DEMO_DIR}/ and track it")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def _render_demo_clip(path: Path):
    """The demo input: 90 frames (6 s) of the built-in ``default`` scenario filmed by the synthetic aerial
    camera's scripted follower (seed 0, a scene the project's weights were not trained on), with exact
    ground truth. The command line is the composition root, so it may use ``sim_replay`` here."""
    from app.annotate import write_video
    from app.demo_video import DemoClip
    from sim_replay.synthetic.open_loop import render_sequence
    from sim_replay.synthetic.scenario import load_scenario

    seq = render_sequence(load_scenario("default"), num_frames=90, seed=0)
    write_video(path, seq.frames, seq.fps)
    return DemoClip(video_path=path, gt_boxes=seq.gt_boxes, fps=seq.fps)


def _progress(i: int, total: Optional[int], fps: float) -> None:
    of = f"/{total}" if total else ""
    print(f"frame {i}{of}  {fps:6.1f} FPS", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    from app.output_paths import check_output_file, check_video_file
    from tracker.factory import build_tracker

    check_frame_rate(args.fps)
    spec = tracker_spec(args)
    gt = None
    if args.demo:
        if args.input:
            raise UserError("--demo generates its own input; do not combine it with --input")
        output = check_output_file(args.output or DEMO_DIR / f"track_{spec.name}.txt", "--output", "result file")
        video = str(check_video_file(args.video or DEMO_DIR / f"track_{spec.name}.mp4", "--video"))
        init_box = parse_box(args.init_box) if args.init_box else None
        clip = _render_demo_clip(DEMO_DIR / "demo_input.mp4")
        src, gt = str(clip.video_path), clip.gt_boxes
        init_box = init_box or clip.init_box
        print(f"demo clip: {src} ({len(gt)} frames, init box {init_box})", file=sys.stderr)
    else:
        if not args.input or not args.init_box:
            raise UserError("track needs --input SRC and --init-box X,Y,W,H (or --demo)")
        src, init_box = args.input, parse_box(args.init_box)
        output = check_output_file(args.output or Path("results") / f"{Path(src.rstrip('/')).stem or 'input'}_"
                                   f"{spec.name}.txt", "--output", "result file")
        video = args.video
        if video:
            check_video_file(video, "--video")
    from app.frame_sources import open_source

    source = open_source(src, fps=args.fps)
    if spec.note:
        print(spec.note, file=sys.stderr)
    tracker = build_tracker(spec)
    return _track_source(source, tracker, init_box, output, video, gt, quiet=args.quiet)


def _open_result(output: Path):
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
        return open(output, "w", encoding="ascii")
    except OSError as exc:
        raise UserError(f"--output {output}: cannot write the result file ({exc.strerror})") from None


def _track_source(source, tracker, init_box, output: Path, video: Optional[str], gt: Optional[np.ndarray],
                  quiet: bool) -> int:
    from app.annotate import AnnotatedVideoWriter
    from tracker.interface import validate_box

    writer = None
    boxes: list[tuple[float, float, float, float]] = []
    tracker_s = 0.0
    wall0 = time.perf_counter()
    last_report = wall0
    try:
        with contextlib.ExitStack() as files:
            out = None
            for frame in source:
                if frame.index == 0:
                    validate_box(init_box, frame.image.shape, "--init-box")
                    t0 = time.perf_counter()
                    tracker.initialize(frame.image, init_box)
                    tracker_s += time.perf_counter() - t0
                    # The result file is created once the first frame is accepted: a rejected box writes nothing.
                    out = files.enter_context(_open_result(output))
                    box, text = init_box, "init"
                    if video:
                        h, w = frame.image.shape[:2]
                        writer = AnnotatedVideoWriter(video, source.fps, (w, h))
                else:
                    r = tracker.track(frame.image)
                    tracker_s += r.latency_ms["total"] / 1e3
                    box = r.box_xywh
                    blk = f" block {r.selected_block}" if r.selected_block is not None else ""
                    text = f"#{frame.index} score {r.score:.2f}{blk}"
                boxes.append(box)
                assert out is not None  # frame 0 opened it
                out.write(",".join(f"{v:.4f}" for v in box) + "\n")
                if writer is not None:
                    g = tuple(gt[frame.index]) if gt is not None and frame.index < len(gt) else None
                    writer.write(frame.image, box, text, g)
                now = time.perf_counter()
                if not quiet and now - last_report > 1.0:
                    _progress(frame.index + 1, source.count, (frame.index + 1) / (now - wall0))
                    last_report = now
    finally:
        if writer is not None:
            writer.close()
    wall = time.perf_counter() - wall0
    n = len(boxes)
    track_fps = (n - 1) / tracker_s if n > 1 and tracker_s > 0 else float("nan")
    print(f"tracked {n} frames in {wall:.1f} s: {n / wall:.1f} FPS end to end, {track_fps:.1f} FPS tracker only",
          file=sys.stderr)
    print(f"results: {output}" + (f"; annotated video: {video}" if video else ""), file=sys.stderr)
    if gt is not None:
        from tracker.metrics import iou_xywh

        ious = iou_xywh(np.asarray(boxes[1:]), np.asarray(gt[1:n]))
        print(f"against the demo ground truth: mean IoU {ious.mean():.3f}, "
              f"{(ious > 0.5).mean() * 100:.0f}% of frames with IoU > 0.5", file=sys.stderr)
    return 0
