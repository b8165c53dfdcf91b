"""Box conventions shared with the tracker.

``box_xywh`` = ``(x, y, w, h)``: top-left corner and size in image pixels, image x right, y down.
``box_cxcywh`` = ``(cx, cy, w, h)``: centre and size in image pixels.
"""
from __future__ import annotations

import math
from typing import Sequence

BoxXYWH = tuple[float, float, float, float]


def xywh_to_cxcywh(box_xywh: Sequence[float]) -> BoxXYWH:
    """Top-left + size -> centre + size (pixels)."""
    x, y, w, h = (float(v) for v in box_xywh)
    return x + w / 2.0, y + h / 2.0, w, h


def cxcywh_to_xywh(box_cxcywh: Sequence[float]) -> BoxXYWH:
    """Centre + size -> top-left + size (pixels)."""
    cx, cy, w, h = (float(v) for v in box_cxcywh)
    return cx - w / 2.0, cy - h / 2.0, w, h


def box_problem(box_xywh: Sequence[float] | None) -> str | None:
    """Why ``box_xywh`` is unusable (``None`` when it is fine): wrong length, non-finite, non-positive size."""
    if box_xywh is None:
        return "no box"
    try:
        values = [float(v) for v in box_xywh]
    except (TypeError, ValueError):
        return f"box {box_xywh!r} is not four numbers"
    if len(values) != 4:
        return f"box has {len(values)} values, expected 4 (x, y, w, h)"
    if not all(math.isfinite(v) for v in values):
        return f"box {tuple(values)} is not finite"
    if values[2] <= 0.0 or values[3] <= 0.0:
        return f"box {tuple(values)} has a non-positive size"
    return None
