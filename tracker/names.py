"""The names a user picks a tracker by: trackers, SGLATrack variants, inference modes and backends.

This module imports neither torch nor OpenCV, so the command line can offer these choices without loading
either; the modules that implement each name import their tuple from here (one definition each).
"""
from __future__ import annotations

from tracker.models.variants import VARIANTS

#: Classical OpenCV trackers (:mod:`tracker.classical`); KCF and CSRT need the contrib build.
CLASSICAL_TRACKERS: tuple[str, ...] = ("mil", "kcf", "csrt")

#: Every tracker :func:`tracker.factory.build_tracker` builds: SGLATrack, OpenCV's NanoTrack
#: (:mod:`tracker.nano`, model files given by path) and the classical ones.
TRACKER_NAMES: tuple[str, ...] = ("sglatrack", "nano", *CLASSICAL_TRACKERS)

#: SGLATrack variants (:data:`tracker.models.variants.VARIANTS`).
VARIANT_NAMES: tuple[str, ...] = tuple(VARIANTS)

#: SGLATrack inference modes (paper ablations). ``direct`` is the paper's default.
INFERENCE_MODES: tuple[str, ...] = ("direct", "adaptive", "fixed", "full")

#: The modes the split (exported-graph) backends run: one later block chosen before the tail, or all of them
#: (``adaptive`` exits per block and runs on the eager backend only).
SPLIT_MODES: tuple[str, ...] = ("direct", "fixed", "full")

#: SGLATrack inference backends (:mod:`tracker.inference.registry`).
BACKEND_NAMES: tuple[str, ...] = ("auto", "eager", "torch-fp32", "torch-bf16", "openvino", "openvino-fp32",
                                  "onnxruntime", "cuda-fp16")
