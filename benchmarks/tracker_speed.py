"""Speed of SGLATrack's ``track()`` per inference backend and mode, and the follow loop's latency budget.

One run on this machine prints:

1. the matrix-multiply ceilings measured now (fp32 and, where the CPU has it, bf16): the "floor" of a backend
   is the frame's arithmetic (FLOPs of the blocks it ran, attention products included, plus embedding and
   head) divided by the ceiling of its precision;
2. one table row per backend x mode: median and p99 milliseconds of ``Tracker.track`` (crop + network +
   decode, batch 1), FPS, speed-up over eager fp32 in the same mode, ratio to the floor, and the per-stage
   medians (preprocess / network / postprocess);
3. optionally (``--auc``) the accuracy guard: success AUC of each backend vs the eager reference on the
   synthetic benchmark (held-out scenes);
4. the whole loop at 30 FPS input: a video file paced at 30 FPS (real OpenCV decoding, newest-frame reader
   thread) -> follow loop with the fastest backend -> MAVLink setpoints over loopback UDP to the mocked
   ArduPilot (flying in GUIDED): p50 / p99 of capture->tracker (queueing), tracker, filter+controller, send,
   and total, plus frames dropped.

Frames are the built-in ``default`` scenario rendered by the synthetic camera; weights are the shipped ones
(``--checkpoint`` for others: with random weights boxes drift and crops grow).

    python benchmarks/tracker_speed.py [--frames 200] [--warmup 20] [--backends openvino,eager] [--modes direct]
                                       [--auc] [--torch-compile] [--loop-seconds 20] [--device cuda]
"""
from __future__ import annotations

import argparse
import platform
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_replay.synthetic.open_loop import render_sequence  # noqa: E402
from sim_replay.synthetic.scenario import load_scenario  # noqa: E402
from tracker.complexity import count_complexity  # noqa: E402
from tracker.inference import available_backends, cpu_has_bf16  # noqa: E402
from tracker.models import build_sglatrack  # noqa: E402
from tracker.checkpoint import load_into  # noqa: E402
from tracker.sglatrack import SGLATrackConfig, SGLATrackTracker  # noqa: E402
from tracker.spec import choose_tracker  # noqa: E402

MODES = ("direct", "fixed", "full", "adaptive")


# --------------------------------------------------------------------------------------------- arithmetic
def matmul_gflops(dtype: torch.dtype, n: int = 2048, repeats: int = 10) -> float:
    """Measured ``n x n`` matmul throughput in GFLOP/s for ``dtype`` on the CPU (best of ``repeats``)."""
    a = torch.randn(n, n).to(dtype)
    b = torch.randn(n, n).to(dtype)
    for _ in range(3):
        a @ b
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2 * n**3 / best / 1e9


@dataclass(frozen=True)
class Arithmetic:
    """MACs of one frame split into what every mode runs and what one transformer block adds."""

    fixed_macs: int        # embedding + head + everything but the transformer blocks
    block_macs: int        # one block: its linear layers plus the two attention products (QK^T, AV)

    def gflop(self, blocks: float) -> float:
        return 2 * (self.fixed_macs + blocks * self.block_macs) / 1e9


def arithmetic(variant: str = "deit") -> Arithmetic:
    full, fixed = count_complexity(variant, "full"), count_complexity(variant, "fixed")
    per_block_linear = (full.macs - fixed.macs) // (len(full.blocks_run) - len(fixed.blocks_run))
    cfg = build_sglatrack(variant).cfg
    n = cfg.num_tokens
    attention = 2 * n * n * cfg.embed_dim  # QK^T and AV over all heads
    return Arithmetic(fixed.macs - len(fixed.blocks_run) * per_block_linear, per_block_linear + attention)


# --------------------------------------------------------------------------------------------- timing
@dataclass
class Row:
    backend: str
    precision: str
    mode: str
    median_ms: float
    p99_ms: float
    stages_ms: dict[str, float]
    mean_blocks: float
    build_s: float


def time_tracker(tracker, frames, init_box, warmup: int) -> tuple[list[float], dict[str, list[float]], list[int]]:
    tracker.initialize(frames[0], init_box)
    times, stages, blocks = [], {"preprocess": [], "network": [], "postprocess": []}, []
    for i, f in enumerate(frames[1:]):
        t0 = time.perf_counter()
        r = tracker.track(f)
        dt = (time.perf_counter() - t0) * 1e3
        if i >= warmup:
            times.append(dt)
            for k in stages:
                stages[k].append(r.latency_ms[k])
            blocks.append(len(r.blocks_run))
    return times, stages, blocks


