"""Scoring result folders (ours and another tracker's raw results), ``sglafollow evaluate`` tables/JSON/PNGs."""
from __future__ import annotations

import json

import numpy as np
import pytest

from app.cli import main
from dataset_layouts import moving_boxes
from sim_replay.datasets import load_dataset
from sim_replay.evaluation import (InvalidGTPolicy, ResultsError, evaluate_results, find_result_file,
                                   format_tables, is_complete, write_sequence_results)


def _results(folder, ds, shift=0.0, sep=",", prefix=""):
    folder.mkdir(parents=True, exist_ok=True)
    for s in ds:
        boxes = s.ground_truth.copy()
        boxes[1:, 0] += shift
        (folder / f"{prefix}{s.name}.txt").write_text("".join(sep.join(f"{v:g}" for v in b) + "\n" for b in boxes))


def test_write_and_read_back_and_completeness(tmp_path):
    boxes = moving_boxes(4)
    write_sequence_results(tmp_path, "s", boxes, np.full(4, 0.01), np.ones(4))
    assert (tmp_path / "s.txt").read_text().splitlines()[0] == "10.0000,12.0000,14.0000,12.0000"
    assert is_complete(tmp_path, "s", 4) and not is_complete(tmp_path, "s", 5)
    assert not list(tmp_path.glob("*.tmp"))
    (tmp_path / "s.txt").write_text("1,2,3,4\n1,2,3,4\n")  # partially written
    assert not is_complete(tmp_path, "s", 4)


def test_scores_our_folder_and_another_trackers_raw_results(layouts, tmp_path):
    ds = load_dataset("otb", layouts.otb_like("otb", {"Basket": 6, "Car": 5}))
    _results(tmp_path / "ours", ds)                                   # perfect
    _results(tmp_path / "official_raw", ds, shift=5.0, sep="\t", prefix="uav_")   # tab separated, prefixed
    assert find_result_file(tmp_path / "official_raw", "Car").name == "uav_Car.txt"
    rep = evaluate_results(ds, {"ours": tmp_path / "ours", "other": tmp_path / "official_raw"})
    ours, other = rep.trackers
    assert ours.overall.auc == pytest.approx(20 / 21) and ours.overall.precision_20px == 1.0
    # other: x shifted 5 px on frames 1.. of 14x12 boxes: IoU 9*12 / (2*168 - 108) = 108/228, error 5 px
    iou = 108 / 228
    k = int(np.sum(np.arange(21) / 20 < iou))
    expected_auc = np.mean([((1 * 20) + (f - 1) * k) / (21 * f) for f in (6, 5)])
    assert other.overall.auc == pytest.approx(expected_auc)
    assert other.overall.precision_20px == 1.0 and other.overall.precision_curve[4] == pytest.approx(
        np.mean([1 / 6, 1 / 5]))
    assert other.per_sequence["Car"].auc == pytest.approx((20 + 4 * k) / (21 * 5))
    text = format_tables(rep, per_sequence=True)
    assert "ours" in text and "other" in text and "Basket" in text


def test_missing_and_short_results(layouts, tmp_path):
    ds = load_dataset("otb", layouts.otb_like("otb", {"Basket": 6, "Car": 5}))
    _results(tmp_path / "r", ds)
    (tmp_path / "r" / "Car.txt").unlink()
    with pytest.raises(ResultsError, match=r"no result for sequence Car .*Car\.txt"):
        evaluate_results(ds, {"r": tmp_path / "r"})
    rep = evaluate_results(ds, {"r": tmp_path / "r"}, skip_missing=True)
    assert rep.sequences == ["Basket"] and rep.missing == {"r": ["Car"]}
    (tmp_path / "r" / "Basket.txt").write_text("1,2,3,4\n")     # frames 1..5 missing: failures, not an error
    short = evaluate_results(ds, {"r": tmp_path / "r"}, skip_missing=True).trackers[0]
    assert short.overall.auc == pytest.approx(20 / 21 / 6) and short.missing_rows == 5
    assert "5 frame(s) past the end of their result file" in format_tables(
        evaluate_results(ds, {"r": tmp_path / "r"}, skip_missing=True))
    (tmp_path / "r" / "Basket.txt").write_bytes(b"1,2,3,4\n\xff\xfe\n")
    with pytest.raises(ResultsError, match=r"result file: cannot read annotation file .*Basket\.txt"):
        evaluate_results(ds, {"r": tmp_path / "r"}, skip_missing=True)
    with pytest.raises(ResultsError, match="not found"):
        evaluate_results(ds, {"x": tmp_path / "nope"})


