"""`sglafollow tune --records`: the filter and state machine tuned open loop against recorded flights (a
simulated flight's record, with and without its ground truth)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.cli import main
from app.flight_record import read_record
from control.config_io import load_config
from tune_helpers import trial_rows, write


@pytest.fixture(scope="module")
def records(tmp_path_factory, scenario_files) -> tuple[Path, Path]:
    """``(with_truth, without_truth)``: a replay of the short scenario, and the same record stripped of truth."""
    d = tmp_path_factory.mktemp("records")
    assert main(["replay", "--scenario", str(scenario_files[0]), "--no-video", "--quiet", "--out", str(d)]) == 0
    rec = d / "record.jsonl"
    lines = [json.loads(line) for line in rec.read_text().splitlines()]
    for obj in lines:
        obj.pop("truth", None)
    bare = d / "no_truth.jsonl"
    bare.write_text("".join(json.dumps(o) + "\n" for o in lines))
    return rec, bare


@pytest.mark.slow
def test_offline_tuning_of_a_record(tmp_path, capsys, records):
    out = tmp_path / "out"
    assert main(["tune", "--records", str(records[0]), "--trials", "8", "--workers", "1", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "not held out" in captured.out  # no --holdout records: the comparison says it is on the tuned ones
    rows = trial_rows(out)
    assert len(rows) == 8 and {r["state"] for r in rows} <= {"COMPLETE", "PRUNED"}
    assert rows[0]["state"] == "COMPLETE" and all(r.get("param.filter.measurement_std_px") for r in rows)
    assert {"metric.filtered_iou_loss", "metric.false_coasting_fraction"} <= set(rows[0])
    cfg = load_config(out / "best_config.toml")
    recorded = read_record(records[0]).header["control_config"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["setup"]["kind"] == "offline"
    best = summary["best"]["params"]
    assert cfg.filter.measurement_std_px == pytest.approx(best["filter.measurement_std_px"])
    # Keys outside the space keep the recorded flight's values.
    assert cfg.yaw.pid.kp == recorded["yaw"]["pid"]["kp"] and cfg.follow.desired_distance_m == 15.0
    comparison = json.loads((out / "comparison.json").read_text())
    assert comparison["tuned"]["mean_score"] <= comparison["base"]["mean_score"] + 1e-9


@pytest.mark.slow
def test_records_without_truth_leave_the_truth_metrics_out(tmp_path, capsys, records):
    out = tmp_path / "out"
    assert main(["tune", "--records", str(records[1]), "--trials", "2", "--workers", "1", "--holdout", "none",
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "the default objective leaves out false_coasting_fraction, false_following_fraction" in err
    summary = json.loads((out / "summary.json").read_text())
    assert "false_coasting_fraction" not in summary["setup"]["objective"]["weights"]
    assert all(float(r["metric.filtered_iou_loss"]) < 1.0 for r in trial_rows(out))  # scored against the tracker


@pytest.mark.parametrize("argv, message", [
    (["--objective", "OBJECTIVE"], "false_coasting_fraction need ground truth, which these records lack"),
    (["--space", "SPACE"], "yaw.pid.kp: offline tuning (--records) can only tune filter.* and state_machine.* keys"),
    (["--duration", "3"], "--duration and --personality are for closed-loop tuning"),
])
def test_offline_mistakes_are_clear_errors(tmp_path, capsys, records, argv, message):
    files = {"OBJECTIVE": write(tmp_path / "o.toml", "[weights]\nfalse_coasting_fraction = 1.0\n"),
             "SPACE": write(tmp_path / "s.toml", "[yaw.pid.kp]\nlow = 0.5\nhigh = 2.0\n")}
    argv = [str(files.get(a, a)) for a in argv]
    assert main(["tune", "--records", str(records[1]), *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
