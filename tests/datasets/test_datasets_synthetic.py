"""The ``synthetic`` dataset format: rendered scenarios with exact ground truth, attributes, seeds, options."""
from __future__ import annotations

import pickle

import numpy as np
import pytest

from app.cli import main
from sim_replay.datasets import FORMATS, DatasetError, load_dataset
from sim_replay.datasets.synthetic import ATTRIBUTE_NAMES, SyntheticSequence, sequence_attributes
from sim_replay.synthetic.scenario import builtin_scenarios

SCENARIO = """
description = "test: a car drives under a bridge"
duration_s = 4.0
seed = 3

[camera]
width_px = 160
height_px = 96
fps = 10.0

[[targets]]
kind = "car"
waypoints = [[0, 0], [200, 0]]
speeds = [[0, 6.0]]
"""


def _frames(seq):
    return np.stack([seq.frame(i) for i in range(seq.num_frames)])


@pytest.fixture(scope="module")
def small_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("scenarios")
    (root / "car.toml").write_text(SCENARIO)
    sub = root / "more"
    sub.mkdir()
    (sub / "second.toml").write_text(SCENARIO.replace("seed = 3", "seed = 4").replace("6.0", "9.0")
                                     + '\n[[targets]]\nkind = "car"\nrole = "distractor"\n'
                                       'waypoints = [[30, -40], [30, 60]]\nspeeds = [[0, 8.0]]\n')
    return root


def test_registered_and_builtins_are_the_sequences():
    assert "synthetic" in FORMATS
    d = load_dataset("synthetic", None, sequences=["straight_road"], options={"max_frames": 3})
    assert [s.name for s in d] == ["straight_road"]
    seq = d.sequences[0]
    assert isinstance(seq, SyntheticSequence) and seq.frame_paths is None
    assert seq.num_frames == 3 and seq.fps == 15.0
    img = seq.frame(0)
    assert img.dtype == np.uint8 and img.shape == (360, 640, 3)
    with pytest.raises(DatasetError, match="unknown sequence"):
        load_dataset("synthetic", None, sequences=["nope"], options={"max_frames": 2})
    assert set(builtin_scenarios()) >= {"straight_road", "occlusion_bridge"}


@pytest.mark.slow
def test_root_scenarios_whole_duration_gt_and_attributes(small_root):
    d = load_dataset("synthetic", small_root)
    assert [s.name for s in d] == ["car", "second"]  # names from the files, found recursively
    car = d.get("car")
    assert car.num_frames == 40  # duration_s 4 x 10 fps
    assert car.valid[0] and np.isfinite(car.ground_truth[car.valid]).all()
    assert np.isnan(car.ground_truth[~car.valid]).all()
    # The exact box lies inside the image and around the red car's pixels.
    x, y, w, h = car.ground_truth[0]
    assert 0 <= x and 0 <= y and x + w <= 160 and y + h <= 96 and w > 2 and h > 2
    img = car.frame(0).astype(int)
    red = (img[..., 0] - img[..., 1] > 60)
    ys, xs = np.nonzero(red)
    assert red.sum() > 4 and x - 1 <= xs.min() and xs.max() <= x + w + 1 and y - 1 <= ys.min() <= ys.max() <= y + h + 1
    assert set(car.attributes) == set(ATTRIBUTE_NAMES)
    assert car.attributes["Similar Object"] is False
    assert d.get("second").attributes["Similar Object"] is True
    assert set(d.attribute_names) == set(ATTRIBUTE_NAMES)


@pytest.mark.slow
def test_deterministic_for_a_seed_and_different_for_another(small_root):
    a = load_dataset("synthetic", small_root, sequences=["car"], options={"seed": 5, "max_frames": 6}).sequences[0]
    b = load_dataset("synthetic", small_root, sequences=["car"], options={"seed": 5, "max_frames": 6}).sequences[0]
    c = load_dataset("synthetic", small_root, sequences=["car"], options={"seed": 6, "max_frames": 6}).sequences[0]
    assert np.array_equal(_frames(a), _frames(b))
    assert np.array_equal(a.ground_truth, b.ground_truth, equal_nan=True)
    assert not np.array_equal(_frames(a), _frames(c))
    assert a.scenario.seed == 5 and c.scenario.seed == 6
    # Pickling (worker processes, Ray tasks) sends the recipe and re-renders the same frames.
    blob = pickle.dumps(a)
    assert len(blob) < 100_000
    again = pickle.loads(blob)
    assert np.array_equal(_frames(again), _frames(a)) and again.attributes == a.attributes


def test_attribute_definitions_on_hand_made_truth():
    gt = np.array([[10, 10, 10, 10], [15, 10, 10, 10], [np.nan] * 4, [60, 10, 30, 30]], float)
    in_frame = np.array([1.0, 1.0, 0.0, 1.0])
    occluded = np.array([0.0, 0.3, 0.0, 0.0])
    a = sequence_attributes(gt, in_frame, occluded, distractor_seen=False)
    assert a == {"Scale Variation": True, "Aspect Ratio Change": False, "Fast Motion": False,
                 "Full Occlusion": False, "Partial Occlusion": True, "Out-of-View": True, "Similar Object": False}
    gt2 = np.array([[10, 10, 10, 10], [35, 10, 10, 30]], float)
    a2 = sequence_attributes(gt2, np.ones(2), np.array([0.0, 0.95]), distractor_seen=True)
    assert a2["Fast Motion"] and a2["Aspect Ratio Change"] and a2["Full Occlusion"] and a2["Similar Object"]
    assert not a2["Scale Variation"] and not a2["Partial Occlusion"] and not a2["Out-of-View"]


def test_bad_options_and_roots(tmp_path):
    with pytest.raises(DatasetError, match="seed must be an integer >= 0"):
        load_dataset("synthetic", None, options={"seed": -1})
    with pytest.raises(DatasetError, match="max_frames must be an integer >= 1"):
        load_dataset("synthetic", None, options={"max_frames": 0})
    with pytest.raises(DatasetError, match="unknown option"):
        load_dataset("synthetic", None, options={"frames": 3})
    with pytest.raises(DatasetError, match="no scenario .toml files"):
        load_dataset("synthetic", tmp_path)
    with pytest.raises(DatasetError, match="not a folder"):
        load_dataset("synthetic", tmp_path / "missing")
    (tmp_path / "bad.toml").write_text(SCENARIO.replace("fps = 10.0", "fps = -1.0"))
    (tmp_path / "good.toml").write_text(SCENARIO)
    with pytest.raises(DatasetError, match=r"bad.*camera.fps"):
        load_dataset("synthetic", tmp_path, options={"max_frames": 2})
    d = load_dataset("synthetic", tmp_path, skip_bad=True, options={"max_frames": 2})
    assert [s.name for s in d] == ["good"] and d.skipped[0][0] == "bad"


def test_cli_options_rejected_for_other_formats(tmp_path, capsys):
    assert main(["evaluate", "--dataset", "otb", "--root", str(tmp_path), "--results", str(tmp_path),
                 "--seed", "3"]) == 2
    assert "--seed applies only to --dataset synthetic" in capsys.readouterr().err
