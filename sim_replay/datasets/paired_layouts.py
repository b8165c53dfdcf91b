"""Readers for datasets with one frames folder and one annotation file per sequence in two sibling folders::

    uavtrack112 / uavtrack112_l:  <root>/data_seq/<name>/*.jpg          <root>/anno/<name>.txt
    visdrone (VisDrone2018-SOT):  <root>/sequences/<name>/img*.jpg      <root>/annotations/<name>.txt
    uavdt (SOT part):             <root>/data_seq/<name>/img*.jpg       <root>/anno/<name>_gt.txt
                                  optional <root>/anno/att/<name>_att.txt (8 attribute flags)

Sequences are the annotation files found; frames are the folder's images in natural name order and must be
exactly as many as annotation lines.
"""
from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Optional

from sim_replay.datasets.annotations import check_count, read_attribute_flags, read_box_file
from sim_replay.datasets.errors import DatasetError
from sim_replay.datasets.files import list_images, require_dir
from sim_replay.datasets.registry_types import SequenceEntry
from sim_replay.datasets.sequence import ImageFileSequence, sanitize_boxes

#: UAVDT SOT attributes, in the column order assumed for ``anno/att/<name>_att.txt``.
UAVDT_ATTRIBUTES: tuple[str, ...] = (
    "Background Clutter", "Camera Rotation", "Object Rotation", "Small Object", "Illumination Variation",
    "Object Blur", "Scale Variation", "Large Occlusion",
)


def _build(name: str, frames_dir: Path, anno: Path, image_prefix: str,
           attribute_file: Optional[Path], attribute_names: tuple[str, ...], fps: float) -> ImageFileSequence:
    raw = read_box_file(anno, name)
    paths = list_images(frames_dir, name, image_prefix)
    check_count(name, "annotation file", anno, len(raw), len(paths), paths)
    gt, valid = sanitize_boxes(raw)
    attributes = None
    if attribute_file is not None and attribute_file.is_file():
        attributes = read_attribute_flags(attribute_file, attribute_names, name)
    return ImageFileSequence(name, paths, gt, valid, attributes, fps=fps)


def read_paired_folders(root: Path, frames_folder: str, anno_folder: str, anno_suffix: str = ".txt",
                        image_prefix: str = "", attribute_pattern: Optional[str] = None,
                        attribute_names: tuple[str, ...] = (), fps: float = 30.0) -> list[SequenceEntry]:
    """Entries for ``<root>/<frames_folder>/<name>/`` + ``<root>/<anno_folder>/<name><anno_suffix>``.

    ``attribute_pattern`` (e.g. ``"att/{name}_att.txt"``, relative to the annotation folder) names an optional
    per-sequence attribute file with ``attribute_names`` flags.
    """
    require_dir(root, "dataset")
    frames_root = root / frames_folder
    anno_root = root / anno_folder
    for d in (frames_root, anno_root):
        if not d.is_dir():
            raise DatasetError(f"dataset folder {d} not found (expected <root>/{frames_folder}/<sequence>/ and "
                               f"<root>/{anno_folder}/<sequence>{anno_suffix})")
    annos = sorted(p for p in anno_root.iterdir() if p.is_file() and p.name.endswith(anno_suffix))
    if not annos:
        raise DatasetError(f"no annotation files *{anno_suffix} in {anno_root}")
    entries = []
    for anno in annos:
        name = anno.name[: -len(anno_suffix)]
        att = anno_root / attribute_pattern.format(name=name) if attribute_pattern else None
        entries.append(SequenceEntry(name, partial(_build, name, frames_root / name, anno, image_prefix, att,
                                                   attribute_names, fps)))
    return entries


def read_uavtrack112(root: Path) -> list[SequenceEntry]:
    """UAVTrack112 (and UAVTrack112_L, same layout): ``data_seq/<name>/`` + ``anno/<name>.txt``."""
    return read_paired_folders(root, "data_seq", "anno")


def read_visdrone(root: Path) -> list[SequenceEntry]:
    """VisDrone2018-SOT: ``sequences/<name>/img*.jpg`` + ``annotations/<name>.txt``."""
    return read_paired_folders(root, "sequences", "annotations", image_prefix="img")


def read_uavdt(root: Path) -> list[SequenceEntry]:
    """UAVDT SOT: ``data_seq/<name>/img*.jpg`` + ``anno/<name>_gt.txt`` (+ optional ``anno/att/<name>_att.txt``)."""
    return read_paired_folders(root, "data_seq", "anno", anno_suffix="_gt.txt", image_prefix="img",
                               attribute_pattern="att/{name}_att.txt", attribute_names=UAVDT_ATTRIBUTES)
