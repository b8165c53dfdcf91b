"""OpenCV's NanoTrack (``cv2.TrackerNano``) behind the project's :class:`~tracker.interface.Tracker` interface.

NanoTrack is a small Siamese tracker (MobileNetV3 backbone, about 0.35 M parameters) trained by its authors on
real tracking data. It needs two ONNX files, which the project never ships nor downloads: the user gives the
folder that holds them (``--nano-models DIR``), named as in the NanoTrack v2 release:

* :data:`BACKBONE_FILE` (``TrackerNano_Params.backbone``),
* :data:`HEAD_FILE` (``TrackerNano_Params.neckhead``).

Score: the tracker's own classification score of the chosen box (``TrackerNano.getTrackingScore()``, 0..1),
so it falls when the target is hidden and the follow loop coasts on its Kalman prediction. NanoTrack cannot
re-centre its search on a given box, so ``prior_box`` is checked but not used (``prior_used`` is False).
Frames H x W x 3 uint8 RGB; boxes ``(x, y, w, h)`` in image pixels (top-left + size).
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np

from tracker.errors import TrackerError, TrackerInputError
from tracker.interface import BoxXYWH, Tracker, TrackResult, validate_box, validate_frame

#: The backbone model file in the ``--nano-models`` folder.
BACKBONE_FILE = "nanotrack_backbone_sim.onnx"
#: The neck + head model file in the ``--nano-models`` folder.
HEAD_FILE = "nanotrack_head_sim.onnx"


def _cv2_reason(exc: cv2.error) -> str:
    """The informative part of an OpenCV error message (its ``error: (...) ...`` line)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    for ln in lines:
        if "error:" in ln:
            return ln.split("error:", 1)[1].strip()
    return lines[0] if lines else type(exc).__name__


def nano_model_files(models_dir: str | os.PathLike[str]) -> tuple[Path, Path]:
    """``(backbone, head)`` paths in ``models_dir``; :class:`TrackerError` naming the folder or file that is
    absent, not a file, empty or unreadable (the contents are checked by :class:`NanoTracker`)."""
    folder = Path(models_dir)
    if not folder.exists():
        raise TrackerError(f"nano: model folder {folder} does not exist (--nano-models DIR must hold "
                           f"{BACKBONE_FILE} and {HEAD_FILE}; the project does not ship them)")
    if not folder.is_dir():
        raise TrackerError(f"nano: --nano-models {folder} is not a folder (it must hold {BACKBONE_FILE} and "
                           f"{HEAD_FILE})")
    paths = []
    for name in (BACKBONE_FILE, HEAD_FILE):
        path = folder / name
        if not path.exists():
            raise TrackerError(f"nano: model file {path} not found (--nano-models {folder} must hold "
                               f"{BACKBONE_FILE} and {HEAD_FILE})")
        if not path.is_file():
            raise TrackerError(f"nano: model file {path} is not a regular file")
        try:
            with open(path, "rb") as fh:
                first = fh.read(1)
        except OSError as exc:
            raise TrackerError(f"nano: cannot read model file {path}: {exc.strerror or exc}") from None
        if not first:
            raise TrackerError(f"nano: model file {path} is empty")
        paths.append(path)
    return paths[0], paths[1]


def _check_onnx(path: Path) -> None:
    """Raise :class:`TrackerError` naming ``path`` if OpenCV's DNN module cannot parse it as ONNX."""
    try:
        cv2.dnn.readNetFromONNX(str(path))
    except cv2.error as exc:
        raise TrackerError(f"nano: model file {path} is not a valid ONNX model ({_cv2_reason(exc)})") from None


class NanoTracker(Tracker):
    """``cv2.TrackerNano`` with the two NanoTrack ONNX files of ``models_dir``.

    Construction checks the files (present, readable, ONNX) and runs one probe ``init`` + ``update`` on a
    synthetic frame, so models that parse but are not a NanoTrack backbone + head (e.g. swapped) fail here
    with a :class:`TrackerError` rather than on the first camera frame.
    """

    name = "nano"

    def __init__(self, models_dir: str | os.PathLike[str]) -> None:
        backbone, head = nano_model_files(models_dir)
        for path in (backbone, head):
            _check_onnx(path)
        self.models_dir = Path(models_dir)
        if not hasattr(cv2, "TrackerNano_create"):
            raise TrackerError(f"nano: this OpenCV build ({cv2.__version__}) has no TrackerNano")
        params = cv2.TrackerNano_Params()
        params.backbone = str(backbone)
        params.neckhead = str(head)
        log_level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # DNN target notices, not errors
        try:
            self._impl = cv2.TrackerNano_create(params)
            probe = np.random.default_rng(0).integers(0, 256, (128, 128, 3), dtype=np.uint8)
            self._impl.init(probe, (48, 48, 32, 32))
            self._impl.update(probe)
        except cv2.error as exc:
            raise TrackerError(f"nano: {backbone} and {head} do not work as the NanoTrack backbone and head "
                               f"(swapped, or not NanoTrack models?): {_cv2_reason(exc)}") from None
        finally:
            cv2.utils.logging.setLogLevel(log_level)
        self._box: Optional[BoxXYWH] = None

    def initialize(self, frame: np.ndarray, box_xywh: Sequence[float]) -> None:
        frame = validate_frame(frame)
        x, y, w, h = validate_box(box_xywh, frame.shape, "init box")
        rect = (int(round(x)), int(round(y)), max(1, int(round(w))), max(1, int(round(h))))
        try:
            self._impl.init(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), rect)
        except cv2.error as exc:
            self._box = None
            raise TrackerInputError(f"nano: cannot start on init box {(x, y, w, h)} in a "
                                    f"{frame.shape[1]}x{frame.shape[0]} frame: {_cv2_reason(exc)}") from None
        self._box = (x, y, w, h)

    def track(self, frame: np.ndarray, prior_box: Optional[Sequence[float]] = None) -> TrackResult:
        self._require_initialized(self._box is not None)
        t0 = time.perf_counter()
        frame = validate_frame(frame)
        if prior_box is not None:
            validate_box(prior_box, frame.shape, "prior_box")
        bgr = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
        t1 = time.perf_counter()
        try:
            ok, rect = self._impl.update(bgr)
        except cv2.error as exc:
            raise TrackerInputError(f"nano: update failed on a {frame.shape[1]}x{frame.shape[0]} frame: "
                                    f"{_cv2_reason(exc)}") from None
        score = float(np.clip(self._impl.getTrackingScore(), 0.0, 1.0))
        t2 = time.perf_counter()
        if ok:
            self._box = tuple(float(v) for v in rect)  # type: ignore[assignment]
        else:
            score = 0.0
        t3 = time.perf_counter()
        return TrackResult(box_xywh=self._box, score=score,  # type: ignore[arg-type]
                           latency_ms={"preprocess": (t1 - t0) * 1e3, "network": (t2 - t1) * 1e3,
                                       "postprocess": (t3 - t2) * 1e3, "total": (t3 - t0) * 1e3})
