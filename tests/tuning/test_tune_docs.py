"""docs/tuning.md documents every option, space field, objective key and metric the code has, and the images it
shows exist."""
from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from app.cli import build_parser
from sim_replay.tuning.metrics import CLOSED_LOOP_METRICS
from sim_replay.tuning.objective import MultiObjective, Pruning
from sim_replay.tuning.offline import OFFLINE_METRICS
from sim_replay.tuning.space import SPEC_FIELDS

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "tuning.md").read_text(encoding="utf-8")


def test_every_metric_and_file_key_is_documented():
    for m in (*CLOSED_LOOP_METRICS, *OFFLINE_METRICS):
        assert f"`{m.name}`" in DOC, m.name
    for name in SPEC_FIELDS:
        assert f"`{name}`" in DOC, name
    for f in dataclasses.fields(MultiObjective):
        assert f"`multi_objective.{f.name}`" in DOC, f.name
    for f in dataclasses.fields(Pruning):
        assert f"`pruning.{f.name}`" in DOC, f.name


def test_every_option_of_the_command_is_documented():
    parser = build_parser()
    tune = next(a for a in parser._subparsers._group_actions[0].choices.values() if a.prog.endswith(" tune"))
    options = [s for a in tune._actions for s in a.option_strings if s.startswith("--") and s != "--help"]
    assert options
    for option in options:
        assert f"`{option}" in DOC, option


def test_the_images_the_walkthrough_shows_exist():
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", DOC)
    assert any("tuning_" in i for i in images)
    for image in images:
        assert (ROOT / "docs" / image).is_file(), image  # relative to the page, as a Markdown viewer reads it
