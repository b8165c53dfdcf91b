"""Reader for UAV123 and UAV123@10fps as distributed::

    <root>/data_seq/UAV123/<folder>/000001.jpg ...        (UAV123_10fps for the 10 fps set)
    <root>/anno/UAV123/<name>.txt                         one x,y,w,h line per frame of start..end
    <root>/anno/UAV123/att/<name>.txt                     optional: 12 attribute flags

Sequences and their frame ranges come from the official configuration (:mod:`sim_replay.datasets.uav123_table`).
A ``root`` that already is the ``UAV123`` / ``UAV123_10fps`` folder of the archive is accepted too.
"""
from __future__ import annotations

from functools import partial
from pathlib import Path

from sim_replay.datasets.annotations import check_count, read_attribute_flags, read_box_file
from sim_replay.datasets.errors import DatasetError
from sim_replay.datasets.files import require_dir, require_files
from sim_replay.datasets.registry_types import SequenceEntry
from sim_replay.datasets.sequence import ImageFileSequence, sanitize_boxes
from sim_replay.datasets.uav123_table import (UAV123_10FPS_SEQUENCES, UAV123_ATTRIBUTES, UAV123_SEQUENCES,
                                              SubSequence)


def _build(root: Path, set_name: str, fps: float, sub: SubSequence) -> ImageFileSequence:
    anno_dir = root / "anno" / set_name
    anno = anno_dir / f"{sub.name}.txt"
    raw = read_box_file(anno, sub.name)
    check_count(sub.name, "annotation file", anno, len(raw), sub.num_frames)
    folder = root / "data_seq" / set_name / sub.folder
    if not folder.is_dir():
        raise DatasetError(f"sequence {sub.name}: frame folder {folder} not found", sub.name)
    paths = [folder / f"{i:06d}.jpg" for i in range(sub.start_frame, sub.end_frame + 1)]
    require_files(paths, sub.name)
    gt, valid = sanitize_boxes(raw)
    att_file = anno_dir / "att" / f"{sub.name}.txt"
    attributes = read_attribute_flags(att_file, UAV123_ATTRIBUTES, sub.name) if att_file.is_file() else None
    return ImageFileSequence(sub.name, paths, gt, valid, attributes, fps=fps)


def _entries(root: Path, set_name: str, fps: float, table: tuple[SubSequence, ...]) -> list[SequenceEntry]:
    require_dir(root, f"{set_name} dataset")
    # Accept the folder holding data_seq/ and anno/, or the archive folder one level above it.
    for candidate in (root, root / set_name, root / "UAV123"):
        if (candidate / "data_seq" / set_name).is_dir() and (candidate / "anno" / set_name).is_dir():
            root = candidate
            break
    else:
        raise DatasetError(f"{set_name} dataset: {root / 'data_seq' / set_name} or {root / 'anno' / set_name} not "
                           f"found (expected <root>/data_seq/{set_name}/<folder>/000001.jpg and "
                           f"<root>/anno/{set_name}/<sequence>.txt)")
    return [SequenceEntry(s.name, partial(_build, root, set_name, fps, s)) for s in table]


def read_uav123(root: Path) -> list[SequenceEntry]:
    """The 123 sequences of UAV123 (30 fps) under ``root``."""
    return _entries(root, "UAV123", 30.0, UAV123_SEQUENCES)


def read_uav123_10fps(root: Path) -> list[SequenceEntry]:
    """The 123 sequences of UAV123@10fps under ``root``."""
    return _entries(root, "UAV123_10fps", 10.0, UAV123_10FPS_SEQUENCES)
