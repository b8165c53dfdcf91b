"""Classical OpenCV trackers behind the project's :class:`~tracker.interface.Tracker` interface.

MIL ships with every OpenCV build; KCF and CSRT only with the contrib build (``opencv-contrib-python``), so
they are offered when present (:func:`available_classical_trackers`). OpenCV trackers report success or
failure only (score 1.0 / 0.0) and cannot re-centre their search on a given box, so ``prior_box`` is not
used (``TrackResult.prior_used`` is False).
"""
from __future__ import annotations

import time
from typing import Callable, Optional, Sequence

import cv2
import numpy as np

from tracker.errors import TrackerError
from tracker.interface import Tracker, TrackResult, validate_box, validate_frame


def _factory(name: str) -> Optional[Callable[[], object]]:
    """Constructor for OpenCV tracker ``name`` (``MIL``, ``KCF``, ``CSRT``) in this OpenCV build, or None."""
    for owner in (cv2, getattr(cv2, "legacy", None)):
        if owner is None:
            continue
        cls = getattr(owner, f"Tracker{name}", None)
        if cls is not None and hasattr(cls, "create"):
            return cls.create
        fn = getattr(owner, f"Tracker{name}_create", None)
        if fn is not None:
            return fn
    return None


CLASSICAL_TRACKERS: tuple[str, ...] = ("mil", "kcf", "csrt")


def available_classical_trackers() -> list[str]:
    """Names of the classical trackers the installed OpenCV provides."""
    return [n for n in CLASSICAL_TRACKERS if _factory(n.upper()) is not None]


class OpenCVTracker(Tracker):
    """An OpenCV ``cv2.Tracker`` (MIL, KCF, CSRT). Frames H x W x 3 uint8 RGB; boxes in pixels."""

    def __init__(self, name: str) -> None:
        name = name.lower()
        if name not in CLASSICAL_TRACKERS:
            raise TrackerError(f"unknown classical tracker {name!r}; choose one of {', '.join(CLASSICAL_TRACKERS)}")
        create = _factory(name.upper())
        if create is None:
            have = ", ".join(available_classical_trackers()) or "none"
            raise TrackerError(f"tracker {name!r} is not in this OpenCV build ({cv2.__version__}); available: {have} "
                               "(KCF/CSRT need opencv-contrib-python-headless instead of opencv-python-headless)")
        self.name = name
        self._create = create
        self._impl: Optional[object] = None
        self._box: Optional[tuple[float, float, float, float]] = None

    def initialize(self, frame: np.ndarray, box_xywh: Sequence[float]) -> None:
        frame = validate_frame(frame)
        x, y, w, h = validate_box(box_xywh, frame.shape, "init box")
        self._impl = self._create()
        rect = (int(round(x)), int(round(y)), max(1, int(round(w))), max(1, int(round(h))))
        self._impl.init(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), rect)
        self._box = (x, y, w, h)

    def track(self, frame: np.ndarray, prior_box: Optional[Sequence[float]] = None) -> TrackResult:
        self._require_initialized(self._impl is not None)
        t0 = time.perf_counter()
        frame = validate_frame(frame)
        if prior_box is not None:
            validate_box(prior_box, frame.shape, "prior_box")
        t1 = time.perf_counter()
        ok, rect = self._impl.update(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        t2 = time.perf_counter()
        if ok:
            self._box = tuple(float(v) for v in rect)
        total = (t2 - t0) * 1e3
        return TrackResult(box_xywh=self._box, score=1.0 if ok else 0.0,
                           latency_ms={"preprocess": (t1 - t0) * 1e3, "network": (t2 - t1) * 1e3,
                                       "postprocess": 0.0, "total": total})
