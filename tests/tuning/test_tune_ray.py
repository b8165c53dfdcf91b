"""`sglafollow tune --ray-address local`: the same study through Ray Tune (Ray's OptunaSearch over the same
storage, the same trial function in Ray workers), with a trial that fails recorded as failed."""
from __future__ import annotations

import json

import optuna
import pytest

from app.cli import main
from tune_helpers import trial_rows, write

pytest.importorskip("ray.tune", reason="ray[tune] is not installed (pip install sglafollow[cluster])")

# The base configuration flies lower than the scenario (15 m) allows: trial 0, which runs it, fails inside the
# trial (the scenario's height is outside the limits); the space's other heights are fine.
LOW_CEILING = "[follow]\ndistance_source = 'ground_plane'\n[limits]\nmax_height_m = 12.0\n"
HEIGHT_SPACE = """
[limits.max_height_m]
low = 12.0
high = 400.0
log = true

[yaw.pid.kp]
low = 0.8
high = 3.0
"""


@pytest.mark.slow
def test_ray_local_mode_runs_trials_and_records_a_failed_one(tmp_path, capsys, scenario_files):
    out = tmp_path / "out"
    code = main(["tune", "--scenarios", str(scenario_files[0]), "--holdout", "none", "--trials", "3",
                 "--ray-address", "local", "--base-config", str(write(tmp_path / "base.toml", LOW_CEILING)),
                 "--space", str(write(tmp_path / "space.toml", HEIGHT_SPACE)), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    rows = trial_rows(out)
    assert [r["number"] for r in rows] == ["0", "1", "2"]
    assert rows[0]["state"] == "FAILED" and float(rows[0]["param.limits.max_height_m"]) == 12.0
    reason = rows[0]["failure_reason"]
    assert "height.desired_height_m: 15 is outside limits.min_height_m..limits.max_height_m" in reason
    complete = [r for r in rows if r["state"] == "COMPLETE"]
    assert complete and all(r["metric.centring_error_mean_fraction"] for r in complete)
    study = optuna.load_study(study_name="sglafollow-tune", storage=f"sqlite:///{out / 'study.db'}")
    assert "outside limits" in study.trials[0].user_attrs["failure_reason"]
    assert all(t.user_attrs["flights"][0]["name"] == "short/ardupilot"
               for t in study.trials if t.state.name == "COMPLETE")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["backend"] == "ray (local)" and (out / "best_config.toml").is_file()
    assert "Configuration for experiment" not in captured.out  # Ray's own lines go to stderr
