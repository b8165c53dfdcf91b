"""``sglafollow benchmark --ray-address``: sequences as Ray tasks (a local Ray instance), and the message when Ray
is missing."""
from __future__ import annotations

import json
import sys

import pytest

from app.cli import main
from sim_replay.evaluation.results_io import read_result_boxes

SCENARIO = """
duration_s = 2.0
seed = {seed}

[camera]
width_px = 160
height_px = 96
fps = 10.0

[[targets]]
kind = "car"
waypoints = [[0, 0], [200, 0]]
speeds = [[0, 5.0]]
"""


@pytest.fixture
def scenarios(tmp_path):
    root = tmp_path / "scenarios"
    root.mkdir()
    for seed, name in ((1, "one"), (2, "two")):
        (root / f"{name}.toml").write_text(SCENARIO.format(seed=seed))
    return root


def test_missing_ray_names_the_package_and_the_extra(scenarios, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    assert main(["benchmark", "--dataset", "synthetic", "--root", str(scenarios), "--tracker", "mil",
                 "--out", str(tmp_path / "out"), "--ray-address", "local"]) == 2
    err = capsys.readouterr().err
    assert "'ray'" in err and "pip install sglafollow[cluster]" in err
    assert not (tmp_path / "out").exists()


def test_workers_and_ray_exclude_each_other(scenarios, tmp_path, capsys):
    assert main(["benchmark", "--dataset", "synthetic", "--root", str(scenarios), "--tracker", "mil",
                 "--out", str(tmp_path / "out"), "--ray-address", "local", "--workers", "2"]) == 2
    assert "exclude each other" in capsys.readouterr().err


@pytest.mark.slow
def test_sequences_run_as_ray_tasks_on_a_local_instance(scenarios, tmp_path, capsys):
    ray = pytest.importorskip("ray")
    out = tmp_path / "out"
    assert main(["benchmark", "--dataset", "synthetic", "--root", str(scenarios), "--tracker", "mil",
                 "--out", str(out), "--ray-address", "local", "--through-link", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert not ray.is_initialized()  # the instance this run started was shut down
    assert {r["sequence"]: r["status"] for r in data["runs"]} == {"one": "done", "two": "done"}
    for name in ("one", "two"):
        assert len(read_result_boxes(out / f"{name}.txt")) == 20
        assert data["through_link"][name]["setpoints_received"] > 0
    assert data["trackers"][0]["overall"]["auc"] > 0.0
