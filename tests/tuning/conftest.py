"""Fixtures of the tuning tests: the short tuned and held-out scenario files."""
from __future__ import annotations

from pathlib import Path

import pytest

from tune_helpers import HELD_SCENARIO, SHORT_SCENARIO, write


@pytest.fixture(scope="module")
def scenario_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``(tuned, held_out)`` scenario files."""
    d = tmp_path_factory.mktemp("scenarios")
    return write(d / "short.toml", SHORT_SCENARIO), write(d / "held.toml", HELD_SCENARIO)
