"""Offline frame sources for ``sglafollow track``: a video file, a directory of images (sorted by name), a
glob pattern (``frames/*.jpg``) or a printf pattern (``img%05d.jpg``).

Every source yields :class:`Frame` objects holding an H x W x 3 uint8 **RGB** image and a timestamp in
seconds (from the video's frame rate, or the configured rate for image sequences).
"""
from __future__ import annotations

import glob
import os
import re
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional

import cv2
import numpy as np

from common.errors import UserError

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")


@dataclass(frozen=True)
class Frame:
    """One frame: ``index`` (0-based), ``timestamp_s`` (capture time, seconds; since the first frame for
    files, simulated seconds in a simulation), ``image`` (H x W x 3 uint8 RGB), ``capture_monotonic_s``
    (``time.monotonic()`` when it was captured, for latency) and ``truth`` (simulation ground truth or None)."""

    index: int
    timestamp_s: float
    image: np.ndarray
    capture_monotonic_s: Optional[float] = None
    truth: Optional[dict] = None


class FrameSource(ABC):
    """Iterable of :class:`Frame`; ``fps`` is the nominal frame rate, ``count`` the number of frames if known."""

    description: str = ""
    fps: float = 30.0
    count: Optional[int] = None

    @abstractmethod
    def __iter__(self) -> Iterator[Frame]:
        """Yield the frames in order."""


class ImageSequenceSource(FrameSource):
    """Frames from a list of image files (read with OpenCV, converted BGR -> RGB)."""

    def __init__(self, paths: list[Path], fps: float, description: str) -> None:
        if not paths:
            raise UserError(f"no images found for input {description}")
        self.paths = paths
        self.fps = fps
        self.count = len(paths)
        self.description = description

    def __iter__(self) -> Iterator[Frame]:
        for i, p in enumerate(self.paths):
            bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
            if bgr is None:
                raise UserError(f"cannot read image {p} (frame {i} of {self.description})")
            yield Frame(i, i / self.fps, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


class VideoFileSource(FrameSource):
    """Frames of a video file decoded by OpenCV (FFmpeg backend)."""

    def __init__(self, path: Path) -> None:
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise UserError(f"cannot open video {path} (not a video OpenCV can decode?)")
        fps = cap.get(cv2.CAP_PROP_FPS)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.release()
        self.path = path
        self.fps = fps if fps and fps > 0 else 30.0
        self.count = n if n > 0 else None
        self.description = str(path)

    def __iter__(self) -> Iterator[Frame]:
        cap = cv2.VideoCapture(str(self.path))
        try:
            i = 0
            while True:
                ok, bgr = cap.read()
                if not ok:
                    break
                yield Frame(i, i / self.fps, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
                i += 1
            if i == 0:
                raise UserError(f"video {self.path} has no decodable frames")
        finally:
            cap.release()


def _printf_paths(pattern: str) -> list[Path]:
    if not re.search(r"%0?\d*d", pattern):
        raise UserError(f"input pattern {pattern!r} has no %d field (e.g. img%05d.jpg)")
    start = next((s for s in (0, 1) if os.path.isfile(pattern % s)), None)
    if start is None:
        raise UserError(f"no image matches pattern {pattern!r} (tried numbers 0 and 1)")
    paths = []
    i = start
    while os.path.isfile(pattern % i):
        paths.append(Path(pattern % i))
        i += 1
    return paths


def open_source(src: str, fps: float = 30.0) -> FrameSource:
    """Open ``src`` as a video file, an image directory, a glob pattern or a printf pattern.

    ``fps`` is the frame rate assumed for image sequences (videos carry their own).
    """
    if fps <= 0:
        raise UserError(f"frame rate must be positive, got {fps}")
    if "%" in src:
        return ImageSequenceSource(_printf_paths(src), fps, src)
    if any(ch in src for ch in "*?["):
        paths = [Path(p) for p in sorted(glob.glob(src)) if os.path.isfile(p)]
        return ImageSequenceSource(paths, fps, src)
    p = Path(src)
    if p.is_dir():
        paths = sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_EXTENSIONS and q.is_file())
        return ImageSequenceSource(paths, fps, f"directory {p}")
    if p.is_file():
        if p.suffix.lower() in IMAGE_EXTENSIONS:
            return ImageSequenceSource([p], fps, str(p))
        return VideoFileSource(p)
    raise UserError(f"input not found: {src}")
