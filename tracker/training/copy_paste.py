"""Copy-paste training videos: real object crops moved over real backgrounds.

Scarce real tracking data is stretched by pasting a real annotated object (its box cut from a real image,
with a little of its own surroundings, feathered at the edge) onto another real image, and moving it along a
smooth random path with a slowly changing scale while the background pans (the camera's own motion). Every
frame is made on demand from the video's seed: nothing is stored, and the same seed gives the same frames.

Coordinates: frames H x W x 3 uint8 RGB, boxes ``(x, y, w, h)`` in frame pixels (top-left + size).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import cv2
import numpy as np


@dataclass(frozen=True)
class CopyPasteConfig:
    """Shape of the generated videos.

    Attributes:
        frames: frames per video.
        frame_size_px: (width, height) of the generated frames.
        object_size_px: (min, max) of the pasted object's longer side at frame 0, in frame pixels.
        max_speed_px: largest object speed in frame pixels per frame (10-fps footage moves a lot).
        scale_change: largest relative change of the object's size over the video (0.5 = +-50 %).
        pan_px: largest background pan (camera motion) in frame pixels per frame.
        context: fraction of the box size kept around the object when it is cut out.
    """

    frames: int = 40
    frame_size_px: tuple[int, int] = (640, 360)
    object_size_px: tuple[float, float] = (16.0, 96.0)
    max_speed_px: float = 12.0
    scale_change: float = 0.5
    pan_px: float = 4.0
    context: float = 0.08


class CopyPasteVideo:
    """A :class:`tracker.training.data.TrainingVideo` of one real object pasted on one real background.

    Args:
        name: video name.
        object_image: the image the object comes from (H x W x 3 uint8 RGB).
        object_box: its box ``(x, y, w, h)`` in that image's pixels.
        background: the background image (H x W x 3 uint8 RGB, any size: it is scaled to cover the frame).
        seed: path, scale and pan of this video.
        config: :class:`CopyPasteConfig`.
    """

    def __init__(self, name: str, object_image: np.ndarray, object_box: Sequence[float], background: np.ndarray,
                 seed: int, config: CopyPasteConfig = CopyPasteConfig()) -> None:
        self.name = name
        self.cfg = config
        x, y, w, h = (float(v) for v in object_box)
        if not (w >= 2 and h >= 2):
            raise ValueError(f"copy-paste video {name}: object box {tuple(object_box)} is smaller than 2 px")
        ih, iw = object_image.shape[:2]
        m = config.context
        x1, y1 = int(max(0, math.floor(x - m * w))), int(max(0, math.floor(y - m * h)))
        x2, y2 = int(min(iw, math.ceil(x + w + m * w))), int(min(ih, math.ceil(y + h + m * h)))
        if x2 - x1 < 2 or y2 - y1 < 2:
            raise ValueError(f"copy-paste video {name}: object box {tuple(object_box)} lies outside its image")
        self._patch = np.ascontiguousarray(object_image[y1:y2, x1:x2])
        # The object's own box inside the patch (the rest is context).
        self._inner = (x - x1, y - y1, w, h)
        fw, fh = config.frame_size_px
        rng = np.random.default_rng(seed)
        # Background: scaled to cover the frame plus the pan travel, then panned along a straight line.
        travel = config.pan_px * config.frames
        bh, bw = background.shape[:2]
        s = max((fw + travel) / bw, (fh + travel) / bh, 1e-6)
        self._bg = cv2.resize(background, (int(math.ceil(bw * s)), int(math.ceil(bh * s))), interpolation=cv2.INTER_AREA
                              if s < 1 else cv2.INTER_LINEAR)
        ang = rng.uniform(0, 2 * math.pi)
        pan = rng.uniform(0, config.pan_px)
        self._pan = (pan * math.cos(ang), pan * math.sin(ang))
        n = config.frames - 1
        lo = [max(0.0, -d * n) for d in self._pan]
        hi = [self._bg.shape[1] - fw - max(0.0, self._pan[0] * n), self._bg.shape[0] - fh - max(0.0, self._pan[1] * n)]
        self._bg0 = tuple(rng.uniform(a, max(a, b)) for a, b in zip(lo, hi))
        # Object path: start inside the frame, a velocity that turns slowly, bounce at the borders.
        side0 = rng.uniform(*config.object_size_px)
        self._scale0 = side0 / max(self._patch.shape[:2])
        self._scale_end = self._scale0 * (1 + rng.uniform(-config.scale_change, config.scale_change))
        speed = rng.uniform(0.2, 1.0) * config.max_speed_px
        heading = rng.uniform(0, 2 * math.pi)
        turn = rng.normal(0, 0.08, config.frames)
        pos = np.empty((config.frames, 2))
        p = np.array([rng.uniform(0.2, 0.8) * fw, rng.uniform(0.2, 0.8) * fh])
        for i in range(config.frames):
            pos[i] = p
            heading += turn[i]
            v = speed * np.array([math.cos(heading), math.sin(heading)])
            p = p + v
            for k, lim in ((0, fw), (1, fh)):
                if not 0.1 * lim <= p[k] <= 0.9 * lim:
                    heading = math.pi - heading if k == 0 else -heading
                    p[k] = min(max(p[k], 0.1 * lim), 0.9 * lim)
        self._pos = pos
        self._gain = rng.uniform(0.8, 1.2)

    def __len__(self) -> int:
        return self.cfg.frames

    def _scale(self, index: int) -> float:
        t = index / max(1, self.cfg.frames - 1)
        return self._scale0 + (self._scale_end - self._scale0) * t

    def _placement(self, index: int) -> tuple[int, int, int, int]:
        s = self._scale(index)
        ph, pw = self._patch.shape[:2]
        w, h = max(2, int(round(pw * s))), max(2, int(round(ph * s)))
        cx, cy = self._pos[index]
        return int(round(cx - w / 2)), int(round(cy - h / 2)), w, h

    def frame(self, index: int) -> np.ndarray:
        fw, fh = self.cfg.frame_size_px
        bx = min(max(int(round(self._bg0[0] + self._pan[0] * index)), 0), self._bg.shape[1] - fw)
        by = min(max(int(round(self._bg0[1] + self._pan[1] * index)), 0), self._bg.shape[0] - fh)
        out = self._bg[by:by + fh, bx:bx + fw].astype(np.float32)
        px, py, w, h = self._placement(index)
        patch = cv2.resize(self._patch, (w, h), interpolation=cv2.INTER_AREA if w < self._patch.shape[1]
                           else cv2.INTER_LINEAR).astype(np.float32) * self._gain
        # Feathered alpha: 1 inside, ramping to 0 over the outer context band.
        ramp = max(1, int(round(min(w, h) * self.cfg.context)))
        alpha = np.ones((h, w), np.float32)
        for k in range(ramp):
            a = (k + 1) / (ramp + 1)
            alpha[k, :] = np.minimum(alpha[k, :], a)
            alpha[h - 1 - k, :] = np.minimum(alpha[h - 1 - k, :], a)
            alpha[:, k] = np.minimum(alpha[:, k], a)
            alpha[:, w - 1 - k] = np.minimum(alpha[:, w - 1 - k], a)
        x1, y1, x2, y2 = max(px, 0), max(py, 0), min(px + w, fw), min(py + h, fh)
        if x2 > x1 and y2 > y1:
            a = alpha[y1 - py:y2 - py, x1 - px:x2 - px, None]
            out[y1:y2, x1:x2] = a * patch[y1 - py:y2 - py, x1 - px:x2 - px] + (1 - a) * out[y1:y2, x1:x2]
        return np.clip(out, 0, 255).astype(np.uint8)

    def box(self, index: int) -> Optional[tuple[float, float, float, float]]:
        px, py, w, h = self._placement(index)
        sx, sy = w / self._patch.shape[1], h / self._patch.shape[0]
        ix, iy, iw, ih = self._inner
        x, y, bw, bh = px + ix * sx, py + iy * sy, iw * sx, ih * sy
        fw, fh = self.cfg.frame_size_px
        x1, y1, x2, y2 = max(x, 0.0), max(y, 0.0), min(x + bw, float(fw)), min(y + bh, float(fh))
        if x2 - x1 < 2 or y2 - y1 < 2 or (x2 - x1) * (y2 - y1) < 0.5 * bw * bh:
            return None  # mostly outside the frame
        return (x1, y1, x2 - x1, y2 - y1)
