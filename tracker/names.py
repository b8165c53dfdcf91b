"""Names the command line offers as choices (trackers, inference modes, inference backends).

This module imports nothing: building the ``sglafollow`` parser must not load torch, timm, OpenVINO or
OpenCV (``sglafollow --help`` starts in a fraction of a second). The modules that implement the names
import them from here, so the lists cannot drift apart.
"""
from __future__ import annotations

#: Classical OpenCV trackers (implemented in :mod:`tracker.classical`).
CLASSICAL_TRACKER_NAMES: tuple[str, ...] = ("mil", "kcf", "csrt")

#: Every tracker :func:`tracker.factory.create_tracker` builds.
TRACKER_NAMES: tuple[str, ...] = ("sglatrack", *CLASSICAL_TRACKER_NAMES)

#: SGLATrack inference modes (:class:`tracker.models.backbone.SGLATrackBackbone`).
INFERENCE_MODES: tuple[str, ...] = ("direct", "adaptive", "fixed", "full")

#: SGLATrack inference backends (:mod:`tracker.inference.registry`).
BACKEND_NAMES: tuple[str, ...] = ("auto", "eager", "torch-fp32", "torch-bf16", "openvino", "openvino-fp32",
                                  "onnxruntime", "cuda-fp16")
