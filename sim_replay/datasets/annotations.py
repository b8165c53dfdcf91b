"""Parsers for the annotation text files of tracking datasets.

Box files hold one ``x, y, w, h`` line per frame (pixels, top-left + size), separated by commas, tabs or spaces
(mixtures too, e.g. ``"12,34\t56 78"``); ``NaN`` entries are allowed (absent target). Blank lines at the end
are ignored; anything else that is not four numbers is an error naming the file, the line and the value.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Optional

import numpy as np

from sim_replay.datasets.errors import DatasetError

_SEPARATORS = re.compile(r"[,\t ;]+")


def _split(line: str) -> list[str]:
    return [t for t in _SEPARATORS.split(line.strip()) if t]


def _text_lines(path: Path, sequence: Optional[str]) -> list[str]:
    try:
        text = path.read_text(encoding="utf-8-sig", errors="strict")
    except FileNotFoundError:
        raise DatasetError(f"sequence {sequence}: annotation file {path} not found", sequence) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"sequence {sequence}: cannot read annotation file {path}: {exc}", sequence) from None
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    return lines


def parse_box_line(line: str) -> tuple[Optional[list[float]], str]:
    """``([x, y, w, h], "")`` for a line of four numbers (NaN/inf accepted as numbers), else ``(None, reason)``
    with the reason in words (wrong count or not a number, quoting the line)."""
    parts = _split(line)
    if len(parts) != 4:
        return None, f"expected 4 values x,y,w,h, got {len(parts)} ({line.strip()!r})"
    try:
        return [float(p) for p in parts], ""
    except ValueError:
        return None, f"not a number in {line.strip()!r}"


def read_box_lines(path: Path, sequence: Optional[str] = None) -> list[str]:
    """The text lines of a box file, trailing blank lines dropped (a ``DatasetError`` naming the file when it is
    missing, unreadable or not UTF-8)."""
    return _text_lines(path, sequence)


def read_box_file(path: Path, sequence: Optional[str] = None) -> np.ndarray:
    """Read an ``x,y,w,h`` per-line box file into an (N, 4) float64 array (NaN kept as NaN)."""
    rows: list[list[float]] = []
    for lineno, line in enumerate(_text_lines(path, sequence), start=1):
        values, reason = parse_box_line(line)
        if values is None:
            raise DatasetError(f"sequence {sequence}: {path} line {lineno}: {reason}", sequence)
        rows.append(values)
    if not rows:
        raise DatasetError(f"sequence {sequence}: annotation file {path} is empty", sequence)
    return np.array(rows, dtype=np.float64)


def read_flags(path: Path, sequence: Optional[str] = None) -> np.ndarray:
    """Read integer per-frame flags (e.g. GOT-10k ``absence.label``, LaSOT ``full_occlusion.txt``) as an int array.

    Accepts one value per line or all values on one line separated by commas/spaces.
    """
    values: list[int] = []
    for lineno, line in enumerate(_text_lines(path, sequence), start=1):
        for tok in _split(line):
            try:
                values.append(int(float(tok)))
            except ValueError:
                raise DatasetError(f"sequence {sequence}: {path} line {lineno}: flag {tok!r} is not a number",
                                   sequence) from None
    return np.array(values, dtype=np.int64)


def read_attribute_flags(path: Path, names: tuple[str, ...], sequence: Optional[str] = None) -> dict[str, bool]:
    """Read a per-sequence attribute file of 0/1 flags (one line, comma or space separated) in ``names`` order."""
    flags = read_flags(path, sequence)
    if len(flags) != len(names):
        raise DatasetError(f"sequence {sequence}: attribute file {path} has {len(flags)} flags, expected "
                           f"{len(names)} ({', '.join(names)})", sequence)
    return {n: bool(f) for n, f in zip(names, flags)}


def check_count(sequence: str, what: str, path: Path, count: int, expected: int,
                frames: Optional[list[Path]] = None) -> None:
    """Raise :class:`DatasetError` naming ``path`` (and the frame files, when given) if ``count`` (lines/flags in
    it) differs from the ``expected`` number of frames."""
    if count != expected:
        where = f" ({frames[0]} .. {frames[-1].name})" if frames else ""
        raise DatasetError(f"sequence {sequence}: {what} {path} has {count} entries but the sequence has "
                           f"{expected} frames{where}", sequence)
