"""``sglafollow benchmark`` / :mod:`sim_replay.benchmarking.benchmark` with the real OpenCV MIL tracker on generated JPEGs."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from app.cli import main
from sim_replay.benchmarking.benchmark import BenchmarkConfig, run_benchmark
from sim_replay.datasets import DatasetError, load_dataset
from sim_replay.evaluation.results_io import read_result_boxes, read_values
from tracker.interface import Tracker, TrackResult
from tracker.spec import TrackerSpec


class TemplateMatchTracker(Tracker):
    """Deterministic test tracker: normalised cross-correlation of the first frame's patch over the whole frame
    (a real tracker, unlike OpenCV's MIL whose sampling is not reproducible run to run)."""

    name = "ncc"

    def initialize(self, frame, box_xywh):
        x, y, w, h = (int(round(v)) for v in box_xywh)
        self.size = (w, h)
        self.template = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)[y:y + h, x:x + w].copy()

    def track(self, frame, prior_box=None):
        res = cv2.matchTemplate(cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY), self.template, cv2.TM_CCOEFF_NORMED)
        _, peak, _, (x, y) = cv2.minMaxLoc(res)
        return TrackResult(box_xywh=(float(x), float(y), float(self.size[0]), float(self.size[1])),
                           score=float(peak), latency_ms={"total": 0.0})


def make_template_tracker() -> Tracker:
    return TemplateMatchTracker()


@pytest.fixture
def otb_root(layouts):
    return layouts.otb_like("otb", {"Basket": 8, "Car": 6, "Dog": 5})


