"""Classical OpenCV trackers behind the project's :class:`~tracker.interface.Tracker` interface.

MIL ships with every OpenCV build; KCF and CSRT only with the contrib build (``opencv-contrib-python``), so
they are offered when present (:func:`available_classical_trackers`). OpenCV trackers only say success or
failure, so the score is computed here: ``1 - Bhattacharyya distance`` between the hue-saturation histogram
of the box's content and that of the box at initialisation (0..1; tolerant to small misalignment and
scale change); 0 when OpenCV reports failure. It drops when the box sits on something else (an occluder,
background). OpenCV trackers
cannot re-centre their search on a given box, so ``prior_box`` is not used (``prior_used`` is False).
"""
from __future__ import annotations

import logging
import time
from typing import Callable, Optional, Sequence

import cv2
import numpy as np

from tracker.errors import TrackerError, TrackerInputError
from tracker.interface import Tracker, TrackResult, validate_box, validate_frame
from tracker.names import CLASSICAL_TRACKERS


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


#: Smallest box side (pixels, after clipping to the frame) a classical tracker starts on: OpenCV's MIL
#: never returns from ``init`` on a box of 4 x 4 px or less (measured with OpenCV 5.1).
MIN_BOX_SIDE_PX = 8

log = logging.getLogger(__name__)


def available_classical_trackers() -> list[str]:
    """Names of the classical trackers the installed OpenCV provides."""
    return [n for n in CLASSICAL_TRACKERS if _factory(n.upper()) is not None]


def _patch(frame: np.ndarray, box: tuple[float, float, float, float]) -> Optional[np.ndarray]:
    """Normalised hue-saturation histogram (16 x 8 bins) of the box's content (None if it has no pixels)."""
    H, W = frame.shape[:2]
    x0, y0 = max(0, int(round(box[0]))), max(0, int(round(box[1])))
    x1, y1 = min(W, int(round(box[0] + box[2]))), min(H, int(round(box[1] + box[3])))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    hsv = cv2.cvtColor(np.ascontiguousarray(frame[y0:y1, x0:x1]), cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1], None, [16, 8], [0, 180, 0, 256])
    return cv2.normalize(hist, hist, 1.0, 0.0, cv2.NORM_L1)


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
        self._template: Optional[np.ndarray] = None

    def initialize(self, frame: np.ndarray, box_xywh: Sequence[float]) -> None:
        """Start on ``box_xywh`` (pixels), clipped to the frame first.

        Raises :class:`TrackerInputError` when the clipped box is smaller than :data:`MIN_BOX_SIDE_PX` on a
        side or OpenCV refuses to start on it (MIL needs room around the box for its training samples: a box
        covering nearly the whole frame is refused). The previous target, if any, stays tracked then.
        """
        frame = validate_frame(frame)
        box = validate_box(box_xywh, frame.shape, "init box")
        H, W = frame.shape[:2]
        x0, y0 = max(0.0, box[0]), max(0.0, box[1])
        x1, y1 = min(float(W), box[0] + box[2]), min(float(H), box[1] + box[3])
        if x1 - x0 < MIN_BOX_SIDE_PX or y1 - y0 < MIN_BOX_SIDE_PX:
            raise TrackerInputError(f"init box {tuple(box)} covers only {x1 - x0:g}x{y1 - y0:g} px of the {W}x{H} "
                                    f"frame; the {self.name.upper()} tracker needs at least "
                                    f"{MIN_BOX_SIDE_PX}x{MIN_BOX_SIDE_PX} px")
        clipped = (x0, y0, x1 - x0, y1 - y0)
        rect = (int(round(x0)), int(round(y0)), max(1, int(round(x1 - x0))), max(1, int(round(y1 - y0))))
        impl = self._create()
        try:
            impl.init(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), rect)
        except cv2.error as exc:
            why = (getattr(exc, "err", "") or str(exc).strip().splitlines()[-1]).strip()
            raise TrackerInputError(f"the {self.name.upper()} tracker cannot start on init box {tuple(box)} in the "
                                    f"{W}x{H} frame ({why})") from None
        self._impl = impl
        self._box = clipped
        self._template = _patch(frame, clipped)

    def track(self, frame: np.ndarray, prior_box: Optional[Sequence[float]] = None) -> TrackResult:
        self._require_initialized(self._impl is not None)
        t0 = time.perf_counter()
        frame = validate_frame(frame)
        if prior_box is not None:
            validate_box(prior_box, frame.shape, "prior_box")
        t1 = time.perf_counter()
        try:
            ok, rect = self._impl.update(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        except cv2.error as exc:  # OpenCV gave up on this frame: a tracking failure, not a crash
            log.warning("%s tracker update failed: %s", self.name.upper(), str(exc).strip().splitlines()[-1])
            ok, rect = False, None
        t2 = time.perf_counter()
        score = 0.0
        if ok:
            self._box = tuple(float(v) for v in rect)
            patch = _patch(frame, self._box)
            if patch is not None and self._template is not None:
                score = float(np.clip(1.0 - cv2.compareHist(patch, self._template, cv2.HISTCMP_BHATTACHARYYA), 0.0, 1.0))
        total = (time.perf_counter() - t0) * 1e3
        return TrackResult(box_xywh=self._box, score=score,
                           latency_ms={"preprocess": (t1 - t0) * 1e3, "network": (t2 - t1) * 1e3,
                                       "postprocess": 0.0, "total": total})
