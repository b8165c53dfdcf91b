"""Search-space and objective files: the built-ins load, every mistake is a clear error naming file, key and
value, and the command refuses bad files before any flight (exit 2, no traceback)."""
from __future__ import annotations

import pytest

from app.cli import main
from control.config import ControlConfig
from sim_replay.tuning.metrics import CLOSED_LOOP_METRICS
from sim_replay.tuning.objective import ObjectiveError, load_objective
from sim_replay.tuning.offline import OFFLINE_METRICS
from sim_replay.tuning.space import SpaceError, apply_values, load_space
from tune_helpers import write


def test_the_built_in_spaces_and_objectives_load():
    space = load_space(None)
    keys = {p.key for p in space.searched}
    # The yaw, gimbal and distance loops and the filter noise.
    assert {"yaw.pid.kp", "gimbal.pid.kp", "follow.forward_pid.kp", "filter.measurement_std_px"} <= keys
    offline = load_space(None, offline=True)
    assert all(p.key.startswith(("filter.", "state_machine.")) for p in offline.params)
    objective = load_objective(None, CLOSED_LOOP_METRICS)
    assert objective.weights["centring_error_mean_fraction"] > 0 and not objective.multi.enabled
    assert objective.prunes and objective.directions == ["minimize"]
    assert load_objective(None, OFFLINE_METRICS, offline=True).weights["filtered_iou_loss"] > 0


def test_a_space_file_with_every_kind_of_parameter(tmp_path):
    p = write(tmp_path / "space.toml", """
[yaw.pid.kp]
low = 0.3
high = 4
log = true
[state_machine.acquire_frames]
low = 2
high = 10
step = 2
[gimbal.mode]
choices = ["rate", "angle"]
[filter.rotation_compensation]
choices = [true, false]
[yaw.pid]
ki = { fixed = 0 }
""")
    space = load_space(p)
    kinds = {q.key: q.kind for q in space.params}
    assert kinds == {"yaw.pid.kp": "float", "state_machine.acquire_frames": "int", "gimbal.mode": "categorical",
                     "filter.rotation_compensation": "categorical", "yaw.pid.ki": "fixed"}
    assert space.fixed_values() == {"yaw.pid.ki": 0.0}
    by_key = {q.key: q for q in space.params}
    kp = by_key["yaw.pid.kp"]
    assert kp.low == 0.3 and kp.high == 4.0 and kp.log
    assert by_key["state_machine.acquire_frames"].contains(6) and not by_key["state_machine.acquire_frames"].contains(5)


