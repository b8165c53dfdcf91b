"""Run a tracker over every sequence of a dataset, write toolkit-format results, report FPS.

* One-pass: the tracker is initialised on frame 0 with the ground-truth box, then ``track`` runs on every later
  frame with no re-initialisation. Per frame the box (pixels), the tracker's time (seconds: ``initialize`` for
  frame 0, ``track`` after; frame reading not included) and its score (1 for frame 0) are written
  (:mod:`sim_replay.evaluation.results_io`).
* Resumable: a sequence whose result is complete in the output folder (box and time files with one line per
  frame) is not run again; anything else (absent or partly written) is run from the start.
* Parallel over sequences with ``workers > 1``: a ``concurrent.futures`` process pool ("spawn" start method),
  each worker with one torch thread and one OpenCV thread. Before each sequence the random generators of
  OpenCV, numpy and torch are seeded with ``seed``, so for a deterministic tracker a sequence's result does
  not depend on which worker ran it or in which order (workers=1 and workers=N give the same files). OpenCV's
  MIL is not deterministic even run to run (its sampler is not seeded by ``cv2.setRNGSeed``), so its results
  vary slightly between any two runs.
* FPS: frames tracked (frames 1..N-1) divided by the tracker's time on them, per sequence and over all
  sequences (from the time files, so resumed sequences count too).
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from sim_replay.datasets.errors import DatasetError
from sim_replay.datasets.sequence import Dataset, Sequence
from sim_replay.evaluation.results_io import is_complete, read_values, write_sequence_results
from tracker.errors import TrackerInputError
from tracker.interface import Tracker
from tracker.sglatrack import SGLATrackConfig


@dataclass
class BenchmarkConfig:
    """Options of :func:`run_benchmark`.

    Attributes:
        tracker: tracker name for :func:`tracker.factory.create_tracker` (``sglatrack``, ``mil``, ...).
        checkpoint: SGLATrack checkpoint file (required for ``sglatrack``).
        tracker_config: SGLATrack options (variant, mode, device); ``None`` for the defaults.
        workers: processes running sequences in parallel (1 = in this process).
        skip_bad: report and skip sequences whose frames cannot be read (instead of stopping).
        seed: random seed set before each sequence (OpenCV, numpy, torch).
        tracker_factory: optional zero-argument callable building the tracker instead of ``tracker`` by name
            (for trackers outside :mod:`tracker.factory`); must be picklable (a module-level function) when
            ``workers > 1``.
    """

    tracker: str = "sglatrack"
    checkpoint: Optional[str] = None
    tracker_config: Optional[SGLATrackConfig] = None
    workers: int = 1
    skip_bad: bool = False
    seed: int = 0
    tracker_factory: Optional[Callable[[], Tracker]] = None


@dataclass
class SequenceRun:
    """Outcome of one sequence: ``status`` is ``done`` (run now), ``resumed`` (already complete) or ``failed``."""

    name: str
    status: str
    num_frames: int
    tracker_time_s: float = 0.0
    tracked_frames: int = 0
    error: Optional[str] = None

    @property
    def fps(self) -> float:
        """Frames 1..N-1 per second of tracker time (NaN when nothing was timed)."""
        return self.tracked_frames / self.tracker_time_s if self.tracker_time_s > 0 else float("nan")


@dataclass
class BenchmarkSummary:
    """All sequence outcomes; ``fps`` over every finished sequence."""

    runs: list[SequenceRun] = field(default_factory=list)

    @property
    def finished(self) -> list[SequenceRun]:
        return [r for r in self.runs if r.status != "failed"]

    @property
    def failed(self) -> list[SequenceRun]:
        return [r for r in self.runs if r.status == "failed"]

    @property
    def fps(self) -> float:
        t = sum(r.tracker_time_s for r in self.finished)
        return sum(r.tracked_frames for r in self.finished) / t if t > 0 else float("nan")


_TRACKER_CACHE: dict[tuple, Tracker] = {}


def _tracker_for(config: BenchmarkConfig) -> Tracker:
    """One tracker per process and configuration (``initialize`` resets its state for each sequence)."""
    from tracker.factory import create_tracker

    key = (config.tracker, config.checkpoint, repr(config.tracker_config), config.tracker_factory)
    if key not in _TRACKER_CACHE:
        if config.tracker_factory is not None:
            _TRACKER_CACHE[key] = config.tracker_factory()
        else:
            _TRACKER_CACHE[key] = create_tracker(config.tracker, checkpoint=config.checkpoint,
                                                 config=config.tracker_config)
    return _TRACKER_CACHE[key]


def _seed_everything(seed: int) -> None:
    import cv2
    import torch

    cv2.setRNGSeed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def track_sequence(sequence: Sequence, tracker: Tracker) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One-pass run: ``(boxes (N, 4) pixels, times (N,) seconds, scores (N,))``; frame 0 is the GT init box."""
    n = sequence.num_frames
    boxes = np.zeros((n, 4), dtype=np.float64)
    times = np.zeros(n, dtype=np.float64)
    scores = np.ones(n, dtype=np.float64)
    init = sequence.init_box
    frame = sequence.frame(0)
    t0 = time.perf_counter()
    tracker.initialize(frame, init)
    times[0] = time.perf_counter() - t0
    boxes[0] = init
    for i in range(1, n):
        frame = sequence.frame(i)
        t0 = time.perf_counter()
        result = tracker.track(frame)
        times[i] = time.perf_counter() - t0
        boxes[i] = result.box_xywh
        scores[i] = result.score
    return boxes, times, scores


