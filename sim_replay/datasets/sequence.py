"""The :class:`Sequence` and :class:`Dataset` interfaces shared by every dataset reader.

Conventions:
    * frames are H x W x 3 ``numpy.uint8`` arrays in **RGB** order (image files are read lazily with OpenCV and
      converted from BGR);
    * ground-truth boxes are ``(x, y, w, h)`` in **image pixels**, top-left corner + size, frame index 0-based;
    * a frame whose box is absent (target fully occluded / out of view, as flagged by the dataset) or invalid
      (NaN, infinite, zero or negative size) has ``valid[i] == False`` and a row of NaN in ``ground_truth``.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from sim_replay.datasets.errors import DatasetError


def sanitize_boxes(boxes: np.ndarray, absent: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(ground_truth, valid)`` from raw (N, 4) pixel boxes and an optional (N,) absence mask.

    A row is valid when its four values are finite, ``w > 0``, ``h > 0`` and the frame is not flagged absent.
    Invalid rows are replaced by NaN (so no invalid box can be used by mistake).
    """
    gt = np.array(boxes, dtype=np.float64).reshape(-1, 4)
    valid = np.isfinite(gt).all(axis=1)
    with np.errstate(invalid="ignore"):
        valid &= (gt[:, 2] > 0) & (gt[:, 3] > 0)
    if absent is not None:
        valid &= ~np.asarray(absent, dtype=bool).reshape(-1)
    gt[~valid] = np.nan
    return gt, valid


class Sequence(ABC):
    """One annotated video of a dataset.

    Subclasses provide :meth:`frame`. Attributes:
        name: sequence name, unique in its dataset (also the result file's base name, ``<name>.txt``).
        ground_truth: (N, 4) float64 ``(x, y, w, h)`` pixel boxes, NaN rows where ``valid`` is False.
        valid: (N,) bool, True where the frame has a usable ground-truth box.
        frame_paths: list of the N image files, or ``None`` for in-memory sequences.
        attributes: optional ``{attribute name: present}`` (e.g. UAV123's ``"Full Occlusion"``), ``None`` if the
            dataset has no attribute annotation for this sequence.
        fps: nominal frame rate in frames per second (information only; evaluation does not use it).
    """

    def __init__(self, name: str, ground_truth: np.ndarray, valid: np.ndarray,
                 frame_paths: Optional[list[Path]] = None, attributes: Optional[dict[str, bool]] = None,
                 fps: float = 30.0) -> None:
        gt = np.asarray(ground_truth, dtype=np.float64)
        valid = np.asarray(valid, dtype=bool)
        if gt.ndim != 2 or gt.shape[1] != 4 or valid.shape != (gt.shape[0],):
            raise DatasetError(f"sequence {name}: ground truth must be (N, 4) with an (N,) valid mask, got "
                               f"{gt.shape} and {valid.shape}", name)
        if frame_paths is not None and len(frame_paths) != gt.shape[0]:
            raise DatasetError(f"sequence {name}: {len(frame_paths)} frames but {gt.shape[0]} ground-truth boxes",
                               name)
        if gt.shape[0] == 0:
            raise DatasetError(f"sequence {name}: no frames", name)
        if not valid[0]:
            raise DatasetError(f"sequence {name}: the first frame has no valid ground-truth box "
                               f"({gt[0].tolist()}), so a tracker cannot be initialised", name)
        self.name = name
        self.ground_truth = gt
        self.valid = valid
        self.frame_paths = frame_paths
        self.attributes = attributes
        self.fps = float(fps)

    @property
    def num_frames(self) -> int:
        """Number of frames N."""
        return int(self.ground_truth.shape[0])

    def __len__(self) -> int:
        return self.num_frames

    @property
    def init_box(self) -> tuple[float, float, float, float]:
        """Ground-truth box of frame 0 (pixels, top-left + size): the box a tracker is initialised with."""
        return tuple(float(v) for v in self.ground_truth[0])  # type: ignore[return-value]

    @abstractmethod
    def frame(self, index: int) -> np.ndarray:
        """Frame ``index`` (0-based) as an H x W x 3 uint8 RGB array."""

    def _check_index(self, index: int) -> int:
        if not 0 <= index < self.num_frames:
            raise IndexError(f"sequence {self.name}: frame index {index} outside 0..{self.num_frames - 1}")
        return int(index)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {self.num_frames} frames)"


class ImageFileSequence(Sequence):
    """A sequence stored as one image file per frame; frames are read on demand (no caching)."""

    def __init__(self, name: str, frame_paths: list[Path], ground_truth: np.ndarray, valid: np.ndarray,
                 attributes: Optional[dict[str, bool]] = None, fps: float = 30.0) -> None:
        super().__init__(name, ground_truth, valid, list(frame_paths), attributes, fps)

    def frame(self, index: int) -> np.ndarray:
        path = self.frame_paths[self._check_index(index)]  # type: ignore[index]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DatasetError(f"sequence {self.name}: cannot read image {path} (frame {index}: missing, empty or "
                               "not an image OpenCV can decode)", self.name)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


class InMemorySequence(Sequence):
    """A sequence whose frames are already in memory (e.g. rendered synthetic scenes); ``frame_paths`` is None."""

    def __init__(self, name: str, frames: list[np.ndarray] | np.ndarray, ground_truth: np.ndarray,
                 valid: Optional[np.ndarray] = None, attributes: Optional[dict[str, bool]] = None,
                 fps: float = 30.0) -> None:
        if valid is None:
            ground_truth, valid = sanitize_boxes(ground_truth)
        super().__init__(name, ground_truth, valid, None, attributes, fps)
        if len(frames) != self.num_frames:
            raise DatasetError(f"sequence {name}: {len(frames)} frames but {self.num_frames} ground-truth boxes", name)
        self._frames = frames

    def frame(self, index: int) -> np.ndarray:
        img = np.asarray(self._frames[self._check_index(index)])
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise DatasetError(f"sequence {self.name}: frame {index} is not H x W x 3 uint8 RGB "
                               f"(dtype {img.dtype}, shape {img.shape})", self.name)
        return img


@dataclass
class Dataset:
    """A loaded dataset.

    Attributes:
        format: format name (``uav123``, ``dtb70``, ... see :data:`sim_replay.datasets.FORMATS`).
        root: folder it was read from (``None`` for generated datasets).
        sequences: the sequences, in the dataset's order.
        skipped: ``(sequence name, reason)`` of malformed sequences left out with ``skip_bad=True``.
    """

    format: str
    root: Optional[Path]
    sequences: list[Sequence]
    skipped: list[tuple[str, str]] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.format

    @property
    def attribute_names(self) -> list[str]:
        """Attribute names found in the sequences, in first-seen order (empty if the dataset has none)."""
        names: list[str] = []
        for s in self.sequences:
            for a in (s.attributes or {}):
                if a not in names:
                    names.append(a)
        return names

    def __len__(self) -> int:
        return len(self.sequences)

    def __iter__(self):
        return iter(self.sequences)

    def get(self, name: str) -> Sequence:
        for s in self.sequences:
            if s.name == name:
                return s
        raise KeyError(name)

