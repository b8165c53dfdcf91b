"""Shared fixtures. The golden vectors of the official SGLATrack implementation are found through
``SGLAFOLLOW_GOLDEN`` (default ``../shared/golden`` next to the checkout); tests that need them skip with a
clear reason when they are absent (a user's machine), never pass silently."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def golden_root() -> Path:
    return Path(os.environ.get("SGLAFOLLOW_GOLDEN", REPO_ROOT.parent / "shared" / "golden"))


@pytest.fixture(scope="session")
def golden_dir() -> Path:
    d = golden_root() / "sglatrack_deit"
    if not (d / "checkpoint.pth.tar").is_file():
        pytest.skip(f"golden vectors not found at {d} (set SGLAFOLLOW_GOLDEN to the folder holding sglatrack_deit/)")
    return d


@pytest.fixture(scope="session")
def golden_checkpoint(golden_dir: Path) -> Path:
    return golden_dir / "checkpoint.pth.tar"


@pytest.fixture(scope="session")
def golden_forward(golden_dir: Path):
    with np.load(golden_dir / "forward.npz") as f:
        return {k: f[k] for k in f.files}


@pytest.fixture(scope="session")
def golden_sequence(golden_dir: Path):
    with np.load(golden_dir / "sequence.npz") as f:
        return {k: f[k] for k in f.files}


@pytest.fixture(scope="session")
def media_dir() -> Path:
    d = golden_root().parent / "media"
    if not d.is_dir():
        pytest.skip(f"shared media not found at {d}")
    return d
