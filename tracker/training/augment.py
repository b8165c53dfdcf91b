"""UAV-style augmentation of training search crops (all off by default: the official recipe has none).

What a camera on a drone adds to the official pair augmentation, each drawn per pair with its probability:

* **low resolution** (small, distant targets): the search crop is shrunk by a factor in
  ``[low_res_min_scale, 1)`` and enlarged back (INTER_AREA down, INTER_LINEAR up), so the target carries as few
  pixels as a far-away car does;
* **motion blur** (fast yaw, vibration): a line kernel of ``motion_blur_max_px`` (crop pixels) at a random angle;
* **viewpoint change** (rotation of the camera about its axis, banked turns): the search crop is rotated by up
  to ``rotate_max_deg`` about its centre and the box becomes the axis-aligned hull of the rotated box, shrunk
  towards its centre by ``rotate_box_shrink`` (a rotated rectangle's hull overstates the object's extent);
* **large motion** (10 fps footage, fast targets): with ``large_motion_prob`` the search centre jitter is
  ``large_motion_jitter`` instead of the official 3 (the pair is redrawn when the target leaves the crop).

Coordinates: crops are ``S x S x 3`` uint8 RGB; boxes ``[x, y, w, h]`` normalised to the search crop (0..1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class UAVAugmentConfig:
    """Probabilities (0..1) and strengths of the UAV augmentations (see the module docstring)."""

    low_res_prob: float = 0.0
    low_res_min_scale: float = 0.25
    motion_blur_prob: float = 0.0
    motion_blur_max_px: int = 9
    rotate_prob: float = 0.0
    rotate_max_deg: float = 20.0
    rotate_box_shrink: float = 0.15
    large_motion_prob: float = 0.0
    large_motion_jitter: float = 4.5

    def problems(self, prefix: str = "") -> list[str]:
        """Every invalid value, as ``key: problem``."""
        p = []
        for k in ("low_res_prob", "motion_blur_prob", "rotate_prob", "large_motion_prob"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                p.append(f"{prefix}{k}: must be a probability in [0, 1], got {v!r}")
        if not 0.05 <= self.low_res_min_scale < 1.0:
            p.append(f"{prefix}low_res_min_scale: must be in [0.05, 1), got {self.low_res_min_scale!r}")
        if not 3 <= self.motion_blur_max_px <= 64:
            p.append(f"{prefix}motion_blur_max_px: must be in [3, 64] crop pixels, got {self.motion_blur_max_px!r}")
        if not 0.0 < self.rotate_max_deg <= 90.0:
            p.append(f"{prefix}rotate_max_deg: must be in (0, 90] degrees, got {self.rotate_max_deg!r}")
        if not 0.0 <= self.rotate_box_shrink < 0.5:
            p.append(f"{prefix}rotate_box_shrink: must be in [0, 0.5), got {self.rotate_box_shrink!r}")
        if not 0.0 < self.large_motion_jitter <= 8.0:
            p.append(f"{prefix}large_motion_jitter: must be in (0, 8], got {self.large_motion_jitter!r}")
        return p

    @property
    def active(self) -> bool:
        """True when any crop augmentation can fire (large motion acts on the jitter, not on the crop)."""
        return self.low_res_prob > 0 or self.motion_blur_prob > 0 or self.rotate_prob > 0


def low_resolution(img: np.ndarray, scale: float) -> np.ndarray:
    """Shrink ``img`` by ``scale`` (0..1) and enlarge it back to its size."""
    s = img.shape[0]
    small = max(4, int(round(s * scale)))
    down = cv2.resize(img, (small, small), interpolation=cv2.INTER_AREA)
    return cv2.resize(down, (s, s), interpolation=cv2.INTER_LINEAR)


def motion_blur(img: np.ndarray, length_px: int, angle_rad: float) -> np.ndarray:
    """Blur ``img`` with a normalised line kernel of ``length_px`` pixels at ``angle_rad`` (image axes)."""
    k = max(3, int(length_px) | 1)
    kernel = np.zeros((k, k), np.float32)
    c = k // 2
    dx, dy = math.cos(angle_rad), math.sin(angle_rad)
    for t in np.linspace(-c, c, 2 * k):
        kernel[int(round(c + t * dy)), int(round(c + t * dx))] = 1.0
    kernel /= kernel.sum()
    return cv2.filter2D(img, -1, kernel, borderType=cv2.BORDER_REFLECT)


def rotate(img: np.ndarray, box: np.ndarray, angle_deg: float, shrink: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotate the crop about its centre by ``angle_deg`` (counter-clockwise); return it and the new box
    (hull of the rotated box corners, shrunk by ``shrink`` of its size towards its centre, clipped to 0..1)."""
    s = img.shape[0]
    m = cv2.getRotationMatrix2D((s / 2.0, s / 2.0), angle_deg, 1.0)
    out = cv2.warpAffine(img, m, (s, s), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    x, y, w, h = (box * s).tolist()
    corners = np.array([[x, y, 1], [x + w, y, 1], [x, y + h, 1], [x + w, y + h, 1]], np.float64)
    pts = corners @ m.T
    x1, y1 = pts.min(axis=0)
    x2, y2 = pts.max(axis=0)
    cw, ch = (x2 - x1) * (1 - shrink), (y2 - y1) * (1 - shrink)
    cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
    nb = np.array([cx - cw / 2, cy - ch / 2, cw, ch]) / s
    x1n, y1n = np.clip(nb[:2], 0.0, 1.0)
    x2n, y2n = np.clip(nb[:2] + nb[2:], 0.0, 1.0)
    return out, np.array([x1n, y1n, x2n - x1n, y2n - y1n])


def augment_search(img: np.ndarray, box: np.ndarray, cfg: UAVAugmentConfig,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Apply the crop augmentations of ``cfg`` to one search crop and its normalised box."""
    if cfg.rotate_prob > 0 and rng.random() < cfg.rotate_prob:
        img, box = rotate(img, box, float(rng.uniform(-cfg.rotate_max_deg, cfg.rotate_max_deg)), cfg.rotate_box_shrink)
    if cfg.low_res_prob > 0 and rng.random() < cfg.low_res_prob:
        img = low_resolution(img, float(rng.uniform(cfg.low_res_min_scale, 1.0)))
    if cfg.motion_blur_prob > 0 and rng.random() < cfg.motion_blur_prob:
        img = motion_blur(img, int(rng.integers(3, cfg.motion_blur_max_px + 1)), float(rng.uniform(0, math.pi)))
    return np.ascontiguousarray(img), box