def backend_rows(net, backends: list[str], modes: list[str], frames, init_box, warmup: int, device: str,
                 torch_compile: bool) -> list[Row]:
    rows = []
    for mode in modes:
        for name in backends:
            if name != "eager" and mode == "adaptive":
                continue  # adaptive's per-block exits run on the eager reference only
            t0 = time.perf_counter()
            tracker = SGLATrackTracker(net, SGLATrackConfig(mode=mode, backend=name, device=device))
            build = time.perf_counter() - t0
            rows.append(_row(tracker, name, mode, frames, init_box, warmup, build))
        if torch_compile and cpu_has_bf16() and mode != "adaptive" and device == "cpu":
            rows.append(_compiled_row(net, mode, frames, init_box, warmup))
    return rows


def _row(tracker, name, mode, frames, init_box, warmup, build) -> Row:
    times, stages, blocks = time_tracker(tracker, frames, init_box, warmup)
    return Row(name, tracker.backend.precision, mode, statistics.median(times), float(np.percentile(times, 99)),
               {k: statistics.median(v) for k, v in stages.items()}, float(np.mean(blocks)), build)


def _compiled_row(net, mode, frames, init_box, warmup) -> Row:
    """torch.compile (inductor, weights frozen) of the bf16 split graphs: measured for comparison only."""
    import torch._inductor.config as inductor_config

    inductor_config.freezing = True
    t0 = time.perf_counter()
    tracker = SGLATrackTracker(net, SGLATrackConfig(mode=mode, backend="torch-bf16"))
    be = tracker.backend
    be._stem = torch.compile(be._stem)
    be._tails = {k: torch.compile(t) for k, t in be._tails.items()}
    tracker.initialize(frames[0], init_box)
    with torch.inference_mode():
        for f in frames[1:4]:  # compiles the stem and the tails the selection picks
            tracker.track(f)
    return _row(tracker, "torch.compile bf16", mode, frames, init_box, warmup, time.perf_counter() - t0)


# --------------------------------------------------------------------------------------------- profile
def openvino_profile(net, frames, init_box, runs: int = 100) -> dict[str, dict[str, float]]:
    """Per-node-type time (ms per frame, OpenVINO's own counters) of the stem and of the tail the selection
    picks, bf16 where the CPU has it: where the network's time goes."""
    import openvino as ov

    from tracker.inference.graphs import build_graphs, example_inputs, template_tokens
    from tracker.inference.openvino_backend import converted_model
    from tracker.preprocessing import sample_target

    tracker = SGLATrackTracker(net, SGLATrackConfig(backend="openvino"))
    tracker.initialize(frames[0], init_box)
    crop = sample_target(frames[1], init_box, net.cfg.search_factor, net.cfg.search_size_px).image
    k = tracker.backend.run(crop).selected_block
    stem, tails = build_graphs(net, "direct", 6, True, False)
    z, x = example_inputs(stem)
    with torch.no_grad():
        tokens = stem(z, x)
    core = ov.Core()
    config = {"INFERENCE_PRECISION_HINT": "bf16" if cpu_has_bf16() else "f32", "PERFORMANCE_HINT": "LATENCY",
              "INFERENCE_NUM_THREADS": torch.get_num_threads(), "PERF_COUNT": True}
    zt = template_tokens(net, sample_target(frames[0], init_box, net.cfg.template_factor,
                                            net.cfg.template_size_px).image).numpy()
    out = {}
    for name, module, inputs in (("stem", stem, (z, x)), (f"tail (block {k})", tails[k], (tokens,))):
        req = core.compile_model(converted_model(core, module, inputs), "CPU", config).create_infer_request()
        feed = [zt, crop[None]] if name == "stem" else [tokens.numpy()]
        for _ in range(10):
            req.infer(feed)
        totals: dict[str, float] = {}
        for _ in range(runs):
            req.infer(feed)
            for p in req.profiling_info:
                kind = f"{p.node_type} [{p.exec_type}]"
                totals[kind] = totals.get(kind, 0.0) + p.real_time.total_seconds() * 1e3 / runs
        out[name] = totals
    return out


