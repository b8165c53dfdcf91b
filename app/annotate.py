"""Annotated output video: the tracked box and a status line drawn on every frame."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from common.errors import UserError
from app.output_paths import check_video_file


def open_video_writer(path: Path, fps: float, frame_size_wh: tuple[int, int]) -> cv2.VideoWriter:
    """An OpenCV writer for ``path`` (MJPG for ``.avi``, else mp4v); :class:`UserError` naming the real
    problem (folder not writable, not a video file name, codec unavailable) if it cannot open."""
    check_video_file(path, "video")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"video {path}: cannot create folder {path.parent} ({exc.strerror})") from None
    fourcc = "MJPG" if path.suffix.lower() == ".avi" else "mp4v"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, frame_size_wh)
    if not writer.isOpened():
        raise UserError(f"video {path}: OpenCV could not open a {fourcc} writer for it")
    return writer


def write_video(path: str | Path, frames_rgb: list[np.ndarray], fps: float) -> Path:
    """Write H x W x 3 uint8 RGB frames to a video file as they are (no overlay)."""
    path = Path(path)
    h, w = frames_rgb[0].shape[:2]
    writer = open_video_writer(path, fps, (w, h))
    try:
        for f in frames_rgb:
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    return path


class AnnotatedVideoWriter:
    """Writes RGB frames with a box overlay to an MP4 (mp4v) or AVI (MJPG) file. Use as a context manager
    so the file is closed (and playable) even when tracking is interrupted."""

    def __init__(self, path: str | Path, fps: float, frame_size_wh: tuple[int, int]) -> None:
        self.path = Path(path)
        self._writer = open_video_writer(self.path, fps, frame_size_wh)
        self.frames_written = 0

    def write(self, frame_rgb: np.ndarray, box_xywh: tuple[float, float, float, float], text: str,
              gt_box_xywh: Optional[tuple[float, float, float, float]] = None) -> None:
        img = cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2BGR)
        if gt_box_xywh is not None:
            gx, gy, gw, gh = (int(round(v)) for v in gt_box_xywh)
            cv2.rectangle(img, (gx, gy), (gx + gw, gy + gh), (255, 200, 0), 1)
        x, y, w, h = (int(round(v)) for v in box_xywh)
        cv2.rectangle(img, (x, y), (x + w, y + h), (0, 255, 0), 2)
        cv2.putText(img, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        self._writer.write(img)
        self.frames_written += 1

    def close(self) -> None:
        self._writer.release()

    def __enter__(self) -> "AnnotatedVideoWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
