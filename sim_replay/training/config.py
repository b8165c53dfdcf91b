"""The ``sglafollow train`` configuration file: training options, data sources with weights, validation.

```toml
[train]                       # tracker.training.trainer.TrainConfig
epochs = 12
samples_per_epoch = 1600
batch_size = 16
amp = "bf16"                  # off | bf16 | fp16 (CUDA)
similarity_target = "paper"   # official | paper
[train.optim]                 # lr, backbone_multiplier, weight_decay, lr_drop_epoch, lr_drop_factor, grad_clip_norm
lr_drop_epoch = 10
[train.sampling]              # max_interval, factors, sizes, jitter, flip/gray/brightness

[[data]]
format = "synthetic"          # synthetic | got10k | lasot | otb | uav123 | ... | trackingnet | coco | yolo | copy_paste
weight = 1.0
scenes = 160                  # synthetic: random scenes with seeds first_seed .. first_seed + scenes - 1
[[data]]
format = "got10k"
root = "/data/GOT-10k/train"
weight = 1.0

[selection_fit]               # train --fit-selection: tracker.training.selection.SelectionFitConfig
target = "similarity"         # similarity (paper) | accuracy
pairs = 512

[validation]
scenes = 12                   # held-out random scenes (seeds from 2000) for the held-out pair IoU
sequences = ["straight_road", "turns", "occlusion_trees"]   # built-in scenarios: tracking AUC per epoch
sequence_seed = 500
sequence_frames = 120
```

Every problem (unknown key, bad value, missing data folder) is reported, naming file and key, before any
work starts.
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from common.errors import UserError
from common.strict_config import build_dataclass, raise_problems, read_config_file
from tracker.training.selection import SelectionFitConfig
from tracker.training.trainer import TrainConfig

#: Sequence layouts read through the benchmark readers (:data:`sim_replay.datasets.FORMATS`, less synthetic).
SEQUENCE_FORMATS = ("got10k", "lasot", "otb", "uav123", "uav123_10fps", "dtb70", "uavdt", "uavtrack112",
                    "uavtrack112_l", "visdrone")
DATA_FORMATS = ("synthetic", *SEQUENCE_FORMATS, "trackingnet", "coco", "yolo", "copy_paste", "teacher")


@dataclass
class DataSpec:
    """One training data source.

    ``root`` for the dataset formats (a sequence layout, ``trackingnet``, ``coco``, ``yolo``); ``scenes``,
    ``first_seed``, ``frames_per_scene``, ``frame_stride`` for ``synthetic`` (seeds >= 1000 by convention);
    ``copy_paste``: ``videos`` videos of ``frames_per_scene`` frames, objects from ``root`` read as
    ``objects_format`` (``yolo`` or a sequence layout), pasted on the images under ``backgrounds``, seed
    ``first_seed``; ``teacher``: clips under ``root`` (videos or image folders) pseudo-labelled by the tracker
    ``teacher`` (``nano`` needs ``teacher_models``), ``tracks_per_source`` tracks of up to ``frames_per_scene``
    frames each, kept where the teacher's score is at least ``teacher_min_score``.
    """

    format: str
    weight: float = 1.0
    root: Optional[str] = None
    scenes: int = 160
    first_seed: int = 1000
    frames_per_scene: int = 30
    frame_stride: int = 4
    coco_split: str = "train2017"
    min_area_px: float = 64.0
    objects_format: str = "yolo"
    backgrounds: Optional[str] = None
    videos: int = 200
    teacher: str = "nano"
    teacher_models: Optional[str] = None
    teacher_min_score: float = 0.5
    tracks_per_source: int = 4


@dataclass
class ValidationSpec:
    """Held-out data: ``scenes`` random scenes (seeds ``first_seed``..) for pair IoU; built-in scenario
    ``sequences`` rendered with ``sequence_seed`` (``sequence_frames`` frames) for a tracking AUC per epoch."""

    scenes: int = 12
    first_seed: int = 2000
    sequences: list[str] = field(default_factory=lambda: ["straight_road", "turns", "occlusion_trees"])
    sequence_seed: int = 500
    sequence_frames: int = 120


@dataclass
class TrainingFile:
    train: TrainConfig = field(default_factory=TrainConfig)
    data: list[DataSpec] = field(default_factory=lambda: [DataSpec("synthetic")])
    validation: ValidationSpec = field(default_factory=ValidationSpec)
    selection_fit: SelectionFitConfig = field(default_factory=SelectionFitConfig)
    cache_dir: str = "results/training_cache"


def load_training_file(path: Optional[str | Path]) -> TrainingFile:
    """Read and validate a training configuration (``None``: the built-in synthetic-scene setup)."""
    if path is None:
        tf = TrainingFile()
        source = "<built-in defaults>"
    else:
        p = Path(path)
        data = read_config_file(p, "training configuration", UserError)
        errors: list[str] = []
        tf = build_dataclass(TrainingFile, data, "", errors)
        raise_problems(errors, f"training configuration {p}", UserError)
        source = str(p)
    for d in tf.data:  # "~/data/..." in a training file means the user's home, as on the command line
        for key in ("root", "backgrounds", "teacher_models"):
            if getattr(d, key):
                setattr(d, key, str(Path(getattr(d, key)).expanduser()))
    if tf.train.init_checkpoint:
        tf.train.init_checkpoint = str(Path(tf.train.init_checkpoint).expanduser())
    problems = [f"train.{e}" for e in tf.train.problems()] + tf.selection_fit.problems("selection_fit.")
    for i, d in enumerate(tf.data):
        k = f"data[{i}]"
        if d.format not in DATA_FORMATS:
            problems.append(f"{k}.format: unknown {d.format!r} (choose from {', '.join(DATA_FORMATS)})")
        elif d.format != "synthetic":
            if not d.root:
                problems.append(f"{k}.root: required for format {d.format}")
            elif not Path(d.root).is_dir():
                problems.append(f"{k}.root: folder not found: {d.root}")
        if d.format == "copy_paste":
            if d.objects_format not in ("yolo", *SEQUENCE_FORMATS):
                problems.append(f"{k}.objects_format: unknown {d.objects_format!r} (yolo or a sequence layout)")
            if not d.backgrounds:
                problems.append(f"{k}.backgrounds: required for format copy_paste (a folder of images)")
            elif not Path(d.backgrounds).is_dir():
                problems.append(f"{k}.backgrounds: folder not found: {d.backgrounds}")
            if d.videos < 1:
                problems.append(f"{k}.videos: must be >= 1, got {d.videos}")
        if d.format == "teacher":
            if d.teacher == "nano" and not d.teacher_models:
                problems.append(f"{k}.teacher_models: required for teacher nano (the folder of its model files)")
            if not 0 <= d.teacher_min_score <= 1:
                problems.append(f"{k}.teacher_min_score: must be in [0, 1], got {d.teacher_min_score}")
            if d.tracks_per_source < 1:
                problems.append(f"{k}.tracks_per_source: must be >= 1, got {d.tracks_per_source}")
        if not d.min_area_px >= 0:
            problems.append(f"{k}.min_area_px: must be >= 0, got {d.min_area_px}")
        if not d.weight > 0:
            problems.append(f"{k}.weight: must be > 0, got {d.weight}")
        if d.format == "synthetic" and (d.scenes < 1 or d.frames_per_scene < 2 or d.frame_stride < 1):
            problems.append(f"{k}: scenes >= 1, frames_per_scene >= 2 and frame_stride >= 1 are required")
    if not tf.data:
        problems.append("data: at least one [[data]] source is required")
    from sim_replay.synthetic.scenario import builtin_scenarios

    for i, name in enumerate(tf.validation.sequences):
        if name not in builtin_scenarios():
            problems.append(f"validation.sequences[{i}]: unknown built-in scenario {name!r}")
    raise_problems(problems, f"training configuration {source}", UserError)
    return tf


def _teacher_factory(d: DataSpec) -> Callable[[], Any]:
    """A function that builds a fresh teacher tracker (checked once here, so a bad model path fails early)."""
    from tracker.factory import create_tracker

    def make() -> Any:
        return create_tracker(d.teacher, nano_models=d.teacher_models if d.teacher == "nano" else None)

    make()
    return make


def build_sources(tf: TrainingFile, progress: bool = True) -> list[Any]:
    """The weighted training sources (:class:`tracker.training.data.WeightedSource`)."""
    from sim_replay.training.data import (benchmark_videos, coco_videos, copy_paste_videos, image_files,
                                          render_synthetic_videos, teacher_sources, teacher_videos,
                                          trackingnet_videos, yolo_videos)
    from tracker.training.data import WeightedSource

    def annotated(fmt: str, root: str) -> list[Any]:
        if fmt in SEQUENCE_FORMATS:
            return benchmark_videos(fmt, Path(root))
        if fmt == "trackingnet":
            return trackingnet_videos(Path(root))
        if fmt == "coco":
            return coco_videos(Path(root), d.coco_split, d.min_area_px)
        return yolo_videos(Path(root), d.min_area_px)

    sources = []
    for d in tf.data:
        if d.format == "synthetic":
            videos = render_synthetic_videos(range(d.first_seed, d.first_seed + d.scenes), d.frames_per_scene,
                                             d.frame_stride, Path(tf.cache_dir), progress=progress)
        elif d.format == "teacher":
            videos = teacher_videos(teacher_sources(Path(d.root)), _teacher_factory(d),
                                    tracks_per_source=d.tracks_per_source, track_frames=d.frames_per_scene,
                                    min_score=d.teacher_min_score, seed=d.first_seed, cache_dir=Path(tf.cache_dir),
                                    progress=progress)
        elif d.format == "copy_paste":
            videos = copy_paste_videos(annotated(d.objects_format, d.root), image_files(Path(d.backgrounds)),
                                       d.videos, d.first_seed, d.frames_per_scene)
        else:
            videos = annotated(d.format, d.root)
        if progress:
            print(f"data {d.format} ({d.root or d.scenes}): {len(videos)} videos, weight {d.weight}", file=sys.stderr)
        sources.append(WeightedSource(f"{d.format}", videos, d.weight))
    return sources


def build_validation(tf: TrainingFile, progress: bool = True) -> tuple[Any, Callable[[Any], dict[str, float]]]:
    """Held-out pair sampler and the per-epoch tracking validation (success AUC on built-in scenarios)."""
    from sim_replay.datasets import InMemorySequence
    from sim_replay.evaluation.ope import evaluate_sequence
    from sim_replay.synthetic.open_loop import render_sequence
    from sim_replay.synthetic.scenario import load_scenario
    from sim_replay.training.data import render_synthetic_videos
    from tracker.sglatrack import SGLATrackConfig, SGLATrackTracker
    from tracker.training.data import PairSampler, WeightedSource

    v = tf.validation
    val_videos = render_synthetic_videos(range(v.first_seed, v.first_seed + v.scenes), 30, 4, Path(tf.cache_dir),
                                         progress=progress)
    sampler = PairSampler([WeightedSource("validation", val_videos)], tf.train.sampling)
    seqs = []
    for name in v.sequences:
        sc = dataclasses.replace(load_scenario(name), seed=v.sequence_seed)
        r = render_sequence(sc, num_frames=v.sequence_frames)
        seqs.append(InMemorySequence(name, r.frames, r.gt_boxes, fps=r.fps))

    def validate(model: Any) -> dict[str, float]:
        # The weights change between epochs: the eager backend reads them live (exported graphs would be
        # a stale snapshot and cost a conversion per epoch).
        tracker = SGLATrackTracker(model, SGLATrackConfig(variant=model.cfg.name, backend="eager"))
        aucs = []
        for s in seqs:
            tracker.initialize(s.frame(0), tuple(s.ground_truth[0]))
            pred = [tuple(s.ground_truth[0])] + [tracker.track(s.frame(i)).box_xywh for i in range(1, s.num_frames)]
            aucs.append(evaluate_sequence(np.asarray(pred), s.ground_truth, s.valid).auc)
        model.train()
        return {"val_auc": float(np.mean(aucs))} if aucs else {}

    return sampler, validate
