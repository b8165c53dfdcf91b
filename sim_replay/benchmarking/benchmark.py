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
* On a Ray cluster with ``ray_address``: the same per-sequence function (:func:`compute_sequence`) runs as
  Ray tasks (one CPU each, :mod:`sim_replay.benchmarking.ray_cluster`); tasks return their results and this process writes
  the files, so the output folder needs to exist only here.
* Through the link with ``through_link``: each sequence also runs the follow loop and sends setpoints over
  MAVLink to a mocked autopilot (:mod:`sim_replay.flights.link_replay`); its flight record and controller statistics
  are written to ``<out>/link/<seq>_record.jsonl`` and ``<out>/link/<seq>.json`` (a sequence is complete only
  when both exist, together with its result files).
* FPS: frames tracked (frames 1..N-1) divided by the tracker's time on them, per sequence and over all
  sequences (from the time files, so resumed sequences count too).
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import multiprocessing as mp
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Optional

import numpy as np

from common.errors import UserError
from sim_replay.datasets.errors import DatasetError
from sim_replay.datasets.sequence import Dataset, Sequence
from sim_replay.evaluation.results_io import is_complete, read_values, write_sequence_results
from sim_replay.flights.link_replay import ControlStats, LinkReplayConfig, track_through_link
from sim_replay.worker_process import init_worker
from tracker.errors import TrackerInputError
from tracker.interface import Tracker
from tracker.spec import TrackerSpec


@dataclass
class BenchmarkConfig:
    """Options of :func:`run_benchmark`.

    Attributes:
        tracker: the tracker (:class:`tracker.spec.TrackerSpec`: name, weights or model files, SGLATrack
            options), built by :func:`tracker.factory.build_tracker` in every process that runs sequences.
        workers: processes running sequences in parallel (1 = in this process).
        skip_bad: report and skip sequences whose frames cannot be read (instead of stopping).
        seed: random seed set before each sequence (OpenCV, numpy, torch).
        tracker_factory: optional zero-argument callable building the tracker instead of ``tracker``
            (for trackers outside :mod:`tracker.factory`); must be picklable (a module-level function) when
            ``workers > 1`` or on Ray.
        through_link: also run each sequence through the follow loop, the MAVLink link and a mocked autopilot
            (``None``: tracking only).
        ray_address: run the sequences as Ray tasks on this cluster (``ray.init(address=...)``: ``auto``,
            ``ray://HOST:10001``, ``HOST:6379``, or ``local`` for a new local instance); ``None``: this machine.
    """

    tracker: TrackerSpec = field(default_factory=TrackerSpec)
    workers: int = 1
    skip_bad: bool = False
    seed: int = 0
    tracker_factory: Optional[Callable[[], Tracker]] = None
    through_link: Optional[LinkReplayConfig] = None
    ray_address: Optional[str] = None


@dataclass
class SequenceRun:
    """Outcome of one sequence: ``status`` is ``done`` (run now), ``resumed`` (already complete) or ``failed``;
    ``control``: the controller statistics of a run through the link (else None)."""

    name: str
    status: str
    num_frames: int
    tracker_time_s: float = 0.0
    tracked_frames: int = 0
    error: Optional[str] = None
    control: Optional[ControlStats] = None

    @property
    def fps(self) -> float:
        """Frames 1..N-1 per second of tracker time (NaN when nothing was timed)."""
        return self.tracked_frames / self.tracker_time_s if self.tracker_time_s > 0 else float("nan")


@dataclass
class SequenceOutput:
    """What :func:`compute_sequence` returns (to this process, from a worker or a Ray task): the run, and when
    it succeeded the per-frame ``boxes`` (N, 4) px, ``times`` (N,) s, ``scores`` (N,) and, through the link,
    the flight record's text (``record_text``)."""

    run: SequenceRun
    boxes: Optional[np.ndarray] = None
    times: Optional[np.ndarray] = None
    scores: Optional[np.ndarray] = None
    record_text: Optional[str] = None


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
    from tracker.factory import build_tracker

    key = (config.tracker, config.tracker_factory)
    if key not in _TRACKER_CACHE:
        if config.tracker_factory is not None:
            _TRACKER_CACHE[key] = config.tracker_factory()
        else:
            _TRACKER_CACHE[key] = build_tracker(config.tracker)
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


def link_files(out_dir: Path, name: str) -> tuple[Path, Path]:
    """``(flight record, controller statistics)`` files of a run through the link."""
    return out_dir / "link" / f"{name}_record.jsonl", out_dir / "link" / f"{name}.json"


def _resumable(sequence: Sequence, out_dir: Path, config: BenchmarkConfig) -> Optional[SequenceRun]:
    """The run of an already complete sequence (result files, and the link files when asked), else None."""
    if not is_complete(out_dir, sequence.name, sequence.num_frames):
        return None
    control = None
    if config.through_link is not None:
        record, stats = link_files(out_dir, sequence.name)
        if not (record.is_file() and stats.is_file()):
            return None
        try:
            control = ControlStats.from_dict(json.loads(stats.read_text(encoding="utf-8")))
        except (ValueError, TypeError, KeyError):
            return None  # unreadable or from another version: run again
    times = read_values(out_dir / f"{sequence.name}_time.txt")
    return SequenceRun(sequence.name, "resumed", sequence.num_frames, float(times[1:].sum()), len(times) - 1,
                       control=control)


