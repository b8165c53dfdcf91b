"""Training pairs: template and search crops from one video, jittered and augmented as the official config.

Official ``deit_distilled`` values: template factor 2 at 128 px without jitter; search factor 4 at 256 px with
centre jitter 3 and scale jitter 0.25; template and search frames at most 200 frames apart; joint horizontal
flip (p 0.5) and grey-scale (p 0.05); per-image brightness jitter 0.2; ImageNet normalisation. Optional UAV augmentation of the search crop (low resolution, motion blur,
rotation, large motion; :mod:`tracker.training.augment`), off by default.

Boxes: videos give ``(x, y, w, h)`` in image pixels; the search target box is returned normalised to the
search crop, ``[x, y, w, h]`` in 0..1 (the training ground-truth format of the losses).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Protocol, Sequence

import cv2
import numpy as np
import torch

from tracker.preprocessing import IMAGENET_MEAN, IMAGENET_STD, sample_target
from tracker.training.augment import UAVAugmentConfig, augment_search


class TrainingVideo(Protocol):
    """A video to sample training pairs from: frames H x W x 3 uint8 RGB, boxes in pixels (None = absent)."""

    name: str

    def __len__(self) -> int: ...

    def frame(self, index: int) -> np.ndarray: ...

    def box(self, index: int) -> Optional[tuple[float, float, float, float]]: ...


@dataclass
class WeightedSource:
    """A named dataset (list of videos) and its sampling weight (relative, > 0)."""

    name: str
    videos: Sequence[TrainingVideo]
    weight: float = 1.0


@dataclass(frozen=True)
class SamplingConfig:
    """Pair sampling and augmentation (see module docstring for the official values)."""

    max_interval: int = 200
    template_factor: float = 2.0
    template_size_px: int = 128
    search_factor: float = 4.0
    search_size_px: int = 256
    center_jitter: float = 3.0
    scale_jitter: float = 0.25
    flip_prob: float = 0.5
    gray_prob: float = 0.05
    brightness_jitter: float = 0.2
    max_tries: int = 50
    uav: UAVAugmentConfig = UAVAugmentConfig()


@dataclass
class Batch:
    """A training batch: normalised ``template`` (B,3,128,128), ``search`` (B,3,256,256), and ``boxes``
    (B,4) ``[x, y, w, h]`` normalised to the search crop."""

    template: torch.Tensor
    search: torch.Tensor
    boxes: torch.Tensor


def jittered_box(box: tuple[float, float, float, float], center_jitter: float, scale_jitter: float,
                 rng: np.random.Generator) -> tuple[float, float, float, float]:
    """Official jitter: size ``* exp(N(0,1) * scale_jitter)``; centre moved by up to
    ``sqrt(jittered area) * center_jitter / 2`` in each axis (uniform)."""
    x, y, w, h = box
    size = np.array([w, h]) * np.exp(rng.standard_normal(2) * scale_jitter)
    max_offset = math.sqrt(size[0] * size[1]) * center_jitter
    centre = np.array([x + 0.5 * w, y + 0.5 * h]) + max_offset * (rng.random(2) - 0.5)
    return (float(centre[0] - 0.5 * size[0]), float(centre[1] - 0.5 * size[1]), float(size[0]), float(size[1]))


class PairSampler:
    """Draws augmented template/search pairs from weighted sources; deterministic for a given seed."""

    def __init__(self, sources: Sequence[WeightedSource], config: SamplingConfig = SamplingConfig()) -> None:
        sources = [s for s in sources if len(s.videos) > 0]
        if not sources:
            raise ValueError("no training videos: every data source is empty")
        if any(not (s.weight > 0) for s in sources):
            raise ValueError("data source weights must be > 0")
        self.sources = sources
        w = np.array([s.weight for s in sources], np.float64)
        self.probs = w / w.sum()
        self.cfg = config
        self._mean = np.array(IMAGENET_MEAN, np.float32)
        self._std = np.array(IMAGENET_STD, np.float32)

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One pair: template crop (128,128,3) uint8, search crop (256,256,3) uint8, search box (4,) normalised."""
        c = self.cfg
        for _ in range(c.max_tries):
            src = self.sources[int(rng.choice(len(self.sources), p=self.probs))]
            video = src.videos[int(rng.integers(len(src.videos)))]
            n = len(video)
            t_idx = int(rng.integers(n))
            t_box = video.box(t_idx)
            if t_box is None:
                continue
            lo, hi = max(0, t_idx - c.max_interval), min(n - 1, t_idx + c.max_interval)
            s_idx = int(rng.integers(lo, hi + 1))
            s_box = video.box(s_idx)
            if s_box is None or t_box[2] < 2 or t_box[3] < 2 or s_box[2] < 2 or s_box[3] < 2:
                continue
            t_crop = sample_target(video.frame(t_idx), t_box, c.template_factor, c.template_size_px)
            jitter = c.center_jitter
            if c.uav.large_motion_prob > 0 and rng.random() < c.uav.large_motion_prob:
                jitter = c.uav.large_motion_jitter
            jb = jittered_box(s_box, jitter, c.scale_jitter, rng)
            if jb[2] * jb[3] < 1:
                continue
            s_crop = sample_target(video.frame(s_idx), jb, c.search_factor, c.search_size_px)
            ox, oy = s_crop.origin_xy
            f = s_crop.resize_factor
            box = np.array([(s_box[0] - ox) * f, (s_box[1] - oy) * f, s_box[2] * f, s_box[3] * f]) / c.search_size_px
            cx, cy = box[0] + box[2] / 2, box[1] + box[3] / 2
            if not (0.0 < cx < 1.0 and 0.0 < cy < 1.0):
                continue
            t_img, s_img = t_crop.image, s_crop.image
            if c.uav.active:
                s_img, box = augment_search(s_img, box, c.uav, rng)
                if box[2] * c.search_size_px < 2 or box[3] * c.search_size_px < 2:
                    continue
            if rng.random() < c.gray_prob:
                t_img, s_img = (np.repeat(cv2.cvtColor(i, cv2.COLOR_RGB2GRAY)[..., None], 3, 2) for i in (t_img, s_img))
            if rng.random() < c.flip_prob:
                t_img, s_img = t_img[:, ::-1], s_img[:, ::-1]
                box = np.array([1.0 - box[0] - box[2], box[1], box[2], box[3]])
            return t_img, s_img, box.astype(np.float32)
        raise RuntimeError(f"could not draw a valid training pair in {c.max_tries} tries (boxes absent or tiny?)")

    def _normalise(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        b = 1.0 + (rng.random() * 2 - 1) * self.cfg.brightness_jitter
        x = np.clip(img.astype(np.float32) * b, 0, 255) / 255.0
        return ((x - self._mean) / self._std).transpose(2, 0, 1)

    def batch(self, batch_size: int, seed: Sequence[int]) -> Batch:
        """A batch drawn with ``numpy.random.default_rng(seed)`` (e.g. ``(run_seed, epoch, step)``)."""
        rng = np.random.default_rng(list(seed))
        ts, ss, bs = [], [], []
        for _ in range(batch_size):
            t, s, b = self.sample(rng)
            ts.append(self._normalise(t, rng))
            ss.append(self._normalise(s, rng))
            bs.append(b)
        return Batch(torch.from_numpy(np.stack(ts)), torch.from_numpy(np.stack(ss)), torch.from_numpy(np.stack(bs)))


class InMemoryVideo:
    """A :class:`TrainingVideo` over frames held in memory (raw RGB arrays or encoded JPEG/PNG bytes)."""

    def __init__(self, name: str, frames: Sequence[np.ndarray | bytes], boxes: Sequence[Optional[Sequence[float]]]) -> None:
        if len(frames) != len(boxes):
            raise ValueError(f"video {name}: {len(frames)} frames but {len(boxes)} boxes")
        self.name = name
        self._frames = list(frames)
        self._boxes = [None if b is None or not np.all(np.isfinite(b)) or b[2] <= 0 or b[3] <= 0
                       else tuple(float(v) for v in b) for b in boxes]

    def __len__(self) -> int:
        return len(self._frames)

    def frame(self, index: int) -> np.ndarray:
        f = self._frames[index]
        if isinstance(f, (bytes, bytearray, np.void)):
            bgr = cv2.imdecode(np.frombuffer(bytes(f), np.uint8), cv2.IMREAD_COLOR)
            return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        return f

    def box(self, index: int) -> Optional[tuple[float, float, float, float]]:
        return self._boxes[index]
