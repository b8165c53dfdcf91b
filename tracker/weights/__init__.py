"""Weights trained by the project and shipped with it (float16, official ``{'net': ...}`` container).

``sglatrack_deit_synthetic_fp16.pth.tar``: SGLATrack-DeiT* trained from scratch on the project's randomised
synthetic aerial scenes (model card in the README). Good on the synthetic scenes; for real footage use the
official checkpoint (``--checkpoint``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

PROJECT_WEIGHTS = Path(__file__).with_name("sglatrack_deit_synthetic_fp16.pth.tar")


def project_weights() -> Optional[Path]:
    """Path of the shipped SGLATrack weights, or None if this installation has none."""
    return PROJECT_WEIGHTS if PROJECT_WEIGHTS.is_file() else None
