"""A short procedural test clip with ground truth (used by the tests and as a domain-shift check of the
weights; ``sglafollow track --demo`` uses the synthetic aerial camera instead).

An aerial-looking scene: a multi-scale procedural ground texture seen by a slowly panning camera, and one
textured vehicle-like target that drives a smooth curve and changes apparent size. The ground-truth boxes
(x, y, w, h in pixels) are returned so the demo can report how well the tracker did.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.annotate import write_video
from common.errors import UserError


@dataclass(frozen=True)
class DemoClip:
    """``video_path`` (MP4, mp4v), ``gt_boxes`` (N, 4) pixels, ``fps``, ``init_box`` = ``gt_boxes[0]``."""

    video_path: Path
    gt_boxes: np.ndarray
    fps: float

    @property
    def init_box(self) -> tuple[float, float, float, float]:
        return tuple(float(v) for v in self.gt_boxes[0])


def _ground_texture(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Coloured multi-octave noise (fields, roads-like stripes), uint8 RGB."""
    acc = np.zeros((height, width), np.float32)
    for octave, weight in ((8, 1.0), (32, 0.5), (128, 0.25)):
        small = rng.random((max(2, height // (256 // octave)), max(2, width // (256 // octave)))).astype(np.float32)
        acc += weight * cv2.resize(small, (width, height), interpolation=cv2.INTER_CUBIC)
    acc = (acc - acc.min()) / (np.ptp(acc) + 1e-6)
    green = np.stack([0.35 + 0.25 * acc, 0.45 + 0.3 * acc, 0.25 + 0.15 * acc], axis=-1)
    img = (green * 255).astype(np.uint8)
    for k in range(6):  # a few straight "roads"
        y = int(rng.integers(0, height))
        cv2.line(img, (0, y), (width - 1, int(np.clip(y + rng.integers(-200, 200), 0, height - 1))),
                 (150, 145, 140), int(rng.integers(6, 14)))
    return img


def _target_sprite(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    sprite = np.zeros((h, w, 3), np.uint8)
    sprite[:] = (200, 40, 40)
    cv2.rectangle(sprite, (w // 5, h // 5), (4 * w // 5, 4 * h // 5), (240, 220, 60), -1)
    cv2.line(sprite, (0, h // 2), (w - 1, h // 2), (30, 30, 30), max(1, h // 10))
    noise = rng.integers(-20, 20, sprite.shape)
    return np.clip(sprite.astype(int) + noise, 0, 255).astype(np.uint8)


def generate_demo_clip(path: str | Path, num_frames: int = 90, size: tuple[int, int] = (360, 640),
                       fps: float = 30.0, seed: int = 7) -> DemoClip:
    """Render the demo clip to ``path`` (created with its parent folders) and return it with ground truth."""
    if num_frames < 2:
        raise UserError(f"demo clip needs at least 2 frames, got {num_frames}")
    rng = np.random.default_rng(seed)
    H, W = size
    world = _ground_texture(rng, H + 200, W + 400)
    sprite = _target_sprite(rng, 40, 64)
    frames, boxes = [], []
    for i in range(num_frames):
        t = i / (num_frames - 1)
        pan_x, pan_y = int(300 * t), int(80 * np.sin(np.pi * t))
        frame = world[pan_y:pan_y + H, pan_x:pan_x + W].copy()
        scale = 1.0 + 0.4 * np.sin(np.pi * t)
        tw, th = int(round(64 * scale)), int(round(40 * scale))
        cx = W * (0.25 + 0.5 * t) + 40 * np.sin(4 * np.pi * t)
        cy = H * (0.5 + 0.2 * np.sin(2 * np.pi * t))
        x0, y0 = int(round(cx - tw / 2)), int(round(cy - th / 2))
        frame[y0:y0 + th, x0:x0 + tw] = cv2.resize(sprite, (tw, th), interpolation=cv2.INTER_LINEAR)
        boxes.append((x0, y0, tw, th))
        frames.append(frame)
    return DemoClip(video_path=write_video(path, frames, fps), gt_boxes=np.asarray(boxes, np.float64), fps=fps)
