"""Fixtures of the closed-loop tests."""
from __future__ import annotations

from pathlib import Path

import pytest

from sim_helpers import BRIDGE_SCENARIO
from sim_replay.synthetic.scenario import Scenario, load_scenario


@pytest.fixture
def straight_road() -> Scenario:
    return load_scenario("straight_road")


@pytest.fixture
def bridge_scenario(tmp_path: Path) -> Scenario:
    p = tmp_path / "bridge.toml"
    p.write_text(BRIDGE_SCENARIO)
    return load_scenario(p)