@pytest.mark.parametrize("text, message", [
    ("[yaw.pid.kpp]\nlow = 0.1\nhigh = 1\n", "yaw.pid.kpp: unknown key (did you mean 'yaw.pid.kp'?)"),
    ("[yaww.pid.kp]\nlow = 0.1\nhigh = 1\n", "yaww: unknown key (did you mean 'yaw'?)"),
    ("[yaw.pid.kp]\nlow = 3\nhigh = 0.3\n", "yaw.pid.kp: low = 3 must be below high = 0.3"),
    ("[yaw.pid.kp]\nlow = 0\nhigh = 1\nlog = true\n", "yaw.pid.kp: log = true needs low > 0, got low = 0"),
    ("[yaw.pid.kp]\nlow = -1\nhigh = 1\n", "yaw.pid.kp: low = -1 is out of range (must be >= 0 and <= 100)"),
    ("[yaw.pid.kp]\nlow = 1\nhigh = 1e9\n", "yaw.pid.kp: high = 1e+09 is out of range (must be >= 0 and <= 100)"),
    ("[state_machine.acquire_frames]\nlow = 1.5\nhigh = 4\n",
     "state_machine.acquire_frames: low = 1.5 has the wrong type (expected an integer)"),
    ("[yaw.pid.kp]\nlow = 'a'\nhigh = 1\n", "yaw.pid.kp: low = 'a' has the wrong type (expected a number)"),
    ("[gimbal.mode]\nchoices = ['rate', 'rat']\n",
     "gimbal.mode: choices = 'rat' is out of range (must be one of: rate, angle)"),
    ("[yaw.enabled]\nlow = 0\nhigh = 1\n", "yaw.enabled: a true/false key takes choices = [...] or fixed"),
    ("[yaw.pid.kp]\nlo = 0.1\nhigh = 1\n", "yaw.pid.kp: unknown field 'lo' (did you mean 'low'?)"),
    ("[yaw.pid.kp]\nlow = 0.1\n", "yaw.pid.kp: a range needs both low and high (high is missing)"),
    ("[yaw.pid.kp]\nlow = 0.1\nhigh = 1\nfixed = 2\n", "yaw.pid.kp: give exactly one of low/high"),
    ("[yaw.pid.kp]\nlow = 1\nhigh = 2\nlog = true\nstep = 0.1\n", "step cannot be combined with log = true"),
    ("[yaw.pid]\nkp = 1.0\n", "yaw.pid: is a table of keys, not a key"),
    ("[follow.desired_distance_m]\nlow = 5\nhigh = 10\n", "follow.desired_distance_m: is set by each scenario"),
    ("[yaw.pid.kp]\nfixed = 1.0\n", "no parameter to search"),
    ("[yaw.pid.kp\nlow = 1\n", "not valid TOML"),
])
def test_bad_space_files_are_clear_errors(tmp_path, text, message):
    p = write(tmp_path / "space.toml", text)
    with pytest.raises(SpaceError) as err:
        load_space(p)
    assert message in str(err.value) and str(p) in str(err.value)


def test_offline_spaces_hold_only_filter_and_state_machine_keys(tmp_path):
    p = write(tmp_path / "space.toml", "[yaw.pid.kp]\nlow = 0.5\nhigh = 2\n")
    with pytest.raises(SpaceError, match=r"yaw.pid.kp: offline tuning \(--records\) can only tune filter"):
        load_space(p, offline=True)


def test_every_value_of_a_space_is_checked_by_the_configuration_rules():
    """Range endpoints pass the key's own check; a combination breaking a cross-key rule is refused when a
    trial applies it (that trial fails; the study goes on)."""
    base = ControlConfig()
    assert apply_values(base, {"yaw.pid.kp": 3.0}, "t").yaw.pid.kp == 3.0
    with pytest.raises(ValueError, match="track_min_score: 0.8 must not exceed state_machine.acquire_min_score"):
        apply_values(base, {"state_machine.track_min_score": 0.8}, "trial 3")


@pytest.mark.parametrize("text, message", [
    ("[weights]\ncentring_eror_mean_fraction = 1.0\n",
     "weights.centring_eror_mean_fraction: unknown metric 'centring_eror_mean_fraction' "
     "(did you mean 'centring_error_mean_fraction'?)"),
    ("[weights]\nlost_episodes = -1\n", "weights.lost_episodes: -1 is not a weight (a number >= 0)"),
    ("[weights]\nlost_episodes = true\n", "weights.lost_episodes: True is not a weight"),
    ("[weights]\nlost_episodes = 0\n", "weights: at least one metric needs a weight > 0"),
    ("[weight]\nlost_episodes = 1\n", "weight: unknown key (did you mean 'weights'?)"),
    ("[multi_objective]\nenabled = true\nmetrics = ['centring_error_mean_fraction', 'jerk']\n",
     "multi_objective.metrics[1]: unknown metric 'jerk'"),
    ("[multi_objective]\nenabled = true\nmetrics = ['lost_episodes']\n",
     "multi_objective.metrics: expected a list of two metric names"),
    ("[pruning]\ncheckpoints_per_flight = 0\n", "pruning.checkpoints_per_flight: 0 must be >= 1"),
    ("[pruning]\npercentile = 100\n", "pruning.percentile: 100 must be between 0 and 100"),
    ("[pruning]\nstartup_trials = 'five'\n", "pruning.startup_trials: 'five' has the wrong type (expected an integer)"),
])
def test_bad_objective_files_are_clear_errors(tmp_path, text, message):
    p = write(tmp_path / "objective.toml", text)
    with pytest.raises(ObjectiveError) as err:
        load_objective(p, CLOSED_LOOP_METRICS)
    assert message in str(err.value) and str(p) in str(err.value)


