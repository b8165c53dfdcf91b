"""SGLATrack networks: one-stream ViT backbones with the similarity-guided selection module, centre head.

The variant table and the mode names import without torch (the command line offers them); the networks load
torch on first use (PEP 562 lazy attributes).
"""
from __future__ import annotations

from typing import Any

from tracker.models.variants import VARIANTS, VariantConfig, get_variant

__all__ = ["VARIANTS", "VariantConfig", "get_variant", "SGLATrack", "build_sglatrack", "INFERENCE_MODES"]


def __getattr__(name: str) -> Any:
    if name == "INFERENCE_MODES":
        from tracker.names import INFERENCE_MODES

        return INFERENCE_MODES
    if name in ("SGLATrack", "build_sglatrack"):
        from tracker.models import sglatrack

        return getattr(sglatrack, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