# --------------------------------------------------------------------------------------------- the loop
def loop_latency(tracker, frames, init_box, fps: float, seconds: float) -> tuple[dict[str, tuple[float, float]], int, int]:
    """The follow loop at ``fps`` input against the mocked ArduPilot over loopback UDP.

    Returns ``({stage: (p50_ms, p99_ms)}, frames processed, frames dropped by the newest-frame reader)``.
    """
    import cv2

    from app.follow_loop import FollowLoop
    from app.live_sources import open_live_source
    from control.config import ControlConfig
    from control.follow import Follower
    from sim_replay.flights.closed_loop import replay_link_config, take_off
    from sim_replay.flights.loopback import loopback_vehicle
    from sim_replay.mock_autopilot import MockConfig

    scenario = load_scenario("default")
    with tempfile.TemporaryDirectory() as tmp:
        clip = Path(tmp) / "clip.avi"
        h, w = frames[0].shape[:2]
        writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
        n_needed = int(seconds * fps)
        for i in range(n_needed):
            writer.write(cv2.cvtColor(frames[i % len(frames)], cv2.COLOR_RGB2BGR))
        writer.release()
        control = ControlConfig()
        stats: dict[str, list[float]] = {}
        with loopback_vehicle(MockConfig(personality="ardupilot", speedup=1.0),
                              lambda url: replay_link_config(url, control, discovery_timeout_s=15.0)) as (mock, link):
            take_off(link, mock, scenario)
            source = open_live_source(str(clip), fps=fps)
            loop = FollowLoop(tracker, Follower(control), link=link)
            first = source.read(timeout_s=10.0)
            loop.select_target(first, init_box)
            frame = source.read(timeout_s=2.0)
            n = 0
            t_last = 0.0
            while frame is not None:
                t_last = frame.timestamp_s
                step = loop.process(frame)
                n += 1
                if n > 10:  # skip the start (engagement, first setpoints)
                    for k, v in step.latency_ms.items():
                        stats.setdefault(k, []).append(v)
                frame = source.read(timeout_s=2.0)
            loop.shutdown(t_last, "benchmark done")
            dropped = source.dropped
            source.close()
            sent = loop.setpoints_sent
    if sent == 0:
        raise RuntimeError("the loop sent no setpoint: the latency of 'send' would not be measured")
    return {k: (float(np.percentile(v, 50)), float(np.percentile(v, 99))) for k, v in stats.items()}, n, dropped


