"""Builders of tiny datasets in each distribution layout, with real JPEG files written by OpenCV.

Frame ``k`` (1-based file number) of every generated sequence is a textured background with a bright square
whose grey level encodes ``k`` in the top-left pixel block (so tests can check which file a frame came from).
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

import cv2
import numpy as np

W, H = 64, 48


def frame_image(k: int, box: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """BGR image for file number ``k``: noise texture, a textured square at ``box``, marker block = k % 250."""
    rng = np.random.default_rng(1234)
    img = rng.integers(0, 90, size=(H, W, 3), dtype=np.uint8)
    if box is not None:
        x, y, w, h = (int(round(v)) for v in box)
        patch = np.random.default_rng(99).integers(150, 255, size=(max(h, 1), max(w, 1), 3), dtype=np.uint8)
        y0, x0 = max(y, 0), max(x, 0)
        y1, x1 = min(y + h, H), min(x + w, W)
        if y1 > y0 and x1 > x0:
            img[y0:y1, x0:x1] = patch[y0 - y:y1 - y, x0 - x:x1 - x]
    img[0:8, 0:8] = (k % 250, 0, 255)  # B = marker, R = 255 (checks BGR -> RGB)
    return img


def moving_boxes(n: int, start: tuple[float, float] = (10.0, 12.0), step: tuple[float, float] = (2.0, 1.0),
                 size: tuple[float, float] = (14.0, 12.0)) -> np.ndarray:
    return np.array([[start[0] + step[0] * i, start[1] + step[1] * i, size[0], size[1]] for i in range(n)])


def write_frames(folder: Path, numbers: Iterable[int], pattern: str, boxes: np.ndarray | None = None,
                 first: int | None = None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    numbers = list(numbers)
    first = numbers[0] if first is None else first
    for k in numbers:
        b = None
        if boxes is not None and 0 <= k - first < len(boxes) and np.isfinite(boxes[k - first]).all():
            b = tuple(boxes[k - first])
        cv2.imwrite(str(folder / (pattern % k)), frame_image(k, b))


def write_boxes(path: Path, boxes: np.ndarray, sep: str = ",") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [sep.join("NaN" if not np.isfinite(v) else f"{v:g}" for v in row) for row in boxes]
    path.write_text("\n".join(lines) + "\n")


class Layouts:
    """Each method writes one dataset layout under ``root`` and returns the root."""

    def __init__(self, base: Path) -> None:
        self.base = base

    def _root(self, name: str) -> Path:
        r = self.base / name
        r.mkdir(parents=True, exist_ok=True)
        return r

    def otb_like(self, name: str = "otb", seqs: dict[str, int] | None = None, digits: int = 4,
                 sep: str = ",") -> Path:
        root = self._root(name)
        for seq, n in (seqs or {"Basket": 6, "Car": 5}).items():
            boxes = moving_boxes(n)
            write_frames(root / seq / "img", range(1, n + 1), f"%0{digits}d.jpg", boxes)
            write_boxes(root / seq / "groundtruth_rect.txt", boxes, sep)
        return root

    def paired(self, name: str, frames: str, anno: str, seqs: dict[str, int], image_pattern: str,
               anno_suffix: str = ".txt", sep: str = ",") -> Path:
        root = self._root(name)
        for seq, n in seqs.items():
            boxes = moving_boxes(n)
            write_frames(root / frames / seq, range(1, n + 1), image_pattern, boxes)
            write_boxes(root / anno / f"{seq}{anno_suffix}", boxes, sep)
        return root

    def got10k(self, seqs: dict[str, int] | None = None) -> Path:
        root = self._root("got10k")
        split = root / "val"
        names = []
        for seq, n in (seqs or {"GOT-10k_Val_000001": 5, "GOT-10k_Val_000002": 4}).items():
            boxes = moving_boxes(n)
            write_frames(split / seq, range(1, n + 1), "%08d.jpg", boxes)
            write_boxes(split / seq / "groundtruth.txt", boxes)
            (split / seq / "absence.label").write_text("\n".join(["0"] * n) + "\n")
            (split / seq / "cover.label").write_text("\n".join(["8"] * n) + "\n")
            names.append(seq)
        (split / "list.txt").write_text("\n".join(names) + "\n")
        return root

    def lasot(self, seqs: dict[str, int] | None = None) -> Path:
        root = self._root("lasot")
        for seq, n in (seqs or {"airplane-1": 5, "bird-3": 4}).items():
            d = root / seq.split("-")[0] / seq
            boxes = moving_boxes(n)
            write_frames(d / "img", range(1, n + 1), "%08d.jpg", boxes)
            write_boxes(d / "groundtruth.txt", boxes)
            (d / "full_occlusion.txt").write_text(",".join(["0"] * n) + "\n")
            (d / "out_of_view.txt").write_text(",".join(["0"] * n) + "\n")
        return root

    def uav123(self, set_name: str = "UAV123_10fps", subsequences: dict[str, tuple[str, int, int]] | None = None,
               folder_frames: dict[str, int] | None = None) -> Path:
        """``subsequences``: ``{name: (folder, start, end)}`` as in the official table; frames 1..folder_frames."""
        root = self._root(set_name.lower())
        subsequences = subsequences or {"uav6": ("uav6", 1, 37)}
        folder_frames = folder_frames or {f: e for f, _, e in subsequences.values()}
        for folder, n in folder_frames.items():
            write_frames(root / "data_seq" / set_name / folder, range(1, n + 1), "%06d.jpg")
        for seq, (folder, s, e) in subsequences.items():
            write_boxes(root / "anno" / set_name / f"{seq}.txt", moving_boxes(e - s + 1, step=(0.5, 0.25)))
        return root
