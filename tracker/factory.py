"""Create any tracker of the project by name (``sglatrack``, ``mil``, ``kcf``, ``csrt``).

Importing this module is cheap: the implementations (torch / OpenCV) are imported when a tracker is built,
so the command line can offer :data:`TRACKER_NAMES` without loading them.
"""
from __future__ import annotations

import os
from typing import TYPE_CHECKING, Optional

from tracker.errors import TrackerError
from tracker.names import CLASSICAL_TRACKER_NAMES, TRACKER_NAMES

if TYPE_CHECKING:
    from tracker.interface import Tracker
    from tracker.sglatrack import SGLATrackConfig

__all__ = ["TRACKER_NAMES", "create_tracker"]


def create_tracker(name: str = "sglatrack", checkpoint: Optional[str | os.PathLike[str]] = None,
                   config: Optional[SGLATrackConfig] = None) -> Tracker:
    """Build tracker ``name``. SGLATrack needs ``checkpoint`` (a local file; nothing is downloaded)."""
    if name == "sglatrack":
        if checkpoint is None:
            raise TrackerError("the sglatrack tracker needs a checkpoint file (--checkpoint PATH); no weights are "
                               "downloaded. For a baseline without weights use --tracker mil")
        from tracker.sglatrack import SGLATrackTracker

        return SGLATrackTracker.from_checkpoint(checkpoint, config)
    if name in CLASSICAL_TRACKER_NAMES:
        from tracker.classical import OpenCVTracker

        return OpenCVTracker(name)
    raise TrackerError(f"unknown tracker {name!r}; choose one of: {', '.join(TRACKER_NAMES)}")
