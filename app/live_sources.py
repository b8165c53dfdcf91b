"""Live frame sources for the onboard loop: always the newest frame, stale frames dropped, stalls detected.

A background thread reads frames as they come (OpenCV capture: device index, video file, RTSP URL or a
GStreamer pipeline; or an image sequence) and keeps only the newest one: the loop never works through a
backlog, and no queue grows without bound. Files and image sequences are paced at their frame rate, like a
camera. Each frame carries ``capture_monotonic_s`` for latency measurement and ``timestamp_s`` (seconds since
the source opened).
"""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable, Iterator, Optional

import cv2
import numpy as np

from common.errors import UserError
from app.frame_sources import IMAGE_EXTENSIONS, Frame, open_source


class LatestFrameReader:
    """Runs ``reader()`` (returns an RGB frame, or None at the end) in a thread; :meth:`read` returns the
    newest frame not returned before.

    Attributes:
        dropped: frames that were replaced by a newer one before the loop took them.
        ended: the source has no more frames (end of file, device gone).
    """

    def __init__(self, reader: Callable[[], Optional[np.ndarray]], pace_fps: Optional[float], description: str,
                 on_close: Callable[[], None] = lambda: None) -> None:
        self.description = description
        self._reader = reader
        self._pace = 1.0 / pace_fps if pace_fps else 0.0
        self._on_close = on_close
        self._cond = threading.Condition()
        self._latest: Optional[Frame] = None
        self._taken_index = -1
        self._stop = threading.Event()
        self.dropped = 0
        self.ended = False
        self.error: Optional[str] = None
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="frame-reader", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        i = 0
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                img = self._reader()
                if img is None:
                    break
                now = time.monotonic()
                frame = Frame(i, now - self._t0, img, capture_monotonic_s=now)
                with self._cond:
                    if self._latest is not None and self._latest.index > self._taken_index:
                        self.dropped += 1
                    self._latest = frame
                    self._cond.notify_all()
                i += 1
                if self._pace:
                    next_t += self._pace
                    delay = next_t - time.monotonic()
                    if delay > 0:
                        self._stop.wait(delay)
                    else:
                        next_t = time.monotonic()
        except Exception as exc:  # a failing camera must not kill the app: it is reported as ended
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            with self._cond:
                self.ended = True
                self._cond.notify_all()

    def now_s(self) -> float:
        """Seconds since the source opened (the time base of the frames' ``timestamp_s``)."""
        return time.monotonic() - self._t0

    def read(self, timeout_s: float) -> Optional[Frame]:
        """The newest unseen frame, waiting up to ``timeout_s``; None on timeout (a stall) or at the end."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._latest is None or self._latest.index <= self._taken_index:
                if self.ended:
                    return None
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)
            self._taken_index = self._latest.index
            return self._latest

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._on_close()


def _is_int(text: str) -> bool:
    try:
        int(text)
        return True
    except ValueError:
        return False


def open_live_source(src: str, fps: float = 30.0) -> LatestFrameReader:
    """Open a camera device index (``0``), a video file, an RTSP/HTTP URL, a GStreamer pipeline (contains
    ``!``), or an image directory / glob / printf pattern, as a newest-frame reader."""
    if "!" in src:
        cap = cv2.VideoCapture(src, cv2.CAP_GSTREAMER)
        desc, pace = f"GStreamer pipeline {src!r}", None
    elif _is_int(src):
        cap = cv2.VideoCapture(int(src))
        desc, pace = f"camera device {src}", None
    elif "://" in src:
        cap = cv2.VideoCapture(src)
        desc, pace = f"stream {src}", None
    elif Path(src).is_file() and Path(src).suffix.lower() not in IMAGE_EXTENSIONS:
        cap = cv2.VideoCapture(src)
        file_fps = cap.get(cv2.CAP_PROP_FPS) if cap.isOpened() else 0
        desc, pace = f"video file {src}", file_fps if file_fps and file_fps > 0 else fps
    else:
        seq = open_source(src, fps=fps)
        it: Iterator[Frame] = iter(seq)
        return LatestFrameReader(lambda: next((f.image for f in it), None), fps, seq.description)
    if not cap.isOpened():
        raise UserError(f"cannot open {desc} (check the device, URL or pipeline; OpenCV could not open it)")

    def read() -> Optional[np.ndarray]:
        ok, bgr = cap.read()
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB) if ok else None

    return LatestFrameReader(read, pace, desc, on_close=cap.release)
