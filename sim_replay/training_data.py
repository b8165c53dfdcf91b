"""Training data for ``sglafollow train``: the synthetic aerial scenes (rendered and cached) and the readers
of the distributed training-set layouts (GOT-10k, LaSOT through the benchmark readers; TrackingNet; COCO
images as one-frame videos), all as :class:`tracker.training.data.TrainingVideo`.
"""
from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np

from sim_replay.datasets.annotations import read_box_file
from sim_replay.datasets.sequence import ImageFileSequence, sanitize_boxes
from tracker.training.data import InMemoryVideo, TrainingVideo


def render_synthetic_videos(seeds: Sequence[int], frames_per_video: int = 40, frame_stride: int = 3,
                            cache_dir: Optional[Path] = None, jpeg_quality: int = 92,
                            progress: bool = True) -> list[TrainingVideo]:
    """Render one open-loop sequence per seed (:func:`random_scenario`), keeping every ``frame_stride``-th
    frame as JPEG bytes in memory; cached in ``cache_dir`` (one ``.npz`` per seed and settings)."""
    from sim_replay.synthetic.open_loop import render_sequence
    from sim_replay.synthetic.random_scenes import random_scenario

    videos: list[TrainingVideo] = []
    t0 = time.monotonic()
    for k, seed in enumerate(seeds):
        key = hashlib.sha1(json.dumps([seed, frames_per_video, frame_stride, jpeg_quality, 1]).encode()).hexdigest()[:12]
        path = cache_dir / f"synthetic_{seed}_{key}.npz" if cache_dir else None
        if path is not None and path.is_file():
            with np.load(path, allow_pickle=False) as z:
                frames = [z[f"f{i}"].tobytes() for i in range(int(z["n"]))]
                boxes = z["boxes"]
        else:
            sc = random_scenario(seed)
            seq = render_sequence(sc, num_frames=frames_per_video * frame_stride, stride=frame_stride)
            frames = [cv2.imencode(".jpg", cv2.cvtColor(f, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])[1].tobytes() for f in seq.frames]
            boxes = seq.gt_boxes
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                np.savez(path, n=len(frames), boxes=boxes,
                         **{f"f{i}": np.frombuffer(b, np.uint8) for i, b in enumerate(frames)})
        videos.append(InMemoryVideo(f"synthetic_{seed}", frames, list(boxes)))
        if progress:
            print(f"\rsynthetic scenes: {k + 1}/{len(seeds)} ({time.monotonic() - t0:.0f} s)", end="",
                  file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    return videos


class _SequenceVideo:
    """A benchmark-reader :class:`sim_replay.datasets.Sequence` seen as a training video."""

    def __init__(self, seq) -> None:
        self._seq = seq
        self.name = seq.name

    def __len__(self) -> int:
        return len(self._seq)

    def frame(self, index: int) -> np.ndarray:
        return self._seq.frame(index)

    def box(self, index: int):
        # The readers' valid mask already means "finite with positive size" (invalid rows are NaN).
        if not self._seq.valid[index]:
            return None
        return tuple(float(v) for v in self._seq.ground_truth[index])


def benchmark_videos(fmt: str, root: Path, skip_bad: bool = False) -> list[TrainingVideo]:
    """GOT-10k / LaSOT (and any other benchmark layout) through the benchmark readers."""
    from sim_replay.datasets import load_dataset

    ds = load_dataset(fmt, root, skip_bad=skip_bad)
    return [_SequenceVideo(s) for s in ds.sequences]


def _image_file_video(name: str, paths: list[Path], boxes: np.ndarray) -> TrainingVideo:
    """Image files (read on demand by the benchmark reader's :class:`ImageFileSequence`) as a training video."""
    gt, valid = sanitize_boxes(boxes)
    return _SequenceVideo(ImageFileSequence(name, paths, gt, valid))


def trackingnet_videos(root: Path) -> list[TrainingVideo]:
    """TrackingNet: ``TRAIN_<k>/frames/<seq>/<i>.jpg`` (0-based) and ``TRAIN_<k>/anno/<seq>.txt`` (x,y,w,h)."""
    from app.errors import UserError

    root = Path(root)
    chunks = sorted(p for p in root.glob("TRAIN_*") if p.is_dir())
    if not chunks:
        raise UserError(f"TrackingNet root {root}: no TRAIN_<k> folders")
    videos: list[TrainingVideo] = []
    for chunk in chunks:
        for anno in sorted((chunk / "anno").glob("*.txt")):
            name = anno.stem
            boxes = read_box_file(anno, name)
            folder = chunk / "frames" / name
            paths = [folder / f"{i}.jpg" for i in range(len(boxes))]
            missing = [p for p in paths if not p.is_file()]
            if missing:
                raise UserError(f"TrackingNet sequence {name}: frame {missing[0]} missing "
                                f"({len(boxes)} annotations in {anno})")
            videos.append(_image_file_video(f"trackingnet/{name}", paths, boxes))
    return videos


def coco_videos(root: Path, split: str = "train2017", min_area_px: float = 64.0) -> list[TrainingVideo]:
    """COCO: ``annotations/instances_<split>.json`` + ``<split>/*.jpg``; each non-crowd object is a one-frame
    video (template and search come from the same image, as in the official training)."""
    from app.errors import UserError

    root = Path(root)
    ann_path = root / "annotations" / f"instances_{split}.json"
    if not ann_path.is_file():
        raise UserError(f"COCO root {root}: annotation file {ann_path} not found")
    try:
        data = json.loads(ann_path.read_text(encoding="utf-8"))
        images = {im["id"]: im["file_name"] for im in data["images"]}
        anns = data["annotations"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise UserError(f"COCO annotation file {ann_path} is malformed: {exc}") from None
    videos: list[TrainingVideo] = []
    for a in anns:
        if a.get("iscrowd") or a.get("area", 0) < min_area_px or a["image_id"] not in images:
            continue
        path = root / split / images[a["image_id"]]
        videos.append(_image_file_video(f"coco/{a['id']}", [path], np.array([a["bbox"]], np.float64)))
    return videos