def test_nan_missing_and_unreadable_result_boxes_are_failures(layouts, tmp_path, capsys):
    """Issue 15 defect 5: an all-NaN result scored like the exact ground truth (the previous box was repeated)."""
    root = layouts.otb_like("otb", {"Basket": 6, "Car": 5})
    ds = load_dataset("otb", root)
    _results(tmp_path / "exact", ds)
    _results(tmp_path / "wrong", ds, shift=40.0)                     # every later box misses the target
    (tmp_path / "nan").mkdir()
    for s in ds:
        (tmp_path / "nan" / f"{s.name}.txt").write_text("NaN,NaN,NaN,NaN\n" * s.num_frames)
    _results(tmp_path / "partly", ds)
    basket = (tmp_path / "partly" / "Basket.txt").read_text().splitlines()
    basket[2], basket[3], basket[4] = "nan,nan,nan,nan", "", "12,abc,14,12"     # NaN, blank, not a number
    (tmp_path / "partly" / "Basket.txt").write_text("\n".join(basket[:5]) + "\n")   # frame 5: missing row
    car = (tmp_path / "partly" / "Car.txt").read_text().splitlines()
    car[1], car[2] = "20,13,0,12", "20,13,14,-1"                     # non-positive sizes
    (tmp_path / "partly" / "Car.txt").write_text("\n".join(car) + "\n")
    rep = evaluate_results(ds, {n: tmp_path / n for n in ("exact", "wrong", "nan", "partly")})
    exact, wrong, nan, partly = (t.overall for t in rep.trackers)
    assert exact.auc == pytest.approx(20 / 21)
    # all-NaN = lost right after frame 0 = the 40-px-off boxes: only frame 0 scores
    only_first = np.mean([20 / 21 / 6, 20 / 21 / 5])
    assert nan.auc == pytest.approx(only_first) and wrong.auc == pytest.approx(only_first)
    assert nan.precision_20px == pytest.approx(np.mean([1 / 6, 1 / 5])) and nan.num_failed_predictions == 9
    # partly: Basket frames 0, 1 exact, 2..5 failed; Car frames 0, 3, 4 exact, 1, 2 failed
    assert rep.trackers[3].per_sequence["Basket"].auc == pytest.approx(2 / 6 * 20 / 21)
    assert rep.trackers[3].per_sequence["Car"].auc == pytest.approx(3 / 5 * 20 / 21)
    assert partly.num_failed_predictions == 6
    t = rep.trackers[3]
    assert (t.unreadable_lines, t.missing_rows) == (2, 1)
    assert t.first_problem.endswith("Basket.txt line 4: expected 4 values x,y,w,h, got 0 ('')")
    argv = ["evaluate", "--dataset", "otb", "--root", str(root)]
    for n in ("exact", "nan", "partly"):
        argv += ["--results", str(tmp_path / n)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    rows = {ln.split()[0]: ln.split()[1:] for ln in out.splitlines()[2:5]}
    assert rows["exact"][0] == "95.2" and rows["nan"][0] == f"{only_first * 100:.1f}" == "17.5"
    assert "note: nan: 9 of 11 frames with ground truth have no valid box" in out
    assert "note: partly: 6 of 11" in out and "2 unreadable line(s), first " in out and "exact" not in out.split("note")[1]
    assert main(argv + ["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["trackers"][2]["missing_rows"] == 1 and data["trackers"][1]["overall"]["num_failed_predictions"] == 9


def test_per_attribute_scores_and_default_policy(layouts, tmp_path):
    root = layouts.uav123("UAV123_10fps", {"uav6": ("uav6", 1, 37), "uav2": ("uav2", 1, 45)})
    att = root / "anno" / "UAV123_10fps" / "att"
    att.mkdir()
    (att / "uav6.txt").write_text("1,0,0,0,0,0,0,0,0,0,0,0\n")
    (att / "uav2.txt").write_text("1,0,0,0,1,0,0,0,0,0,0,0\n")
    gt = root / "anno" / "UAV123_10fps" / "uav2.txt"
    lines = gt.read_text().splitlines()
    lines[10] = "NaN,NaN,NaN,NaN"
    gt.write_text("\n".join(lines) + "\n")
    ds = load_dataset("uav123_10fps", root, sequences=["uav6", "uav2"])
    _results(tmp_path / "r", ds)
    rep = evaluate_results(ds, {"r": tmp_path / "r"})
    assert rep.policy is InvalidGTPolicy.UAV_TOOLKIT
    t = rep.trackers[0]
    assert t.per_attribute["Scale Variation"].num_sequences == 2
    assert t.per_attribute["Full Occlusion"].num_sequences == 1 and "Low Resolution" not in t.per_attribute
    # uav2: 44 valid of 45 frames, perfect boxes -> success 44/45 below threshold 1, precision 1
    assert t.per_sequence["uav2"].success_curve[0] == pytest.approx(44 / 45)
    assert t.per_sequence["uav2"].precision_20px == 1.0
    ex = evaluate_results(ds, {"r": tmp_path / "r"}, policy=InvalidGTPolicy.EXCLUDE)
    assert ex.trackers[0].per_sequence["uav2"].success_curve[0] == 1.0


def test_cli_evaluate_tables_json_and_plots(layouts, tmp_path, capsys):
    root = layouts.otb_like("otb", {"Basket": 6, "Car": 5})
    ds = load_dataset("otb", root)
    _results(tmp_path / "ours", ds)
    _results(tmp_path / "theirs", ds, shift=5.0, sep=" ")
    plots = tmp_path / "plots"
    argv = ["evaluate", "--dataset", "otb", "--root", str(root), "--results", str(tmp_path / "ours"),
            "--results", str(tmp_path / "theirs"), "--names", "SGLATrack", "Baseline"]
    assert main(argv + ["--plots", str(plots)]) == 0
    out = capsys.readouterr().out
    assert "SGLATrack" in out and "Baseline" in out and "AUC" in out and "95.2" in out
    for png in ("success.png", "precision.png", "norm_precision.png"):
        assert (plots / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    saved = json.loads((plots / "report.json").read_text())
    assert [t["name"] for t in saved["trackers"]] == ["SGLATrack", "Baseline"]
    assert main(argv + ["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["trackers"][0]["overall"]["auc"] == pytest.approx(20 / 21)
    assert len(data["trackers"][1]["overall"]["success_curve"]) == 21
    assert data["invalid_gt_policy"] == "exclude" and set(data["trackers"][0]["per_sequence"]) == {"Basket", "Car"}
    assert main(argv[:-3] + ["--names", "a"]) == 2
    assert "--names gives 1 names for 2" in capsys.readouterr().err
