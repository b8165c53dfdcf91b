"""File-system helpers shared by the readers: listing frame images, checking that expected files exist."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Optional

from sim_replay.datasets.errors import DatasetError

IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp"})


def _natural_key(path: Path) -> list[object]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def list_images(folder: Path, sequence: str, prefix: str = "") -> list[Path]:
    """Image files of ``folder`` whose name starts with ``prefix``, in natural order (``2.jpg`` before ``10.jpg``)."""
    if not folder.is_dir():
        raise DatasetError(f"sequence {sequence}: frame folder {folder} not found", sequence)
    paths = [p for p in folder.iterdir()
             if p.suffix.lower() in IMAGE_SUFFIXES and p.name.startswith(prefix) and p.is_file()]
    if not paths:
        raise DatasetError(f"sequence {sequence}: no images{f' named {prefix}*' if prefix else ''} in {folder}",
                           sequence)
    paths.sort(key=_natural_key)
    _check_numbering(paths, sequence)
    return paths


_TRAILING_NUMBER = re.compile(r"^(?P<prefix>.*?)(?P<num>\d+)$")


def _check_numbering(paths: list[Path], sequence: str) -> None:
    """For numbered frame files (``0001.jpg``, ``img000001.jpg``), name the first missing number in a gap."""
    matches = [_TRAILING_NUMBER.match(p.stem) for p in paths]
    if not all(matches) or len({m["prefix"] for m in matches}) != 1:  # type: ignore[index]
        return
    numbers = [int(m["num"]) for m in matches]  # type: ignore[index]
    for i in range(1, len(numbers)):
        if numbers[i] != numbers[i - 1] + 1:
            m = matches[i - 1]
            width = len(m["num"])  # type: ignore[index]
            missing = paths[i - 1].with_name(f"{m['prefix']}{numbers[i - 1] + 1:0{width}d}{paths[i - 1].suffix}")
            raise DatasetError(f"sequence {sequence}: frame image {missing} not found (frame numbers jump from "
                               f"{numbers[i - 1]} to {numbers[i]})", sequence)


def require_files(paths: list[Path], sequence: str) -> None:
    """Raise :class:`DatasetError` naming the first missing frame file of ``paths`` (one directory listing each)."""
    present: dict[Path, set[str]] = {}
    for i, p in enumerate(paths):
        names = present.get(p.parent)
        if names is None:
            names = {q.name for q in p.parent.iterdir()} if p.parent.is_dir() else set()
            present[p.parent] = names
        if p.name not in names:
            raise DatasetError(f"sequence {sequence}: frame {i} image {p} not found (the annotation covers "
                               f"{len(paths)} frames)", sequence)


def require_dir(root: Optional[Path], what: str) -> Path:
    """``root`` if it is a folder, else a :class:`DatasetError` naming it (or saying that none was given)."""
    if root is None:
        raise DatasetError(f"{what}: no dataset folder given (use --root DIR)")
    if not root.is_dir():
        raise DatasetError(f"{what} folder {root} not found")
    return root


def first_existing(candidates: list[Path]) -> Optional[Path]:
    """The first existing path of ``candidates``, or None."""
    for c in candidates:
        if c.exists():
            return c
    return None
