"""Build any tracker of the project from a :class:`~tracker.spec.TrackerSpec` (``sglatrack``, ``nano``, ``mil``,
``kcf``, ``csrt``). The implementations (torch, OpenCV) are imported only when a tracker is built."""
from __future__ import annotations

import os
from typing import TYPE_CHECKING, Optional

from tracker.errors import TrackerError
from tracker.interface import Tracker
from tracker.names import CLASSICAL_TRACKERS, TRACKER_NAMES
from tracker.sglatrack_config import SGLATrackConfig
from tracker.spec import TrackerSpec

__all__ = ["TRACKER_NAMES", "build_tracker", "create_tracker"]


def build_tracker(spec: TrackerSpec) -> Tracker:
    """The tracker ``spec`` describes. SGLATrack needs ``spec.checkpoint`` and NanoTrack ``spec.nano_models``
    (local files; nothing is downloaded). Raises :class:`TrackerError` (a subclass for checkpoints) naming the
    missing or invalid file or option."""
    if not isinstance(spec, TrackerSpec):
        raise TypeError(f"build_tracker needs a TrackerSpec, got {spec!r} (create_tracker(name, ...) builds by name)")
    spec.validate()
    if spec.name == "sglatrack":
        if spec.checkpoint is None:
            raise TrackerError("the sglatrack tracker needs a checkpoint file (--checkpoint PATH); no weights are "
                               "downloaded, and the shipped weights are SGLATrack-DeiT* only. For a tracker "
                               "without SGLATrack weights use --tracker nano --nano-models DIR or --tracker mil")
        from tracker.sglatrack import SGLATrackTracker

        return SGLATrackTracker.from_checkpoint(spec.checkpoint, spec.sglatrack)
    if spec.name == "nano":
        if spec.nano_models is None:
            raise TrackerError("the nano tracker needs the folder of its two ONNX model files (--nano-models DIR "
                               "with nanotrack_backbone_sim.onnx and nanotrack_head_sim.onnx); the project does "
                               "not ship or download them")
        from tracker.nano import NanoTracker

        return NanoTracker(spec.nano_models)
    if spec.name in CLASSICAL_TRACKERS:
        from tracker.classical import OpenCVTracker

        return OpenCVTracker(spec.name)
    raise TrackerError(f"unknown tracker {spec.name!r}; choose one of: {', '.join(TRACKER_NAMES)}")


def create_tracker(name: str = "sglatrack", checkpoint: Optional[str | os.PathLike[str]] = None,
                   config: Optional[SGLATrackConfig] = None,
                   nano_models: Optional[str | os.PathLike[str]] = None) -> Tracker:
    """Build tracker ``name`` with exactly these files and options (no defaults taken; see
    :func:`tracker.spec.choose_tracker` for the command line's default-weights rule)."""
    return build_tracker(TrackerSpec(name=name, checkpoint=None if checkpoint is None else str(checkpoint),
                                     nano_models=None if nano_models is None else str(nano_models),
                                     sglatrack=config or SGLATrackConfig()))
