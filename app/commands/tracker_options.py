"""Tracker options shared by ``sglafollow replay`` and ``sglafollow tune`` (not a subcommand).

Both fly the same tracker by default: SGLATrack with ``--checkpoint``, else SGLATrack with the project's
shipped weights, else the best classical tracker that needs no weights.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any, Optional

TRACKER_CHOICES = ("sglatrack", "mil", "kcf", "csrt")


def add_tracker_arguments(p: argparse.ArgumentParser) -> None:
    """``--tracker`` and ``--checkpoint``."""
    p.add_argument("--tracker", choices=TRACKER_CHOICES,
                   help="tracker (default: sglatrack with --checkpoint, else the best one needing no weights)")
    p.add_argument("--checkpoint", metavar="CKPT", help="SGLATrack checkpoint")


@dataclass(frozen=True)
class TrackerChoice:
    """The tracker a command flies: its factory name, its weights file (SGLATrack) and a note for the user."""

    name: str
    checkpoint: Optional[str]
    note: str


def choose_tracker(args: argparse.Namespace) -> TrackerChoice:
    """The tracker named by ``--tracker`` / ``--checkpoint``, with the defaults described in the module doc."""
    from tracker.classical import available_classical_trackers
    from tracker.weights import project_weights

    name = args.tracker or ("sglatrack" if args.checkpoint else None)
    note = ""
    checkpoint = args.checkpoint
    if name in (None, "sglatrack") and checkpoint is None and project_weights() is not None:
        name, checkpoint = "sglatrack", str(project_weights())
        note = "tracker: SGLATrack-DeiT* with the project's weights (trained on synthetic aerial scenes)"
    if name is None:
        have = available_classical_trackers()
        name = next(n for n in ("csrt", "kcf", "mil") if n in have)
        note = (f"tracker: {name.upper()} (classical), because no SGLATrack checkpoint was given; "
                "pass --checkpoint CKPT to fly the SGLATrack core")
    return TrackerChoice(name, checkpoint, note)


def make_tracker(args: argparse.Namespace) -> tuple[Any, str, str]:
    """``(tracker, name, note)`` for the arguments (:func:`choose_tracker`); a bad checkpoint raises a
    :class:`tracker.errors.TrackerError` (the command line prints it)."""
    from tracker.factory import create_tracker
    from tracker.sglatrack import SGLATrackConfig

    choice = choose_tracker(args)
    config = SGLATrackConfig(backend=getattr(args, "backend", "auto"), threads=getattr(args, "threads", None))
    return create_tracker(choice.name, checkpoint=choice.checkpoint, config=config), choice.name, choice.note
