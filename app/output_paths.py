"""Up-front checks of the files and folders a command will write.

A command checks every output path before it reads inputs, loads models or flies, so that a bad path is one
error line (a :class:`UserError` naming the option and the path) and nothing is half-written. The checks
create nothing: folders are made when the output is written.

A path is writable when no part of it is an existing file (``out.txt/x``), it is not an existing folder
(for a file) or file (for a folder), and the nearest existing folder above it accepts a new file. That last
check creates and removes a temporary file, because permission bits alone do not tell (root, read-only
mounts, ``/proc``).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from common.errors import UserError

#: Video containers the annotated-video writer produces (OpenCV: ``.avi`` MJPG, the others mp4v).
VIDEO_SUFFIXES: tuple[str, ...] = (".mp4", ".avi", ".mkv", ".mov")


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _check_ancestors(path: Path, option: str, what: str) -> None:
    """``path`` does not exist: its nearest existing ancestor is a folder that accepts a new file."""
    parent = path.parent
    while True:
        if parent.exists() or parent == parent.parent:
            break
        parent = parent.parent
    # The nearest existing ancestor (or a file somewhere above the path).
    if not parent.is_dir():
        raise UserError(f"{option} {path}: cannot write the {what} there, {parent} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".sglafollow-write-check-", dir=parent)
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot write the {what} there, folder {parent} does not accept "
                        f"new files ({_reason(exc)})") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path: str | os.PathLike[str], option: str, what: str = "file") -> Path:
    """Check that the file ``path`` (given with ``option``) can be written; returns it as a :class:`Path`.

    Raises :class:`UserError` when ``path`` is an existing folder, lies under a file, or its folder (or the
    nearest existing folder above it) is not writable; an existing file must itself be writable."""
    p = Path(path)
    if str(path) == "" or p.name == "":
        raise UserError(f"{option} {str(path)!r}: give a file name")
    if p.is_dir():
        raise UserError(f"{option} {p}: is a folder; give a {what} name")
    if p.exists():  # a file to overwrite (or a device such as /dev/null)
        try:
            with open(p, "ab"):
                pass
        except OSError as exc:
            raise UserError(f"{option} {p}: cannot write the {what} ({_reason(exc)})") from None
        return p
    _check_ancestors(p, option, what)
    return p


def check_output_dir(path: str | os.PathLike[str], option: str, what: str = "output") -> Path:
    """Check that the folder ``path`` (given with ``option``) exists and accepts files or can be created;
    returns it as a :class:`Path`. Raises :class:`UserError` naming the option and the path."""
    p = Path(path)
    if str(path) == "":
        raise UserError(f"{option}: give a folder")
    if p.exists():
        if not p.is_dir():
            raise UserError(f"{option} {p}: exists and is not a folder (the {what} goes into a folder)")
        try:
            fd, probe = tempfile.mkstemp(prefix=".sglafollow-write-check-", dir=p)
        except OSError as exc:
            raise UserError(f"{option} {p}: the folder does not accept new files ({_reason(exc)})") from None
        os.close(fd)
        os.unlink(probe)
        return p
    _check_ancestors(p, option, what)
    return p


def check_video_file(path: str | os.PathLike[str], option: str) -> Path:
    """:func:`check_output_file` for an annotated video, whose name must also end in one of
    :data:`VIDEO_SUFFIXES` (the folder is checked first: an unwritable folder is not a file-name problem)."""
    p = check_output_file(path, option, "video")
    if p.suffix.lower() not in VIDEO_SUFFIXES:
        raise UserError(f"{option} {p}: use a {', '.join(VIDEO_SUFFIXES[:-1])} or {VIDEO_SUFFIXES[-1]} file name "
                        f"for the video")
    return p
