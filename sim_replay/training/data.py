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
    from common.errors import UserError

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
    from common.errors import UserError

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


YOLO_IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")


def _image_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` of an image file from its header (Pillow reads no pixels for this)."""
    from PIL import Image

    with Image.open(path) as im:
        return im.size


def read_yolo_boxes(root: Path, min_area_px: float = 64.0) -> list[tuple[Path, np.ndarray]]:
    """Every image of a YOLO-style folder with its boxes in pixels ``(N, 4)`` ``x, y, w, h``.

    Layouts: ``.../images/.../<stem>.<ext>`` with ``.../labels/.../<stem>.txt`` (the Ultralytics layout, at any
    depth under ``root``), or label files beside the images. A label line is ``class cx cy w h`` normalised to the image (0..1);
    boxes smaller than ``min_area_px`` (pixels squared) are left out, images without a label file are skipped.
    A malformed line is an error naming the file and line.
    """
    from common.errors import UserError

    root = Path(root)
    images = sorted(p for p in root.rglob("*") if p.suffix.lower() in YOLO_IMAGE_SUFFIXES and p.is_file())
    if not images:
        raise UserError(f"YOLO root {root}: no images (*.jpg, *.png) found")
    out: list[tuple[Path, np.ndarray]] = []
    for img in images:
        rel = img.relative_to(root)
        # Ultralytics' rule: the label path is the image path with its (last) "images" folder -> "labels".
        candidates = [root / Path(*rel.parts[:i], "labels", *rel.parts[i + 1:]).with_suffix(".txt")
                      for i in reversed(range(len(rel.parts) - 1)) if rel.parts[i] == "images"]
        candidates.append(img.with_suffix(".txt"))
        label = next((c for c in candidates if c.is_file()), None)
        if label is None:
            continue
        try:
            lines = label.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError(f"YOLO label file {label}: unreadable ({exc})") from None
        rows = []
        for n, line in enumerate(lines, 1):
            parts = line.split()
            if not parts:
                continue
            try:
                cx, cy, w, h = (float(v) for v in parts[1:5])
                if len(parts) < 5 or not all(np.isfinite([cx, cy, w, h])) or not (0 < w <= 1 and 0 < h <= 1):
                    raise ValueError
            except ValueError:
                raise UserError(f"YOLO label file {label} line {n}: expected 'class cx cy w h' normalised to 0..1, "
                                f"got {line.strip()!r}") from None
            rows.append((cx, cy, w, h))
        if not rows:
            continue
        iw, ih = _image_size(img)
        b = np.array(rows, np.float64) * np.array([iw, ih, iw, ih])
        boxes = np.stack([b[:, 0] - b[:, 2] / 2, b[:, 1] - b[:, 3] / 2, b[:, 2], b[:, 3]], axis=1)
        boxes = boxes[boxes[:, 2] * boxes[:, 3] >= min_area_px]
        if len(boxes):
            out.append((img, boxes))
    return out


def yolo_videos(root: Path, min_area_px: float = 64.0) -> list[TrainingVideo]:
    """A YOLO-style image set (:func:`read_yolo_boxes`): each box a one-frame video (template and search from
    the same image, as the official training uses COCO)."""
    return [_image_file_video(f"yolo/{img.stem}/{k}", [img], boxes[k:k + 1])
            for img, boxes in read_yolo_boxes(root, min_area_px) for k in range(len(boxes))]


def _read_rgb(path: Path) -> np.ndarray:
    from common.errors import UserError

    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise UserError(f"image {path}: not readable as an image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def copy_paste_videos(objects: Sequence[TrainingVideo], backgrounds: Sequence[Path], count: int, seed: int,
                      frames: int = 40) -> list[TrainingVideo]:
    """``count`` copy-paste videos (:class:`tracker.training.copy_paste.CopyPasteVideo`): real annotated objects
    (a box drawn from ``objects``) moved over real ``backgrounds`` (image files), deterministic for ``seed``."""
    from common.errors import UserError
    from tracker.training.copy_paste import CopyPasteConfig, CopyPasteVideo

    if not objects:
        raise UserError("copy-paste: no annotated objects to paste (the object source is empty)")
    if not backgrounds:
        raise UserError("copy-paste: no background images")
    rng = np.random.default_rng(seed)
    cfg = CopyPasteConfig(frames=frames)
    videos: list[TrainingVideo] = []
    bg_cache: dict[Path, np.ndarray] = {}
    tries = 0
    while len(videos) < count and tries < 20 * count:
        tries += 1
        v = objects[int(rng.integers(len(objects)))]
        i = int(rng.integers(len(v)))
        b = v.box(i)
        if b is None or b[2] < 8 or b[3] < 8:
            continue
        bg_path = backgrounds[int(rng.integers(len(backgrounds)))]
        if bg_path not in bg_cache:
            bg_cache[bg_path] = _read_rgb(bg_path)
        videos.append(CopyPasteVideo(f"copy_paste/{len(videos)}", v.frame(i), b, bg_cache[bg_path],
                                     seed=int(rng.integers(2**31)), config=cfg))
    return videos


def image_files(root: Path) -> list[Path]:
    """Every image file under ``root`` (recursively, sorted)."""
    return sorted(p for p in Path(root).rglob("*") if p.suffix.lower() in YOLO_IMAGE_SUFFIXES and p.is_file())


VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov")


def _read_clip(path: Path, stride: int, max_frames: int, max_width: int) -> list[np.ndarray]:
    """Every ``stride``-th frame (RGB) of a video file or an image folder, at most ``max_frames``, scaled down
    to at most ``max_width`` pixels wide."""
    from common.errors import UserError

    frames: list[np.ndarray] = []

    def keep(bgr: np.ndarray) -> None:
        h, w = bgr.shape[:2]
        if w > max_width:
            bgr = cv2.resize(bgr, (max_width, int(round(h * max_width / w))), interpolation=cv2.INTER_AREA)
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))

    if path.is_dir():
        for i, p in enumerate(image_files(path)):
            if len(frames) >= max_frames:
                break
            if i % stride == 0:
                keep(cv2.imread(str(p), cv2.IMREAD_COLOR))
    else:
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise UserError(f"teacher source {path}: not readable as a video")
        i = 0
        while len(frames) < max_frames:
            ok, bgr = cap.read()
            if not ok:
                break
            if i % stride == 0:
                keep(bgr)
            i += 1
        cap.release()
    if len(frames) < 2:
        raise UserError(f"teacher source {path}: fewer than 2 frames")
    return frames


def _textured_box(frame: np.ndarray, rng: np.random.Generator, min_px: int, max_px: int,
                  tries: int = 30) -> Optional[tuple[float, float, float, float]]:
    """A box around a strong corner with enough texture (grey-level std >= 20) to be worth tracking."""
    grey = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)
    corners = cv2.goodFeaturesToTrack(grey, 200, 0.05, 10)
    if corners is None:
        return None
    h, w = grey.shape
    for _ in range(tries):
        cx, cy = corners[int(rng.integers(len(corners)))].ravel()
        bw = float(rng.uniform(min_px, max_px))
        bh = float(np.clip(bw * np.exp(rng.normal(0, 0.35)), min_px, max_px))
        x, y = cx - bw / 2, cy - bh / 2
        if x < 0 or y < 0 or x + bw > w or y + bh > h:
            continue
        if grey[int(y):int(y + bh), int(x):int(x + bw)].std() >= 20:
            return (float(x), float(y), bw, bh)
    return None


def teacher_videos(sources: Sequence[Path], make_teacher, *, tracks_per_source: int = 4, track_frames: int = 60,
                   frame_stride: int = 1, max_frames: int = 600, min_score: float = 0.5, min_track: int = 10,
                   box_px: tuple[int, int] = (24, 96), max_width: int = 960, seed: int = 0,
                   cache_dir: Optional[Path] = None, progress: bool = True) -> list[TrainingVideo]:
    """Pseudo-labelled tracks of arbitrary objects in real, unannotated footage.

    For each source (a video file or a folder of frames) ``tracks_per_source`` start frames are spread over the
    clip; at each, a textured box around a strong corner is chosen and the teacher tracker (``make_teacher()``,
    any :class:`tracker.interface.Tracker`, e.g. ``nano``) follows it for up to ``track_frames`` frames. A frame
    keeps the teacher's box when its score is at least ``min_score``; the track ends after 3 frames below it or
    when the box leaves the frame; tracks with fewer than ``min_track`` kept boxes are dropped. The boxes are
    cached per source and settings in ``cache_dir`` (JSON), so the teacher runs once.
    """
    from common.errors import UserError

    videos: list[TrainingVideo] = []
    t0 = time.monotonic()
    for n_src, src in enumerate(sources):
        src = Path(src)
        if not src.exists():
            raise UserError(f"teacher source not found: {src}")
        frames = _read_clip(src, frame_stride, max_frames, max_width)
        stat = src.stat()
        key = hashlib.sha1(json.dumps([str(src.resolve()), stat.st_mtime_ns, tracks_per_source, track_frames,
                                       frame_stride, max_frames, min_score, min_track, list(box_px), max_width,
                                       seed]).encode()).hexdigest()[:12]
        cached = cache_dir / f"teacher_{src.stem}_{key}.json" if cache_dir else None
        if cached is not None and cached.is_file():
            tracks = json.loads(cached.read_text(encoding="utf-8"))
        else:
            rng = np.random.default_rng([seed, n_src])
            tracks = []
            starts = np.linspace(0, max(0, len(frames) - min_track), tracks_per_source, dtype=int)
            for start in dict.fromkeys(int(s) for s in starts):
                box = _textured_box(frames[start], rng, *box_px)
                if box is None:
                    continue
                teacher = make_teacher()
                try:
                    teacher.initialize(frames[start], box)
                except Exception:  # noqa: BLE001 - a teacher refusing a box just yields no track
                    continue
                boxes: list[Optional[list[float]]] = [list(box)]
                low = 0
                h, w = frames[start].shape[:2]
                for i in range(start + 1, min(len(frames), start + track_frames)):
                    r = teacher.track(frames[i])
                    x, y, bw, bh = r.box_xywh
                    inside = x >= 0 and y >= 0 and x + bw <= w and y + bh <= h and bw >= 4 and bh >= 4
                    if r.score >= min_score and inside:
                        boxes.append([float(v) for v in r.box_xywh])
                        low = 0
                    else:
                        boxes.append(None)
                        low += 1
                        if low >= 3 or not inside:
                            break
                if sum(b is not None for b in boxes) >= min_track:
                    tracks.append({"start": start, "boxes": boxes})
            if cached is not None:
                cached.parent.mkdir(parents=True, exist_ok=True)
                cached.write_text(json.dumps(tracks), encoding="utf-8")
        for k, tr in enumerate(tracks):
            s = int(tr["start"])
            clip = frames[s:s + len(tr["boxes"])]
            enc = [cv2.imencode(".jpg", cv2.cvtColor(f, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92])[1].tobytes()
                   for f in clip]
            videos.append(InMemoryVideo(f"teacher/{src.stem}/{k}", enc, tr["boxes"]))
        if progress:
            print(f"\rteacher tracks: {n_src + 1}/{len(sources)} sources, {len(videos)} tracks "
                  f"({time.monotonic() - t0:.0f} s)", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    return videos


def teacher_sources(root: Path) -> list[Path]:
    """The clips under ``root``: video files and folders that hold image files (each folder one clip)."""
    root = Path(root)
    clips = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES)
    folders = sorted({p.parent for p in image_files(root)})
    return clips + folders
