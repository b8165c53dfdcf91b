"""Fixtures of the dataset tests (the layout builders live in :mod:`dataset_layouts`)."""
from __future__ import annotations

from pathlib import Path

import pytest

from dataset_layouts import Layouts


@pytest.fixture
def layouts(tmp_path: Path) -> Layouts:
    return Layouts(tmp_path / "datasets")