def run_sequence(sequence: Sequence, out_dir: Path, config: BenchmarkConfig) -> SequenceRun:
    """Run (or resume) one sequence and write its result files in ``out_dir``.

    Raises :class:`DatasetError` for unreadable frames / an unusable init box unless ``config.skip_bad``.
    """
    if is_complete(out_dir, sequence.name, sequence.num_frames):
        times = read_values(out_dir / f"{sequence.name}_time.txt")
        return SequenceRun(sequence.name, "resumed", sequence.num_frames, float(times[1:].sum()), len(times) - 1)
    _seed_everything(config.seed)
    try:
        boxes, times, scores = track_sequence(sequence, _tracker_for(config))
    except (DatasetError, TrackerInputError) as exc:
        message = str(exc) if isinstance(exc, DatasetError) else f"sequence {sequence.name}: {exc}"
        if not config.skip_bad:
            raise DatasetError(message, sequence.name) from None
        return SequenceRun(sequence.name, "failed", sequence.num_frames, error=message)
    write_sequence_results(out_dir, sequence.name, boxes, times, scores)
    return SequenceRun(sequence.name, "done", sequence.num_frames, float(times[1:].sum()), len(times) - 1)


def _init_worker() -> None:
    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)


def run_benchmark(dataset: Dataset, out_dir: Path, config: BenchmarkConfig,
                  on_sequence: Optional[Callable[[SequenceRun], None]] = None) -> BenchmarkSummary:
    """Run ``config.tracker`` on every sequence of ``dataset``, writing results to ``out_dir``.

    ``on_sequence`` is called as each sequence finishes (completion order). The summary lists sequences in the
    dataset's order. The first unrecoverable error stops the run (pending sequences are cancelled).
    """
    if config.workers < 1:
        raise ValueError(f"workers must be >= 1, got {config.workers}")
    out_dir.mkdir(parents=True, exist_ok=True)
    runs: dict[str, SequenceRun] = {}

    def done(run: SequenceRun) -> None:
        runs[run.name] = run
        if on_sequence is not None:
            on_sequence(run)

    if config.workers == 1:
        _tracker_for(config)  # fail early on a bad tracker name / checkpoint
        for seq in dataset:
            done(run_sequence(seq, out_dir, config))
    else:
        todo = []
        for seq in dataset:
            if is_complete(out_dir, seq.name, seq.num_frames):
                done(run_sequence(seq, out_dir, config))
            else:
                todo.append(seq)
        if todo:
            with cf.ProcessPoolExecutor(max_workers=min(config.workers, len(todo)),
                                        mp_context=mp.get_context("spawn"), initializer=_init_worker) as pool:
                futures = [pool.submit(run_sequence, seq, out_dir, config) for seq in todo]
                try:
                    for fut in cf.as_completed(futures):
                        done(fut.result())
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
    return BenchmarkSummary([runs[s.name] for s in dataset if s.name in runs])