def test_an_objective_file_replaces_the_tables_it_gives_and_scores_the_weighted_sum(tmp_path):
    p = write(tmp_path / "objective.toml", "[weights]\ncentring_error_mean_fraction = 2.0\nlost_episodes = 0.5\n")
    objective = load_objective(p, CLOSED_LOOP_METRICS)
    assert objective.weights == {"centring_error_mean_fraction": 2.0, "lost_episodes": 0.5}
    assert objective.pruning.checkpoints_per_flight == 4  # the default table
    assert objective.score({"centring_error_mean_fraction": 0.1, "lost_episodes": 2.0, "lost_time_s": 9.0}) == \
        pytest.approx(2.0 * 0.1 + 0.5 * 2.0)
    with pytest.raises(ObjectiveError, match="unknown metric 'centring_error_mean_fraction'.*filtered_iou_loss"):
        load_objective(p, OFFLINE_METRICS, offline=True)


@pytest.mark.parametrize("option, name, text, message", [
    ("--space", "space.toml", "[yaw.pid.kp]\nlow = 0\nhigh = 1\nlog = true\n", "log = true needs low > 0"),
    ("--space", "space.toml", "[gimbal.pid.kpp]\nlow = 1\nhigh = 2\n", "did you mean 'gimbal.pid.kp'?"),
    ("--objective", "objective.toml", "[weights]\ncentring = 1\n", "unknown metric 'centring'"),
    ("--base-config", "base.toml", "[yaw.pid]\nkp = -1\n", "yaw.pid.kp: -1 is out of range"),
])
def test_the_command_refuses_bad_files_before_flying(tmp_path, capsys, scenario_files, option, name, text, message):
    bad = write(tmp_path / name, text)
    out = tmp_path / "out"
    code = main(["tune", "--scenarios", str(scenario_files[0]), "--trials", "2", option, str(bad),
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and message in err and str(bad) in err and "Traceback" not in err
    assert not (out / "study.db").exists()


@pytest.mark.parametrize("argv, message", [
    (["--trials", "0"], "--trials must be at least 1"),
    (["--workers", "2", "--ray-address", "local"], "--workers and --ray-address exclude each other"),
    (["--duration", "-1"], "--duration must be a finite number > 0"),
    (["--holdout", "SCENARIO"], "--holdout must not repeat tuned scenarios"),
    (["--holdout", "no_such_scenario"], "unknown scenario 'no_such_scenario'"),
])
def test_bad_options_are_clear_errors(tmp_path, capsys, scenario_files, argv, message):
    argv = [str(scenario_files[0]) if a == "SCENARIO" else a for a in argv]
    code = main(["tune", "--scenarios", str(scenario_files[0]), *argv, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err


def test_no_completed_trial_is_a_non_zero_exit(tmp_path, capsys):
    """Every trial failed (or was pruned): no best configuration, so tune must not report success (issue 15)."""
    from app.commands.tune import _print_result
    from sim_replay.tuning.session import TuneResult

    result = TuneResult(counted_before=0, ran=3, best=None, best_config=None, trials_csv=tmp_path / "trials.csv",
                        plots=[], comparison=None, notes=["no trial completed: no best configuration and no comparison"])
    assert _print_result(result, tmp_path, ["score"]) == 1
    captured = capsys.readouterr()
    assert "sglafollow: error: tune: no trial of the study completed" in captured.err
    assert str(tmp_path / "trials.csv") in captured.err and "best trial" not in captured.out