def test_runs_writes_results_and_evaluates(otb_root, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["benchmark", "--dataset", "otb", "--root", str(otb_root), "--tracker", "mil", "--out", str(out),
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for name, n in (("Basket", 8), ("Car", 6), ("Dog", 5)):
        boxes = read_result_boxes(out / f"{name}.txt")
        assert boxes.shape == (n, 4)
        np.testing.assert_allclose(boxes[0], [10, 12, 14, 12])  # frame 0 is the init box
        times = read_values(out / f"{name}_time.txt")
        assert len(times) == n and (times >= 0).all()
        assert read_values(out / f"{name}_score.txt")[0] == 1.0
    assert [r["status"] for r in data["runs"]] == ["done"] * 3
    assert data["fps"] > 0 and 0 <= data["trackers"][0]["overall"]["auc"] <= 1
    # the target moves slowly and is well textured: MIL follows it
    assert data["trackers"][0]["overall"]["precision_20px"] > 0.8


def test_resume_skips_complete_and_redoes_partial(otb_root, tmp_path):
    out = tmp_path / "out"
    ds = load_dataset("otb", otb_root)
    cfg = BenchmarkConfig(tracker=TrackerSpec("mil"))
    run_benchmark(ds, out, cfg)
    reference = (out / "Car.txt").read_text()
    # a complete result (sentinel content) must be kept; a partial one must be redone
    sentinel = "".join("1.0000,2.0000,3.0000,4.0000\n" for _ in range(8))
    (out / "Basket.txt").write_text(sentinel)
    (out / "Car.txt").write_text("\n".join(reference.splitlines()[:3]) + "\n")
    (out / "Dog_time.txt").unlink()
    summary = run_benchmark(ds, out, cfg)
    assert {r.name: r.status for r in summary.runs} == {"Basket": "resumed", "Car": "done", "Dog": "done"}
    assert (out / "Basket.txt").read_text() == sentinel
    assert len((out / "Car.txt").read_text().splitlines()) == 6 and len(reference.splitlines()) == 6
    assert len(read_values(out / "Dog_time.txt")) == 5
    assert np.isfinite(summary.fps)


@pytest.mark.slow
def test_two_workers_give_the_same_results_as_one(otb_root, tmp_path):
    ds = load_dataset("otb", otb_root)
    s1 = run_benchmark(ds, tmp_path / "w1", BenchmarkConfig(tracker_factory=make_template_tracker, workers=1))
    s2 = run_benchmark(ds, tmp_path / "w2", BenchmarkConfig(tracker_factory=make_template_tracker, workers=2))
    assert [r.name for r in s1.runs] == ["Basket", "Car", "Dog"]
    assert [r.name for r in s2.runs] == ["Basket", "Car", "Dog"] and all(r.status == "done" for r in s2.runs)
    for name in ("Basket", "Car", "Dog"):
        assert (tmp_path / "w1" / f"{name}.txt").read_text() == (tmp_path / "w2" / f"{name}.txt").read_text()
        assert (tmp_path / "w1" / f"{name}_score.txt").read_text() == \
            (tmp_path / "w2" / f"{name}_score.txt").read_text()
    # and the tracker really tracked the moving target (x grows 2 px per frame)
    np.testing.assert_allclose(read_result_boxes(tmp_path / "w2" / "Basket.txt")[:, 0], 10 + 2 * np.arange(8))


@pytest.mark.slow
def test_unreadable_frame_stops_or_is_skipped(otb_root, tmp_path, capsys):
    (otb_root / "Car" / "img" / "0004.jpg").write_bytes(b"\x00garbage")
    ds = load_dataset("otb", otb_root)
    with pytest.raises(DatasetError, match=r"Car: cannot read image .*0004\.jpg"):
        run_benchmark(ds, tmp_path / "a", BenchmarkConfig(tracker=TrackerSpec("mil")))
    with pytest.raises(DatasetError, match=r"Car: cannot read image"):
        run_benchmark(ds, tmp_path / "p", BenchmarkConfig(tracker=TrackerSpec("mil"), workers=2))
    out = tmp_path / "b"
    assert main(["benchmark", "--dataset", "otb", "--root", str(otb_root), "--tracker", "mil", "--out", str(out),
                 "--skip-bad", "--workers", "2"]) == 0
    cap = capsys.readouterr()
    assert "Car: FAILED, skipped" in cap.err and "0004.jpg" in cap.err
    assert not (out / "Car.txt").exists() and (out / "Dog.txt").exists()
    assert "2 sequences" in cap.out or "2 sequences" in cap.err


def test_sequence_selection_and_user_errors(otb_root, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["benchmark", "--dataset", "otb", "--root", str(otb_root), "--tracker", "mil", "--out", str(out),
                 "--sequences", "Dog"]) == 0
    assert sorted(p.name for p in out.glob("*.txt")) == ["Dog.txt", "Dog_score.txt", "Dog_time.txt"]
    capsys.readouterr()
    assert main(["benchmark", "--dataset", "otb", "--root", str(otb_root), "--out", str(out),
                 "--checkpoint", str(tmp_path / "missing.pth.tar")]) == 2
    assert "checkpoint not found" in capsys.readouterr().err
    assert main(["benchmark", "--dataset", "otb", "--root", str(otb_root), "--tracker", "mil", "--out", str(out),
                 "--workers", "0"]) == 2
    assert "--workers must be at least 1" in capsys.readouterr().err


@pytest.mark.slow
def test_benchmark_with_nano(otb_root, nano_models_dir, tmp_path, capsys):
    """``benchmark --tracker nano`` (the spec travels into BenchmarkConfig, two worker processes build it)."""
    out = tmp_path / "nano"
    assert main(["benchmark", "--dataset", "otb", "--root", str(otb_root), "--tracker", "nano", "--nano-models",
                 str(nano_models_dir), "--workers", "2", "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [r["status"] for r in data["runs"]] == ["done"] * 3
    assert data["trackers"][0]["name"] == "nano"
    assert data["trackers"][0]["overall"]["precision_20px"] > 0.8
    scores = read_values(out / "Basket_score.txt")
    assert ((scores >= 0) & (scores <= 1)).all() and len(set(scores[1:].round(6))) > 1  # the tracker's own score
