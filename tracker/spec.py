"""One tracker specification: which tracker to build and with what, chosen once and passed as one object.

A :class:`TrackerSpec` is what the command line builds from its tracker options
(:mod:`app.commands.tracker_options`) and what travels into every harness (the benchmark, the closed-loop
flights, tuning, ``run``); :func:`tracker.factory.build_tracker` turns it into a tracker. It is frozen and
picklable (it crosses process pools and Ray tasks) and imports neither torch nor OpenCV.

:func:`choose_tracker` holds the project's one default-weights rule (see its docstring).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Optional

from tracker.errors import TrackerError
from tracker.names import TRACKER_NAMES
from tracker.sglatrack_config import SGLATrackConfig

#: Preference order of the classical trackers when no learned tracker can be flown.
_CLASSICAL_PREFERENCE = ("csrt", "kcf", "mil")


@dataclass(frozen=True)
class TrackerSpec:
    """A tracker choice.

    Attributes:
        name: one of :data:`tracker.names.TRACKER_NAMES` (``sglatrack``, ``nano``, ``mil``, ``kcf``, ``csrt``).
        checkpoint: SGLATrack weights file (official ``{'net': ...}`` container); SGLATrack only.
        nano_models: folder holding the two NanoTrack ONNX files (:mod:`tracker.nano`); ``nano`` only.
        sglatrack: SGLATrack options (variant, inference mode, backend, threads, device, ...); used by
            ``sglatrack`` only.
        note: what the user should be told about the choice (e.g. that the shipped weights were taken);
            not part of the comparison of two specs.
    """

    name: str = "sglatrack"
    checkpoint: Optional[str] = None
    nano_models: Optional[str] = None
    sglatrack: SGLATrackConfig = field(default_factory=SGLATrackConfig)
    note: str = field(default="", compare=False)

    def validate(self) -> None:
        """Raise :class:`TrackerError` for an unknown name, options given to a tracker that does not use
        them, or invalid SGLATrack options."""
        if self.name not in TRACKER_NAMES:
            raise TrackerError(f"unknown tracker {self.name!r}; choose one of: {', '.join(TRACKER_NAMES)}")
        if self.checkpoint is not None and self.name != "sglatrack":
            raise TrackerError(f"a checkpoint ({self.checkpoint}) holds SGLATrack weights; the {self.name} tracker "
                               "does not use one (drop --checkpoint or choose --tracker sglatrack)")
        if self.nano_models is not None and self.name != "nano":
            raise TrackerError(f"the NanoTrack model folder ({self.nano_models}) is for the nano tracker, not "
                               f"{self.name} (drop --nano-models or choose --tracker nano)")
        if self.name == "sglatrack":
            self.sglatrack.validate()

    def describe(self) -> dict[str, Any]:
        """The settings that decide the tracker's output (JSON-able; e.g. stored with a study and compared when
        it is resumed): ``tracker`` and ``checkpoint``, plus ``nano_models`` (nano) or ``sglatrack`` (its
        options)."""
        out: dict[str, Any] = {"tracker": self.name, "checkpoint": self.checkpoint}
        if self.name == "nano":
            out["nano_models"] = self.nano_models
        if self.name == "sglatrack":
            out["sglatrack"] = dataclasses.asdict(self.sglatrack)
        return out


def choose_tracker(name: Optional[str] = None, checkpoint: Optional[str] = None, nano_models: Optional[str] = None,
                   sglatrack: Optional[SGLATrackConfig] = None) -> TrackerSpec:
    """The tracker a command flies, by the project's one default-weights rule:

    * ``name`` given: that tracker. ``sglatrack`` without ``checkpoint`` takes the project's shipped weights
      (:func:`tracker.weights.project_weights`) when they are installed and the variant is ``deit`` (they are
      SGLATrack-DeiT* weights); otherwise building it fails with an error asking for a checkpoint.
    * ``name`` not given: ``sglatrack`` when ``checkpoint`` is given; ``nano`` when ``nano_models`` is given;
      else ``sglatrack`` with the shipped weights when installed (variant ``deit``); else the best classical
      tracker of this OpenCV build (CSRT, KCF, then MIL), which needs no weights.

    The returned spec's ``note`` tells the user when a default was taken. Raises :class:`TrackerError` when
    both ``checkpoint`` and ``nano_models`` are given without a name, or for an inconsistent spec.
    """
    from tracker.weights import project_weights

    config = sglatrack or SGLATrackConfig()
    if name is None:
        if checkpoint is not None and nano_models is not None:
            raise TrackerError("a checkpoint (SGLATrack) and a NanoTrack model folder were both given; choose "
                               "the tracker with --tracker sglatrack or --tracker nano")
        if checkpoint is not None:
            name = "sglatrack"
        elif nano_models is not None:
            name = "nano"
    note = ""
    shipped = project_weights() if config.variant == "deit" else None
    if name in (None, "sglatrack") and checkpoint is None and shipped is not None:
        name, checkpoint = "sglatrack", str(shipped)
        from tracker.weights import SHIPPED_WEIGHTS_SUMMARY

        note = f"tracker: SGLATrack-DeiT* with the project's weights ({SHIPPED_WEIGHTS_SUMMARY})"
    if name is None:
        from tracker.classical import available_classical_trackers

        have = available_classical_trackers()
        name = next(n for n in _CLASSICAL_PREFERENCE if n in have)
        note = (f"tracker: {name.upper()} (classical), because no SGLATrack checkpoint was given and no weights "
                "are installed; pass --checkpoint CKPT to fly the SGLATrack core")
    spec = TrackerSpec(name=name, checkpoint=checkpoint, nano_models=nano_models, sglatrack=config, note=note)
    spec.validate()
    return spec