# --------------------------------------------------------------------------------------------- report
def machine_line(threads: int) -> str:
    import importlib.metadata as md

    def version(pkg: str) -> str:
        try:
            return md.version(pkg)
        except md.PackageNotFoundError:
            return "absent"

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gpu = f", GPU {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else ""
    return (f"{cpu}, {torch.get_num_threads()} threads (of {threads} cores), bf16 units: {cpu_has_bf16()}{gpu}; "
            f"torch {torch.__version__}, openvino {version('openvino')}, onnxruntime {version('onnxruntime')}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=200, help="timed frames per row (default 200)")
    ap.add_argument("--warmup", type=int, default=20, help="untimed frames first (default 20)")
    ap.add_argument("--checkpoint", help="SGLATrack checkpoint (default: the shipped weights)")
    ap.add_argument("--backends", help="comma-separated (default: every backend this machine runs)")
    ap.add_argument("--modes", default="direct,fixed,full,adaptive", help="comma-separated inference modes")
    ap.add_argument("--device", default="cpu", help="cpu (default) or cuda: the GPU rows")
    ap.add_argument("--auc", action="store_true", help="also the accuracy guard on the synthetic benchmark")
    ap.add_argument("--auc-frames", type=int, default=200, help="frames per synthetic sequence for --auc")
    ap.add_argument("--torch-compile", action="store_true", help="add a torch.compile bf16 row (slow to compile)")
    ap.add_argument("--profile", action="store_true", help="also OpenVINO's per-node-type time of the graphs")
    ap.add_argument("--loop-seconds", type=float, default=20.0, help="length of the 30 FPS loop run (0: skip)")
    args = ap.parse_args()

    checkpoint = choose_tracker("sglatrack", args.checkpoint).checkpoint  # the project's one default-weights rule
    if checkpoint is None:
        sys.exit("no checkpoint: pass --checkpoint (the shipped weights are not installed)")
    backends = args.backends.split(",") if args.backends else available_backends(args.device)
    if "eager" not in backends:
        backends.insert(0, "eager")
    modes = [m for m in args.modes.split(",") if m]
    for m in modes:
        if m not in MODES:
            sys.exit(f"unknown mode {m!r}; choose from {', '.join(MODES)}")

    import os

    print(f"machine: {machine_line(os.cpu_count() or 0)}")
    fp32 = matmul_gflops(torch.float32)
    bf16 = matmul_gflops(torch.bfloat16) if cpu_has_bf16() else None
    ceiling = {"fp32": fp32, "bf16": bf16 or fp32, "fp16": fp32}
    print(f"matmul ceiling (2048^2, {torch.get_num_threads()} threads): fp32 {fp32:.0f} GFLOP/s"
          + (f", bf16 {bf16:.0f} GFLOP/s" if bf16 else ", no bf16 units"))
    ar = arithmetic("deit")
    seq = render_sequence(load_scenario("default"), num_frames=args.frames + args.warmup + 1, seed=0)
    frames = seq.frames
    init_box = tuple(float(v) for v in seq.gt_boxes[0])
    net = build_sglatrack("deit")
    load_into(net, checkpoint, variant="deit")
    rows = backend_rows(net, backends, modes, frames, init_box, args.warmup, args.device, args.torch_compile)

    print(f"\ntrack() per frame, batch 1, {args.frames} timed frames of the default scenario after {args.warmup} "
          f"warm-up; floor = GFLOP / matmul ceiling of the precision")
    print("| backend | precision | mode | GFLOP | median ms | p99 ms | FPS | x eager fp32 | x floor "
          "| pre / net / post ms | build s |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---|---:|")
    eager = {r.mode: r.median_ms for r in rows if r.backend == "eager"}
    for r in rows:
        gflop = ar.gflop(r.mean_blocks)
        floor_ms = gflop / ceiling[r.precision] * 1e3
        s = r.stages_ms
        print(f"| {r.backend} | {r.precision} | {r.mode} | {gflop:.2f} | {r.median_ms:.2f} | {r.p99_ms:.2f} | "
              f"{1000 / r.median_ms:.0f} | {eager[r.mode] / r.median_ms:.2f} | {r.median_ms / floor_ms:.1f} | "
              f"{s['preprocess']:.2f} / {s['network']:.2f} / {s['postprocess']:.2f} | {r.build_s:.1f} |")
    best = min((r for r in rows if r.mode == "direct"), key=lambda r: r.median_ms, default=None)
    if best is not None:
        print(f"\nfastest direct-mode backend: {best.backend} at {1000 / best.median_ms:.0f} FPS "
              f"(median {best.median_ms:.2f} ms)")

    if args.profile and "openvino" in backends:
        for graph, totals in openvino_profile(net, frames, init_box).items():
            total = sum(totals.values())
            print(f"\nOpenVINO profile, {graph}: {total:.2f} ms of node time per frame")
            print("| node type [kernel] | ms | share |\n|---|---:|---:|")
            for kind, ms in sorted(totals.items(), key=lambda kv: -kv[1])[:10]:
                print(f"| {kind} | {ms:.3f} | {100 * ms / total:.0f} % |")

    if args.auc:
        from sim_replay.benchmarking.backend_accuracy import synthetic_auc

        lowp = [b for b in backends if b != "eager"]
        acc = synthetic_auc(checkpoint, lowp, max_frames=args.auc_frames)
        print(f"\naccuracy guard: synthetic benchmark (seed 0, {acc[0].sequences} sequences, {acc[0].frames} frames)"
              if acc else "")
        print("| backend | success AUC | eager fp32 AUC | difference (points) |\n|---|---:|---:|---:|")
        for a in acc:
            print(f"| {a.backend} | {a.auc:.2f} | {a.reference_auc:.2f} | {a.delta_points:+.2f} |")

    if args.loop_seconds > 0 and best is not None:
        tracker = SGLATrackTracker(net, SGLATrackConfig(backend=best.backend, device=args.device))
        lat, n, dropped = loop_latency(tracker, frames, init_box, 30.0, args.loop_seconds)
        print(f"\nfollow loop at 30 FPS input ({best.backend}; {n} frames, {dropped} dropped by the newest-frame "
              "reader; mocked ArduPilot over loopback UDP)")
        print("| stage | p50 ms | p99 ms |\n|---|---:|---:|")
        names = {"capture_to_tracker": "capture -> tracker (queue)", "tracker": "tracker",
                 "filter": "box filter", "controller": "state machine + controllers + limits",
                 "send": "send (MAVLink setpoint + gimbal)", "total": "total"}
        for key, label in names.items():
            if key in lat:
                p50, p99 = lat[key]
                print(f"| {label} | {p50:.2f} | {p99:.2f} |")


if __name__ == "__main__":
    main()
