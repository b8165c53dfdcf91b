"""The tracker interface shared by every tracker in the project (SGLATrack and the classical baselines).

Conventions (all trackers):
    * frames are H x W x 3 ``numpy.uint8`` arrays in **RGB** order;
    * boxes are ``(x, y, w, h)``: top-left corner and size in **image pixels** (floats), x right, y down.

Usage::

    tracker.initialize(first_frame, (x, y, w, h))
    for frame in frames:
        result = tracker.track(frame)              # or track(frame, prior_box=kalman_prediction)
        result.box_xywh, result.score
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from tracker.errors import TrackerError, TrackerInputError

BoxXYWH = tuple[float, float, float, float]


@dataclass(frozen=True)
class TrackResult:
    """One frame's tracking output.

    Attributes:
        box_xywh: target box ``(x, y, w, h)``, image pixels (top-left + size).
        score: confidence in [0, 1]. SGLATrack: peak of the Hann-windowed centre score map (the value that
            chose the box). Classical OpenCV trackers only say success/failure: 1.0 or 0.0.
        selected_block: SGLATrack only: 0-based index of the block chosen by the selection module
            (6..11), ``None`` for modes without it and for classical trackers.
        blocks_run: SGLATrack only: 0-based indices of the transformer blocks executed this frame.
        latency_ms: per-stage wall time in milliseconds (``preprocess``, ``network``, ``postprocess``,
            ``total``).
        prior_used: whether ``prior_box`` re-centred the search region this frame.
        raw_score: SGLATrack only: peak of the un-windowed score map.
    """

    box_xywh: BoxXYWH
    score: float
    selected_block: Optional[int] = None
    blocks_run: tuple[int, ...] = ()
    latency_ms: dict[str, float] = field(default_factory=dict)
    prior_used: bool = False
    raw_score: Optional[float] = None


def validate_frame(frame: object, name: str = "frame") -> np.ndarray:
    """Return ``frame`` if it is a non-empty H x W x 3 uint8 array, else raise :class:`TrackerInputError`."""
    if not isinstance(frame, np.ndarray):
        raise TrackerInputError(f"{name} must be a numpy array (H x W x 3 uint8 RGB), got {type(frame).__name__}")
    if frame.dtype != np.uint8:
        raise TrackerInputError(f"{name} must have dtype uint8 (H x W x 3 RGB), got {frame.dtype}")
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise TrackerInputError(f"{name} must have shape H x W x 3 (RGB), got {frame.shape}")
    if frame.shape[0] == 0 or frame.shape[1] == 0:
        raise TrackerInputError(f"{name} is empty: shape {frame.shape}")
    return frame


#: A box may be at most this many times the frame's width and height (a target a little larger than the
#: frame, e.g. close up, is fine; beyond that the box is a mistake and its context crop would not fit memory).
MAX_BOX_TO_FRAME = 2.0


def validate_box(box: Sequence[float] | np.ndarray, frame_shape: tuple[int, ...], name: str = "box") -> BoxXYWH:
    """Check a ``(x, y, w, h)`` pixel box against a frame of ``frame_shape`` (H, W, ...): 4 finite numbers, a
    positive size of at most :data:`MAX_BOX_TO_FRAME` times the frame's, and at least one pixel of overlap
    with the frame in x and in y. Raises :class:`TrackerInputError` naming the box and the frame size."""
    try:
        vals = [float(v) for v in np.asarray(box, dtype=np.float64).reshape(-1)]
    except (TypeError, ValueError):
        raise TrackerInputError(f"{name} must be 4 numbers (x, y, w, h) in pixels, got {box!r}") from None
    if len(vals) != 4:
        raise TrackerInputError(f"{name} must be 4 numbers (x, y, w, h) in pixels, got {len(vals)} values")
    if not all(math.isfinite(v) for v in vals):
        raise TrackerInputError(f"{name} {tuple(vals)} contains NaN or infinity")
    x, y, w, h = vals
    if w <= 0 or h <= 0:
        raise TrackerInputError(f"{name} {tuple(vals)} has non-positive size (w={w}, h={h})")
    H, W = frame_shape[:2]
    if w > MAX_BOX_TO_FRAME * W or h > MAX_BOX_TO_FRAME * H:
        raise TrackerInputError(f"{name} {tuple(vals)} is too large for the {W}x{H} frame (w and h may be at most "
                                f"{MAX_BOX_TO_FRAME:g} times the frame's: {MAX_BOX_TO_FRAME * W:g} x "
                                f"{MAX_BOX_TO_FRAME * H:g} px)")
    if x >= W or y >= H or x + w <= 0 or y + h <= 0:
        raise TrackerInputError(f"{name} {tuple(vals)} lies entirely outside the {W}x{H} frame")
    if min(x + w, W) - max(x, 0.0) < 1.0 or min(y + h, H) - max(y, 0.0) < 1.0:
        raise TrackerInputError(f"{name} {tuple(vals)} overlaps the {W}x{H} frame by less than one pixel")
    return (x, y, w, h)


class Tracker(ABC):
    """Single-object tracker: ``initialize`` once on a frame and box, then ``track`` every later frame."""

    #: Short name used on the command line.
    name: str = "tracker"

    @abstractmethod
    def initialize(self, frame: np.ndarray, box_xywh: Sequence[float]) -> None:
        """Start tracking the target in ``box_xywh`` (pixels, top-left + size) of ``frame`` (H x W x 3 uint8
        RGB). Raises :class:`TrackerInputError` for an invalid frame or box."""

    @abstractmethod
    def track(self, frame: np.ndarray, prior_box: Optional[Sequence[float]] = None) -> TrackResult:
        """Locate the target in ``frame`` (H x W x 3 uint8 RGB). ``prior_box`` (pixels, top-left + size), when
        given, is where to search (e.g. a Kalman prediction or a ground-station re-cue) instead of the
        previous output."""

    def _require_initialized(self, initialized: bool) -> None:
        if not initialized:
            raise TrackerError(f"{self.name}: track() called before initialize()")
