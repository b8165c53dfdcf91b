"""Ground imagery for the synthetic camera: a map-like texture over the scenario's area.

Real textures shipped by scikit-image (grass, gravel, brick, ...) are tinted and tiled into irregular fields;
roads are drawn under every target path. The texture is a north-up map: column = east, row = south, at
``meters_per_px`` metres per pixel. A mip pyramid is kept so high-altitude views do not alias.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from sim_replay.synthetic.scenario import Scenario

_TINTS = {
    "grass": (0.55, 0.85, 0.40),
    "gravel": (0.85, 0.80, 0.70),
    "brick": (0.85, 0.55, 0.45),
    "moon": (0.75, 0.72, 0.60),
    "camera": (0.70, 0.75, 0.60),
}


_TEXTURE_SCALE = 0.4


@lru_cache(maxsize=None)
def _texture(name: str) -> np.ndarray:
    import skimage.data

    img = getattr(skimage.data, name)()
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_RGB2GRAY)
    # Shrink so that texture features have plausible sizes at 0.1 m/px (stones, tufts ~ 0.2-0.5 m).
    img = cv2.resize(img, None, fx=_TEXTURE_SCALE, fy=_TEXTURE_SCALE, interpolation=cv2.INTER_AREA)
    return img.astype(np.float32) / 255.0


@dataclass
class GroundMap:
    """North-up RGB map of the ground. Pixel ``(col, row)`` centre is at ``east = east_min + (col+0.5)*res``,
    ``north = north_max - (row+0.5)*res`` (metres)."""

    pyramid: list[np.ndarray]
    north_max_m: float
    east_min_m: float
    meters_per_px: float

    def texture_to_ne(self, level: int = 0) -> np.ndarray:
        """3x3 matrix taking homogeneous texture pixel coords of pyramid ``level`` to ``[north, east, 1]``."""
        r = self.meters_per_px * (2**level)
        return np.array([[0.0, -r, self.north_max_m - 0.5 * r], [r, 0.0, self.east_min_m + 0.5 * r], [0, 0, 1.0]])


def build_ground(s: Scenario) -> GroundMap:
    """Render the ground map of a scenario (deterministic from ``s.seed``)."""
    rng = np.random.default_rng(s.seed + 1000)
    pts = np.concatenate([np.asarray(t.waypoints, np.float64) for t in s.targets])
    m = s.ground.margin_m
    n_min, n_max = pts[:, 0].min() - m, pts[:, 0].max() + m
    e_min, e_max = pts[:, 1].min() - m, pts[:, 1].max() + m
    res = s.ground.meters_per_px
    H, W = int(np.ceil((n_max - n_min) / res)), int(np.ceil((e_max - e_min) / res))
    # Fields: a low-frequency label map picks one tinted texture per region.
    labels_small = rng.integers(0, len(s.ground.textures), (max(2, H // 400), max(2, W // 400)))
    labels = cv2.resize(labels_small.astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST)
    warp = cv2.resize(rng.normal(0, 1, (max(2, H // 150), max(2, W // 150))).astype(np.float32), (W, H),
                      interpolation=cv2.INTER_CUBIC)
    img = np.zeros((H, W, 3), np.uint8)
    shade = (0.8 + 0.2 * np.tanh(warp)).astype(np.float32)
    for i, name in enumerate(s.ground.textures):
        mask = labels == i
        if not mask.any():
            continue
        tex = _texture(name)
        reps = (H // tex.shape[0] + 1, W // tex.shape[1] + 1)
        tiled = np.tile(tex, reps)[:H, :W][mask]
        tint = np.array(_TINTS.get(name, (0.8, 0.8, 0.8)), np.float32) * rng.uniform(0.85, 1.1, 3) * 255
        layer = ((0.35 + 0.65 * tiled) * shade[mask])[:, None] * tint[None, :]
        img[mask] = np.clip(layer, 0, 255).astype(np.uint8)
    gm = GroundMap([img], n_max, e_min, res)
    # Roads under the target paths (asphalt with a dashed centre line).
    for t in s.targets:
        px = _to_px(gm, t.path_motion().polyline(step_m=2.0 * res))
        width = max(2, int(round(s.ground.road_width_m / res)))
        cv2.polylines(img, [px], False, (92, 92, 96), width, cv2.LINE_AA)
        cv2.polylines(img, [px], False, (105, 104, 108), max(1, width // 3), cv2.LINE_AA)
        _dashed(img, px, (235, 235, 225), max(1, int(0.15 / res)), int(3 / res))
    pyr = [img]
    while min(pyr[-1].shape[:2]) > 64 and len(pyr) < 8:
        pyr.append(cv2.pyrDown(pyr[-1]))
    gm.pyramid = pyr
    return gm


def _to_px(gm: GroundMap, ne: np.ndarray) -> np.ndarray:
    col = (ne[:, 1] - gm.east_min_m) / gm.meters_per_px
    row = (gm.north_max_m - ne[:, 0]) / gm.meters_per_px
    return np.stack([col, row], axis=1).round().astype(np.int32).reshape(-1, 1, 2)


def _dashed(img: np.ndarray, px: np.ndarray, color: tuple[int, int, int], thickness: int, dash_px: int) -> None:
    p = px.reshape(-1, 2).astype(np.float64)
    for a, b in zip(p[:-1], p[1:]):
        length = float(np.hypot(*(b - a)))
        n = max(1, int(length // (2 * dash_px)))
        for k in range(n):
            s0, s1 = (2 * k) * dash_px / length, min(1.0, (2 * k + 1) * dash_px / length)
            q0, q1 = a + s0 * (b - a), a + s1 * (b - a)
            cv2.line(img, tuple(int(v) for v in q0), tuple(int(v) for v in q1), color, thickness)
