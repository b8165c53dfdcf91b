"""Weights trained by the project and shipped with it (float16, official ``{'net': ...}`` container).

``sglatrack_deit_synthetic_fp16.pth.tar``: SGLATrack-DeiT* trained from scratch on the project's randomised
synthetic aerial scenes (model card in docs/training.md). Good on the synthetic scenes, not on real footage
(:data:`SHIPPED_WEIGHTS_SUMMARY`, the one statement the commands show).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

PROJECT_WEIGHTS = Path(__file__).with_name("sglatrack_deit_synthetic_fp16.pth.tar")

#: What the shipped weights were trained on and how they score on real footage (the project's real validation
#: split, benchmarks/real_validation.py; numbers in docs/training.md), shown by ``--help``, ``model-info`` and
#: the note a command prints when it takes these weights by default.
SHIPPED_WEIGHTS_SUMMARY = (
    "trained on synthetic aerial scenes only; on real aerial footage (the project's real validation split) "
    "they score success AUC 4 where MIL scores 24 and NanoTrack 54: for a real camera use --tracker nano "
    "--nano-models DIR or your own --checkpoint")


def project_weights() -> Optional[Path]:
    """Path of the shipped SGLATrack weights, or None if this installation has none."""
    return PROJECT_WEIGHTS if PROJECT_WEIGHTS.is_file() else None
