"""Readers for datasets with one folder per sequence holding its images and its annotation::

    otb:    <root>/<name>/img/0001.jpg ...   <root>/<name>/groundtruth_rect.txt
            (two-target videos: groundtruth_rect.1.txt, groundtruth_rect.2.txt -> sequences <name>-1, <name>-2)
    dtb70:  <root>/<name>/img/00001.jpg ...  <root>/<name>/groundtruth_rect.txt
    got10k: <root>/<name>/00000001.jpg ...   <root>/<name>/groundtruth.txt   (+ absence.label, cover.label)
            (<root> may also be the GOT-10k folder holding val/ or test/ or train/: ``val`` is used)
    lasot:  <root>/<class>/<class>-<n>/img/00000001.jpg ...  groundtruth.txt, full_occlusion.txt, out_of_view.txt
            (<root> may also hold the <class>-<n> folders directly)
"""
from __future__ import annotations

import re
from functools import partial
from pathlib import Path
from typing import Optional

import numpy as np

from sim_replay.datasets.annotations import check_count, read_box_file, read_flags
from sim_replay.datasets.errors import DatasetError
from sim_replay.datasets.files import list_images, require_dir
from sim_replay.datasets.registry_types import SequenceEntry
from sim_replay.datasets.sequence import ImageFileSequence, sanitize_boxes


def _absence(name: str, flag_files: list[tuple[Path, bool]], n: int) -> Optional[np.ndarray]:
    """OR of per-frame absence flags; each ``(file, absent_when_zero)``; missing files are ignored."""
    absent = None
    for path, absent_when_zero in flag_files:
        if not path.is_file():
            continue
        flags = read_flags(path, name)
        check_count(name, "flag file", path, len(flags), n)
        a = (flags == 0) if absent_when_zero else (flags != 0)
        absent = a if absent is None else (absent | a)
    return absent


def _build(name: str, image_dir: Path, anno: Path, flag_files: list[tuple[Path, bool]]) -> ImageFileSequence:
    raw = read_box_file(anno, name)
    paths = list_images(image_dir, name)
    check_count(name, "annotation file", anno, len(raw), len(paths), paths)
    gt, valid = sanitize_boxes(raw, _absence(name, flag_files, len(raw)))
    return ImageFileSequence(name, paths, gt, valid)


def _missing(name: str, message: str):
    def build():
        raise DatasetError(f"sequence {name}: {message}", name)
    return build


def _sequence_dirs(root: Path) -> list[Path]:
    return sorted((p for p in require_dir(root, "dataset").iterdir() if p.is_dir()), key=lambda p: p.name)


def read_otb_like(root: Path, gt_name: str = "groundtruth_rect.txt", image_subdir: str = "img") -> list[SequenceEntry]:
    """Entries for ``<root>/<name>/<image_subdir>/`` + ``<root>/<name>/<gt_name>`` folders."""
    stem, suffix = gt_name.rsplit(".", 1)
    entries = []
    for d in _sequence_dirs(root):
        multi = sorted(d.glob(f"{stem}.*.{suffix}"))
        if (d / gt_name).is_file():
            entries.append(SequenceEntry(d.name, partial(_build, d.name, d / image_subdir, d / gt_name, [])))
        elif multi:
            for anno in multi:
                name = f"{d.name}-{anno.name[len(stem) + 1: -len(suffix) - 1]}"
                entries.append(SequenceEntry(name, partial(_build, name, d / image_subdir, anno, [])))
        elif (d / image_subdir).is_dir():
            entries.append(SequenceEntry(d.name, _missing(d.name, f"annotation file {d / gt_name} not found")))
    if not entries:
        raise DatasetError(f"no sequences in {root} (expected <root>/<sequence>/{image_subdir}/ and "
                           f"<root>/<sequence>/{gt_name})")
    return entries


def read_otb(root: Path) -> list[SequenceEntry]:
    """OTB-2013/2015 folders (``<name>/img/`` + ``groundtruth_rect.txt``)."""
    return read_otb_like(root)


def read_dtb70(root: Path) -> list[SequenceEntry]:
    """DTB70 folders (``<name>/img/`` + ``groundtruth_rect.txt``)."""
    return read_otb_like(root)


def read_got10k(root: Path) -> list[SequenceEntry]:
    """GOT-10k split folder: ``<name>/%08d.jpg`` + ``groundtruth.txt``; ``absence.label`` (1 = absent) and
    ``cover.label`` (0 = fully covered) mark frames without a valid box."""
    require_dir(root, "GOT-10k dataset")
    if not any((d / "groundtruth.txt").is_file() for d in root.iterdir() if d.is_dir()):
        for split in ("val", "test", "train"):
            if (root / split).is_dir():
                root = root / split
                break
    listed = root / "list.txt"
    if listed.is_file():
        names = [ln.strip() for ln in listed.read_text().splitlines() if ln.strip()]
        dirs = [root / n for n in names]
    else:
        dirs = [d for d in _sequence_dirs(root) if (d / "groundtruth.txt").is_file()]
    if not dirs:
        raise DatasetError(f"no GOT-10k sequences in {root} (expected <root>/<sequence>/00000001.jpg and "
                           "<root>/<sequence>/groundtruth.txt)")
    return [SequenceEntry(d.name, partial(_build, d.name, d, d / "groundtruth.txt",
                                          [(d / "absence.label", False), (d / "cover.label", True)]))
            for d in dirs]


_LASOT_NAME = re.compile(r"^(?P<cls>.+)-\d+$")


def read_lasot(root: Path) -> list[SequenceEntry]:
    """LaSOT: ``<class>/<class>-<n>/img/`` + ``groundtruth.txt``; ``full_occlusion.txt`` and ``out_of_view.txt``
    (1 = occluded / out of view) mark frames without a visible target."""
    seq_dirs: list[Path] = []
    for d in _sequence_dirs(root):
        if _LASOT_NAME.match(d.name) and (d / "groundtruth.txt").is_file():
            seq_dirs.append(d)
        else:
            seq_dirs.extend(s for s in _sequence_dirs(d) if _LASOT_NAME.match(s.name) and
                            ((s / "groundtruth.txt").is_file() or (s / "img").is_dir()))
    if not seq_dirs:
        raise DatasetError(f"no LaSOT sequences in {root} (expected <root>/<class>/<class>-<n>/img/ and "
                           "groundtruth.txt)")
    return [SequenceEntry(d.name, partial(_build, d.name, d / "img", d / "groundtruth.txt",
                                          [(d / "full_occlusion.txt", False), (d / "out_of_view.txt", False)]))
            for d in sorted(seq_dirs, key=lambda p: p.name)]
