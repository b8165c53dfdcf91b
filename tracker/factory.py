"""Create any tracker of the project by name (``sglatrack``, ``mil``, ``kcf``, ``csrt``)."""
from __future__ import annotations

import os
from typing import Optional

from tracker.classical import CLASSICAL_TRACKERS, OpenCVTracker
from tracker.errors import TrackerError
from tracker.interface import Tracker
from tracker.sglatrack import SGLATrackConfig, SGLATrackTracker

TRACKER_NAMES: tuple[str, ...] = ("sglatrack", *CLASSICAL_TRACKERS)


def create_tracker(name: str = "sglatrack", checkpoint: Optional[str | os.PathLike[str]] = None,
                   config: Optional[SGLATrackConfig] = None) -> Tracker:
    """Build tracker ``name``. SGLATrack needs ``checkpoint`` (a local file; nothing is downloaded)."""
    if name == "sglatrack":
        if checkpoint is None:
            raise TrackerError("the sglatrack tracker needs a checkpoint file (--checkpoint PATH); no weights are "
                               "downloaded. For a baseline without weights use --tracker mil")
        return SGLATrackTracker.from_checkpoint(checkpoint, config)
    if name in CLASSICAL_TRACKERS:
        return OpenCVTracker(name)
    raise TrackerError(f"unknown tracker {name!r}; choose one of: {', '.join(TRACKER_NAMES)}")
