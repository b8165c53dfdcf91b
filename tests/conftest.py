"""Shared fixtures. The golden vectors of the official SGLATrack implementation are found through
``SGLAFOLLOW_GOLDEN`` (default ``../shared/golden`` next to the checkout); tests that need them skip with a
clear reason when they are absent (a user's machine), never pass silently."""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
# pytest puts tests/ on sys.path (this conftest's folder). Its subfolders tests/app, tests/control, ... would then
# import as namespace packages named like the project's packages wherever those come from an editable install's
# import hook (which Python consults after sys.path): the checkout goes first, so `import control` is the project.
if str(REPO_ROOT) not in sys.path[:1]:
    sys.path.insert(0, str(REPO_ROOT))
_CACHE_DIR: tempfile.TemporaryDirectory | None = None


def pytest_configure(config) -> None:
    """Converted inference graphs (tracker.inference.graph_cache) go to a per-session folder, not the
    user's cache, unless SGLAFOLLOW_CACHE_DIR is set; CLI subprocesses inherit it."""
    global _CACHE_DIR
    if "SGLAFOLLOW_CACHE_DIR" not in os.environ:
        _CACHE_DIR = tempfile.TemporaryDirectory(prefix="sglafollow-test-cache-")
        os.environ["SGLAFOLLOW_CACHE_DIR"] = _CACHE_DIR.name


def pytest_unconfigure(config) -> None:
    if _CACHE_DIR is not None:
        os.environ.pop("SGLAFOLLOW_CACHE_DIR", None)
        _CACHE_DIR.cleanup()


def nano_models_root() -> Path:
    """The NanoTrack v2 ONNX files (never shipped by the project): ``SGLAFOLLOW_NANO_MODELS``, default
    ``../shared/models/nanotrack_v2`` next to the checkout."""
    return Path(os.environ.get("SGLAFOLLOW_NANO_MODELS", REPO_ROOT.parent / "shared" / "models" / "nanotrack_v2"))


@pytest.fixture(scope="session")
def nano_models_dir() -> Path:
    d = nano_models_root()
    if not all((d / n).is_file() for n in ("nanotrack_backbone_sim.onnx", "nanotrack_head_sim.onnx")):
        pytest.skip(f"NanoTrack models not found in {d} (set SGLAFOLLOW_NANO_MODELS to the folder holding "
                    "nanotrack_backbone_sim.onnx and nanotrack_head_sim.onnx)")
    return d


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
