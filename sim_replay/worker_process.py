"""Set-up of the worker processes and Ray tasks the harnesses run sequences and flights in, shared by the
benchmark (:mod:`sim_replay.benchmarking`), the follow-quality matrix (:mod:`sim_replay.flights.matrix`) and the
tuning (:mod:`sim_replay.tuning`), which is why it sits below all three.

Each worker runs one sequence or one flight at a time: one torch thread and one OpenCV thread, and one tracker
per process and tracker specification (a flight's target selection re-initialises it).
"""
from __future__ import annotations

import logging

from tracker.interface import Tracker
from tracker.spec import TrackerSpec

_TRACKERS: dict[TrackerSpec, Tracker] = {}


def init_worker() -> None:
    """One torch thread and one OpenCV thread (each worker process / Ray task runs one sequence at a time)."""
    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)


def init_quiet_worker() -> None:
    """:func:`init_worker`, and only errors logged (the initialiser of trial and matrix flight processes)."""
    init_worker()
    logging.basicConfig(level=logging.ERROR)


def cached_tracker(spec: TrackerSpec) -> Tracker:
    """One tracker per process and spec: a flight's target selection re-initialises it."""
    from tracker.factory import build_tracker

    if spec not in _TRACKERS:
        _TRACKERS[spec] = build_tracker(spec)
    return _TRACKERS[spec]
