"""Mapping the network's box back to the frame, exactly as the official tracker does."""
from __future__ import annotations

from tracker.interface import BoxXYWH


def map_box_back(pred_box_cxcywh_px: list[float], prev_state_xywh: BoxXYWH, resize_factor: float,
                 search_size_px: int = 256) -> BoxXYWH:
    """Crop-relative ``[cx, cy, w, h]`` (frame pixels, relative to the crop origin) -> frame ``[x, y, w, h]``.

    Uses the *unrounded* crop origin ``centre(prev_state) - 0.5 * search_size / resize_factor`` although the
    crop was cut at the rounded one (an official quirk kept for equivalence: up to 0.5 px offset).
    """
    cx_prev = prev_state_xywh[0] + 0.5 * prev_state_xywh[2]
    cy_prev = prev_state_xywh[1] + 0.5 * prev_state_xywh[3]
    cx, cy, w, h = pred_box_cxcywh_px
    half_side = 0.5 * search_size_px / resize_factor
    cx_real = cx + (cx_prev - half_side)
    cy_real = cy + (cy_prev - half_side)
    return (cx_real - 0.5 * w, cy_real - 0.5 * h, w, h)


def clip_box(box_xywh: BoxXYWH, height: int, width: int, margin: float = 10) -> BoxXYWH:
    """Official ``clip_box``: keep the box inside the frame with at least ``margin`` pixels of it visible and a
    minimum size of ``margin`` pixels."""
    x1, y1, w, h = box_xywh
    x2, y2 = x1 + w, y1 + h
    x1 = min(max(0, x1), width - margin)
    x2 = min(max(margin, x2), width)
    y1 = min(max(0, y1), height - margin)
    y2 = min(max(margin, y2), height)
    w = max(margin, x2 - x1)
    h = max(margin, y2 - y1)
    return (x1, y1, w, h)
