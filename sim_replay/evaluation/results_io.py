"""Tracking results on disk, in the format the UAV123/OTB toolkits and pytracking read and write.

For a sequence ``<name>`` a result folder holds:

* ``<name>.txt``: one ``x,y,w,h`` line per frame (pixels, top-left + size; frame 0 is the init box);
* ``<name>_time.txt``: one line per frame, the tracker's time for that frame in **seconds** (frame 0:
  ``initialize``);
* ``<name>_score.txt``: one line per frame, the tracker's confidence (frame 0: 1).

Files are written to a temporary name and renamed, box file last, so a ``<name>.txt`` that exists with one
line per frame marks a finished sequence. When reading, comma, tab or whitespace separators are accepted.
Other trackers' result folders may name files differently; :func:`find_result_file` also looks for
``<prefix>_<name>.txt`` (e.g. pytracking's ``uav_bike1.txt``), a case-insensitive match and the GOT-10k
toolkit's ``<name>/<name>_001.txt``.

Reading a box file for scoring (:func:`load_sequence_result`) is lenient per frame, strict per file: a line
that is not four numbers (blank, wrong count, not a number) and the frames past the file's last line have no
box (a NaN row), which the evaluation counts as a failed frame (:mod:`sim_replay.evaluation.ope`); the
:class:`SequenceResult` says how many and where the first one is, so the report can name them. A file that is
missing or cannot be read as UTF-8 text is a :class:`ResultsError`. Lines beyond the sequence's frames are
ignored (as pytracking does for LaSOT's monkey-17).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from common.errors import UserError
from sim_replay.datasets.annotations import parse_box_line, read_box_file, read_box_lines
from sim_replay.datasets.errors import DatasetError


class ResultsError(UserError):
    """A result file is missing or malformed (the message names the file)."""


def _atomic_write(path: Path, lines: list[str]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(ln + "\n" for ln in lines), encoding="ascii")
    os.replace(tmp, path)


def write_sequence_results(folder: Path, name: str, boxes_xywh: np.ndarray, times_s: Optional[np.ndarray] = None,
                           scores: Optional[np.ndarray] = None) -> Path:
    """Write ``<name>.txt`` (and ``_time.txt`` / ``_score.txt`` when given) in ``folder``; returns the box file."""
    folder.mkdir(parents=True, exist_ok=True)
    boxes = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4)
    if times_s is not None:
        _atomic_write(folder / f"{name}_time.txt", [f"{t:.6f}" for t in np.asarray(times_s, np.float64)])
    if scores is not None:
        _atomic_write(folder / f"{name}_score.txt", [f"{s:.6f}" for s in np.asarray(scores, np.float64)])
    box_file = folder / f"{name}.txt"
    _atomic_write(box_file, [",".join(f"{v:.4f}" for v in row) for row in boxes])
    return box_file


def find_result_file(folder: Path, name: str) -> Optional[Path]:
    """The box file of sequence ``name`` in ``folder`` (see the module doc for the names tried), or None."""
    exact = folder / f"{name}.txt"
    if exact.is_file():
        return exact
    got = folder / name / f"{name}_001.txt"
    if got.is_file():
        return got
    if not folder.is_dir():
        return None
    lower = f"{name}.txt".lower()
    txts = [p for p in folder.iterdir() if p.is_file() and p.suffix == ".txt"]
    for p in txts:
        if p.name.lower() == lower:
            return p
    prefixed = [p for p in txts if p.name.lower().endswith("_" + lower)
                and not p.name.lower().endswith(("_time.txt", "_score.txt"))]
    return prefixed[0] if len(prefixed) == 1 else None


def read_result_boxes(path: Path) -> np.ndarray:
    """(M, 4) boxes of a result file (comma/tab/whitespace separated; NaN allowed)."""
    try:
        return read_box_file(path, path.stem)
    except DatasetError as exc:
        raise ResultsError(str(exc).replace(f"sequence {path.stem}: ", "result file: ", 1)) from None


def read_values(path: Path) -> np.ndarray:
    """One float per line (e.g. ``_time.txt`` seconds, ``_score.txt``)."""
    try:
        lines = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
        return np.array([float(v) for v in lines], dtype=np.float64)
    except (OSError, ValueError) as exc:
        raise ResultsError(f"cannot read values from {path}: {exc}") from None


@dataclass(frozen=True)
class SequenceResult:
    """Predicted boxes of one sequence as read for scoring.

    Attributes:
        path: the box file read.
        boxes: (num_frames, 4) ``x, y, w, h`` pixels; a NaN row where the file gives no box for the frame.
        unreadable_lines: lines (within the first num_frames) that are not four numbers.
        missing_rows: frames after the file's last line.
        first_problem: where the first unreadable line is and why, or "" when every line is readable.
    """

    path: Path
    boxes: np.ndarray
    unreadable_lines: int = 0
    missing_rows: int = 0
    first_problem: str = ""


def load_sequence_result(folder: Path, name: str, num_frames: int) -> SequenceResult:
    """The predicted boxes of sequence ``name`` from ``folder``, one row per frame (see the module doc).

    Raises :class:`ResultsError` naming the file when no result file is found or it cannot be read as text.
    """
    path = find_result_file(folder, name)
    if path is None:
        raise ResultsError(f"no result for sequence {name} in {folder} (expected {folder / (name + '.txt')})")
    try:
        lines = read_box_lines(path, name)[:num_frames]
    except DatasetError as exc:
        raise ResultsError(str(exc).replace(f"sequence {name}: ", "result file: ", 1)) from None
    boxes = np.full((num_frames, 4), np.nan)
    unreadable, first = 0, ""
    for i, line in enumerate(lines):
        values, reason = parse_box_line(line)
        if values is None:
            unreadable += 1
            first = first or f"{path} line {i + 1}: {reason}"
        else:
            boxes[i] = values
    return SequenceResult(path, boxes, unreadable, num_frames - len(lines), first)


def is_complete(folder: Path, name: str, num_frames: int) -> bool:
    """True when ``folder`` holds a finished result of ``name``: ``<name>.txt`` and ``<name>_time.txt`` with
    exactly ``num_frames`` readable lines each."""
    box_file, time_file = folder / f"{name}.txt", folder / f"{name}_time.txt"
    if not (box_file.is_file() and time_file.is_file()):
        return False
    try:
        return len(read_result_boxes(box_file)) == num_frames and len(read_values(time_file)) == num_frames
    except ResultsError:
        return False

