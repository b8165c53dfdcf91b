"""Crop, resize and normalisation exactly as the official SGLATrack tracker does them.

Coordinates: image pixels, x to the right, y down; boxes ``[x, y, w, h]`` = top-left corner + size.
Images: H x W x 3 ``uint8`` RGB.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class Crop:
    """A square crop around a box, resized to ``out_size`` pixels.

    Attributes:
        image: out_size x out_size x 3 uint8 RGB.
        crop_size_px: side of the square cut from the frame (before resizing), in frame pixels.
        origin_xy: integer top-left corner of the cut in frame pixels (may be negative / beyond the frame:
            the outside part is zero padding).
        resize_factor: ``out_size / crop_size_px`` (crop pixels per frame pixel).
    """

    image: np.ndarray
    crop_size_px: int
    origin_xy: tuple[int, int]
    resize_factor: float


def crop_size(box_xywh: tuple[float, float, float, float], factor: float) -> int:
    """``ceil(sqrt(w*h) * factor)`` in float64, as the official ``sample_target``; raises if < 1."""
    _, _, w, h = box_xywh
    size = math.ceil(math.sqrt(w * h) * factor)
    if size < 1:
        raise ValueError(f"box {tuple(box_xywh)} is too small to crop (crop side {size} px)")
    return size


class CropBuffer:
    """A reusable ``size`` x ``size`` x 3 uint8 output for :func:`sample_target` (no per-frame allocation).

    A crop written into it is overwritten by the next one: use it where one crop is consumed at a time.
    """

    def __init__(self, size: int) -> None:
        self.size = int(size)
        self.image = np.empty((self.size, self.size, 3), dtype=np.uint8)


def sample_target(
    image: np.ndarray, box_xywh: tuple[float, float, float, float], factor: float, out_size: int,
    out: CropBuffer | None = None,
) -> Crop:
    """Cut a ``factor``-times context square centred on ``box_xywh``, zero-padded, resized to ``out_size``.

    Copies the official arithmetic: Python ``round`` (ties to even) for the origin, the ``+1`` in the
    right/bottom padding (the last image column/row is not used when the crop reaches the border), constant
    zero padding and ``cv2.resize`` INTER_LINEAR on uint8. Unlike the official code, a crop that does not
    overlap the image at all yields an all-black crop instead of an exception.

    Faster than the official code, with identical pixels: a crop inside the frame is resized straight from a
    view of the frame (no padded copy), and ``out`` (a :class:`CropBuffer` of ``out_size``) receives the
    resized pixels without a new allocation.
    """
    x, y, w, h = (float(v) for v in box_xywh)
    sz = crop_size((x, y, w, h), factor)
    x1 = round(x + 0.5 * w - sz * 0.5)
    y1 = round(y + 0.5 * h - sz * 0.5)
    x2, y2 = x1 + sz, y1 + sz
    H, W = image.shape[:2]
    x1_pad, y1_pad = max(0, -x1), max(0, -y1)
    x2_pad, y2_pad = max(x2 - W + 1, 0), max(y2 - H + 1, 0)
    ys, ye = y1 + y1_pad, y2 - y2_pad
    xs, xe = x1 + x1_pad, x2 - x2_pad
    if ye <= ys or xe <= xs:
        padded = np.zeros((sz, sz, 3), dtype=np.uint8)
    elif x1_pad or y1_pad or x2_pad or y2_pad:
        padded = cv2.copyMakeBorder(image[ys:ye, xs:xe], y1_pad, y2_pad, x1_pad, x2_pad, cv2.BORDER_CONSTANT)
    else:
        padded = image[ys:ye, xs:xe]
    if out is not None and out.size != out_size:
        raise ValueError(f"crop buffer is {out.size} px, the crop is {out_size} px")
    resized = cv2.resize(padded, (out_size, out_size), dst=None if out is None else out.image)
    return Crop(image=resized, crop_size_px=sz, origin_xy=(x1, y1), resize_factor=out_size / sz)


class Normalizer:
    """uint8 RGB crop -> float32 NCHW tensor ``(pixel / 255 - mean) / std`` (ImageNet statistics).

    Computed in float32 in exactly the official order so results are bit-identical.
    """

    def __init__(self, device: torch.device | str = "cpu") -> None:
        self.device = torch.device(device)
        self.mean = torch.tensor(IMAGENET_MEAN, device=self.device).view(1, 3, 1, 1)
        self.std = torch.tensor(IMAGENET_STD, device=self.device).view(1, 3, 1, 1)

    def __call__(self, crop_rgb: np.ndarray) -> torch.Tensor:
        t = torch.from_numpy(np.ascontiguousarray(crop_rgb)).to(self.device).float().permute(2, 0, 1).unsqueeze(0)
        return ((t / 255.0) - self.mean) / self.std


def hann_window(size: int = 16, device: torch.device | str = "cpu") -> torch.Tensor:
    """Official cosine window (1, 1, size, size): outer product of ``0.5 (1 - cos(2 pi k / (size+1)))``,
    k = 1..size, float32."""
    k = torch.arange(1, size + 1, device=device).float()
    h = 0.5 * (1 - torch.cos((2 * math.pi / (size + 1)) * k))
    return h.reshape(1, 1, -1, 1) * h.reshape(1, 1, 1, -1)