def compute_sequence(sequence: Sequence, config: BenchmarkConfig) -> SequenceOutput:
    """Run one sequence (one-pass, and through the link when configured); writes nothing.

    The per-sequence function of every execution mode (this process, worker processes, Ray tasks). Raises
    :class:`DatasetError` for unreadable frames / an unusable init box unless ``config.skip_bad``.
    """
    _seed_everything(config.seed)
    try:
        tracker = _tracker_for(config)
        if config.through_link is None:
            boxes, times, scores = track_sequence(sequence, tracker)
            control, record_text = None, None
        else:
            with tempfile.TemporaryDirectory(prefix="sglafollow-link-") as tmp:
                record = Path(tmp) / "record.jsonl"
                boxes, times, scores, control = track_through_link(sequence, tracker, config.tracker.name, record,
                                                                   config.through_link)
                record_text = record.read_text(encoding="utf-8")
    except (DatasetError, TrackerInputError) as exc:
        message = str(exc) if isinstance(exc, DatasetError) else f"sequence {sequence.name}: {exc}"
        if not config.skip_bad:
            raise DatasetError(message, sequence.name) from None
        return SequenceOutput(SequenceRun(sequence.name, "failed", sequence.num_frames, error=message))
    run = SequenceRun(sequence.name, "done", sequence.num_frames, float(times[1:].sum()), len(times) - 1,
                      control=control)
    return SequenceOutput(run, boxes, times, scores, record_text)


def write_output(out_dir: Path, output: SequenceOutput) -> SequenceRun:
    """Write a computed sequence's files (link files first, the box file last) and return its run."""
    run = output.run
    if run.status != "done":
        return run
    if output.record_text is not None and run.control is not None:
        record, stats = link_files(out_dir, run.name)
        record.parent.mkdir(parents=True, exist_ok=True)
        record.write_text(output.record_text, encoding="utf-8")
        run.control = dataclasses.replace(run.control, record=str(record))
        tmp = stats.with_name(stats.name + ".tmp")
        tmp.write_text(json.dumps(run.control.to_dict(), indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, stats)
    write_sequence_results(out_dir, run.name, output.boxes, output.times, output.scores)
    return run


def run_sequence(sequence: Sequence, out_dir: Path, config: BenchmarkConfig) -> SequenceRun:
    """Run (or resume) one sequence in this process and write its files in ``out_dir``."""
    resumed = _resumable(sequence, out_dir, config)
    return resumed if resumed is not None else write_output(out_dir, compute_sequence(sequence, config))


DATASET_MARKER = "dataset.json"


def check_dataset_identity(out_dir: Path, identity: dict[str, Any]) -> None:
    """Guard resumption: ``<out>/dataset.json`` records the dataset a result folder was made from (format and
    reader options, e.g. the synthetic seed and frame cap); a folder made from another one is an error instead of
    silently resuming other frames' results. Writes the file when absent."""
    path = out_dir / DATASET_MARKER
    if path.is_file():
        try:
            found = json.loads(path.read_text(encoding="utf-8"))
        except ValueError:
            raise DatasetError(f"{path}: not valid JSON; delete it or use another --out folder") from None
        if found != identity:
            raise DatasetError(f"--out {out_dir} holds results of another dataset ({json.dumps(found)}), not of "
                               f"{json.dumps(identity)}; use another --out folder (results are resumed per folder)")
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(identity) + "\n", encoding="utf-8")


def ray_task(sequence: Sequence, config: BenchmarkConfig) -> tuple[str, Any]:
    """Body of a Ray task (:func:`sim_replay.benchmarking.ray_cluster.run_on_ray`): ``("ok", SequenceOutput)``, or
    ``("error", (message, sequence))`` for a user error (so it reaches the caller as a clean message rather than a
    remote traceback)."""
    init_worker()
    try:
        return "ok", compute_sequence(sequence, config)
    except UserError as exc:
        return "error", (str(exc), getattr(exc, "sequence", None))


def _on_pool(sequences: list[Sequence], config: BenchmarkConfig) -> Iterator[SequenceOutput]:
    """:func:`compute_sequence` in ``config.workers`` processes, yielded in completion order."""
    with cf.ProcessPoolExecutor(max_workers=min(config.workers, len(sequences)),
                                mp_context=mp.get_context("spawn"), initializer=init_worker) as pool:
        futures = [pool.submit(compute_sequence, seq, config) for seq in sequences]
        try:
            for fut in cf.as_completed(futures):
                yield fut.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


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

    todo = []
    for seq in dataset:
        resumed = _resumable(seq, out_dir, config)
        if resumed is not None:
            done(resumed)
        else:
            todo.append(seq)
    outputs: Iterable[SequenceOutput]
    if not todo:
        outputs = ()
    elif config.ray_address is not None:
        from sim_replay.benchmarking.ray_cluster import run_on_ray

        outputs = run_on_ray(config.ray_address, ray_task, todo, config)
    elif config.workers == 1:
        _tracker_for(config)  # fail early on a bad tracker name / checkpoint
        outputs = (compute_sequence(seq, config) for seq in todo)
    else:
        outputs = _on_pool(todo, config)
    for output in outputs:
        done(write_output(out_dir, output))
    return BenchmarkSummary([runs[s.name] for s in dataset if s.name in runs])
