"""`sglafollow tune` end to end on a short scenario, locally: a small study from poor gains finds better held-out
gains, writes its outputs, and its best configuration flies in `replay` and `run`; a failing replay is a
failed trial; an interrupted study resumes; a clearly bad trial is pruned; multi-objective reports a Pareto
front. Every flight is a real closed-loop replay against the mocked autopilot over loopback MAVLink."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import optuna
import pytest

from app.cli import main
from app.flight_record import read_record
from control.config import ControlConfig
from control.config_io import load_config
from sim_replay.mock_autopilot import MockAutopilot, MockConfig
from sim_replay.synthetic.open_loop import render_sequence
from sim_replay.synthetic.scenario import load_scenario
from tracker.spec import TrackerSpec
from tune_helpers import POOR_CONFIG, SMALL_SPACE, trial_rows, write


@pytest.fixture(scope="module")
def poor_study(tmp_path_factory, scenario_files) -> Path:
    """Five trials (two worker processes) from a deliberately poor configuration, compared on a held-out
    scenario; returns the output folder."""
    d = tmp_path_factory.mktemp("poor")
    tuned, held = scenario_files
    out = d / "out"
    code = main(["tune", "--scenarios", str(tuned), "--holdout", str(held), "--trials", "5", "--workers", "2",
                 "--base-config", str(write(d / "poor.toml", POOR_CONFIG)),
                 "--space", str(write(d / "space.toml", SMALL_SPACE)), "--out", str(out)])
    assert code == 0
    return out


@pytest.mark.slow
def test_a_small_study_from_poor_gains_finds_better_held_out_gains(poor_study):
    comparison = json.loads((poor_study / "comparison.json").read_text())
    assert comparison["flights"] == "held-out scenarios held"
    base, tuned = comparison["base"], comparison["tuned"]
    assert [f["name"] for f in base["flights"]] == ["held/ardupilot"]
    assert tuned["mean_score"] < base["mean_score"]
    # The poor gains let the target drift from the image centre; the tuned ones keep it closer.
    assert (tuned["flights"][0]["metrics"]["centring_error_mean_fraction"]
            < base["flights"][0]["metrics"]["centring_error_mean_fraction"])
    text = (poor_study / "comparison.md").read_text()
    assert "| held/ardupilot | base |" in text and "Mean score: base" in text


@pytest.mark.slow
def test_the_study_writes_its_outputs(poor_study):
    for name in ("study.db", "best_config.toml", "trials.csv", "history.png", "importance.png", "comparison.md",
                 "comparison.json", "summary.json"):
        assert (poor_study / name).is_file(), name
    img = cv2.imread(str(poor_study / "history.png"))
    assert img is not None and img.shape[0] > 200
    rows = trial_rows(poor_study)
    assert [r["number"] for r in rows] == ["0", "1", "2", "3", "4"]
    assert {r["state"] for r in rows} <= {"COMPLETE", "PRUNED"}
    complete = [r for r in rows if r["state"] == "COMPLETE"]
    assert complete and all(r["score"] and r["metric.centring_error_mean_fraction"] for r in complete)
    assert all(0.8 <= float(r["param.yaw.pid.kp"]) <= 3.0 for r in rows)
    summary = json.loads((poor_study / "summary.json").read_text())
    assert summary["best"]["number"] in {int(r["number"]) for r in complete}
    assert summary["setup"]["scenarios"] == [["short", 11]] and summary["backend"] == "local"


def test_the_best_configuration_is_the_base_with_the_best_values(poor_study):
    cfg = load_config(poor_study / "best_config.toml")
    summary = json.loads((poor_study / "summary.json").read_text())
    params = summary["best"]["params"]
    assert cfg.yaw.pid.kp == pytest.approx(params["yaw.pid.kp"])
    assert cfg.gimbal.pid.kp == pytest.approx(params["gimbal.pid.kp"])
    assert cfg.yaw.pid.ki == 0.0  # the space's fixed value
    assert cfg.follow.distance_source == "ground_plane"  # from the base configuration


@pytest.mark.slow
def test_replay_flies_the_best_configuration(poor_study, scenario_files, tmp_path):
    out = tmp_path / "replay"
    assert main(["replay", "--scenario", str(scenario_files[1]), "--config", str(poor_study / "best_config.toml"),
                 "--duration", "2", "--no-video", "--quiet", "--out", str(out)]) == 0
    header = read_record(out / "record.jsonl").header
    best = load_config(poor_study / "best_config.toml")
    assert header["control_config"]["yaw"]["pid"]["kp"] == pytest.approx(best.yaw.pid.kp)


@pytest.mark.slow
def test_run_accepts_the_best_configuration(poor_study, scenario_files, tmp_path):
    """The onboard command with the tuned file: a mocked ArduPilot already flying in GUIDED, image files as the
    camera, the target from --init-box; a complete record with the tuned gains in its header."""
    seq = render_sequence(load_scenario(scenario_files[0]), num_frames=5)
    frames = tmp_path / "frames"
    frames.mkdir()
    for i, f in enumerate(seq.frames):
        cv2.imwrite(str(frames / f"{i:04d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    from sim_replay.flights.loopback import free_port

    port = free_port()
    mock = MockAutopilot(MockConfig(personality="ardupilot", listen=(f"udpin:127.0.0.1:{port}",),
                                    start_armed_in_air_alt_m=15.0, start_mode="GUIDED")).start()
    try:
        rec = tmp_path / "flight.jsonl"
        box = ",".join(f"{v:.1f}" for v in seq.gt_boxes[0])
        # A slow frame rate: the image-folder camera drops frames the loop is too slow for.
        assert main(["run", "--connect", f"udpout:127.0.0.1:{port}", "--source", str(frames), "--fps", "2",
                     "--tracker", "mil", "--init-box", box, "--config", str(poor_study / "best_config.toml"),
                     "--max-frames", "5", "--record", str(rec)]) == 0
    finally:
        mock.stop()
    r = read_record(rec)
    best = load_config(poor_study / "best_config.toml")
    assert r.footer is not None and r.frames
    assert r.header["control_config"]["gimbal"]["pid"]["kp"] == pytest.approx(best.gimbal.pid.kp)


@pytest.mark.slow
def test_a_failing_replay_is_a_failed_trial_and_the_study_resumes(tmp_path, capsys, monkeypatch, scenario_files):
    """The second flight raises: that trial is FAILED with the reason, the others complete. Then a trial left
    running by an 'interrupted' run is marked failed and not counted, and re-running the command with more
    trials continues the study."""
    import sim_replay.tuning.flights as flights

    calls = {"n": 0}
    real_fly = flights.fly

    def fly_failing_once(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("injected replay failure")
        return real_fly(*args, **kwargs)

    monkeypatch.setattr(flights, "fly", fly_failing_once)
    out = tmp_path / "out"
    argv = ["tune", "--scenarios", str(scenario_files[0]), "--holdout", "none", "--workers", "1",
            "--space", str(write(tmp_path / "space.toml", SMALL_SPACE)), "--out", str(out)]
    assert main(argv + ["--trials", "3"]) == 0
    err = capsys.readouterr().err
    assert "trial   1 FAILED   RuntimeError: injected replay failure" in err
    rows = trial_rows(out)
    assert [r["state"] for r in rows] == ["COMPLETE", "FAILED", "COMPLETE"]
    assert rows[1]["failure_reason"] == "RuntimeError: injected replay failure" and rows[1]["score"] == ""
    study = optuna.load_study(study_name="sglafollow-tune", storage=f"sqlite:///{out / 'study.db'}")
    assert study.trials[1].user_attrs["failure_reason"] == "RuntimeError: injected replay failure"

    study.ask()  # a trial that a killed run left RUNNING
    assert main(argv + ["--trials", "4"]) == 0
    err = capsys.readouterr().err
    assert "trial 3 was interrupted by the previous run: marked failed, not counted" in err
    assert "3 trials done, 1 to run" in err
    rows = trial_rows(out)
    assert [r["state"] for r in rows] == ["COMPLETE", "FAILED", "COMPLETE", "FAILED", "COMPLETE"]
    assert rows[3]["failure_reason"].startswith("interrupted")

    assert main(argv + ["--trials", "4"]) == 0  # complete: nothing more to run, outputs written again
    assert "4 trials done, 0 to run" in capsys.readouterr().err
    assert len(trial_rows(out)) == 5


@pytest.mark.slow
def test_resuming_with_other_settings_is_refused(tmp_path, capsys, scenario_files):
    out = tmp_path / "out"
    space = write(tmp_path / "space.toml", SMALL_SPACE)
    base = ["tune", "--holdout", "none", "--workers", "1", "--space", str(space), "--out", str(out), "--trials", "1"]
    assert main(base + ["--scenarios", str(scenario_files[0])]) == 0
    capsys.readouterr()
    assert main(base + ["--scenarios", str(scenario_files[1])]) == 2
    err = capsys.readouterr().err
    assert "was started with other settings" in err and "setup.scenarios" in err and "Traceback" not in err


@pytest.mark.slow
def test_a_clearly_bad_trial_is_pruned_early_in_its_flight(tmp_path, scenario_files):
    """Median pruning at the checkpoints: after the base configuration, gains of zero (the camera does not
    follow the target) are stopped before the end of the flight."""
    from app.commands.control_options import simulation_base_config
    from sim_replay.tuning.flights import ClosedLoopSetup
    from sim_replay.tuning.metrics import CLOSED_LOOP_METRICS
    from sim_replay.tuning.objective import load_objective
    from sim_replay.tuning.space import load_space
    from sim_replay.tuning.study import StudyOptions, prepare_study, run_local

    space = load_space(write(tmp_path / "space.toml", "[yaw.pid.kp]\nlow = 0.0\nhigh = 3.0\n"
                                                      "[gimbal.pid.kp]\nlow = 0.0\nhigh = 8.0\n"))
    objective = load_objective(write(tmp_path / "objective.toml", "[pruning]\nstartup_trials = 1\n"
                                                                  "warmup_checkpoints = 1\n"), CLOSED_LOOP_METRICS)
    setup = ClosedLoopSetup((load_scenario(scenario_files[0]),), ("ardupilot",), TrackerSpec("mil"),
                            simulation_base_config(None), objective)
    options = StudyOptions(storage=f"sqlite:///{tmp_path / 'study.db'}", trials=2, workers=1)
    prepared = prepare_study(setup, space, options)
    prepared.study.enqueue_trial({"yaw.pid.kp": 0.0, "gimbal.pid.kp": 0.0})
    finished = []
    run_local(setup, space, options, prepared, finished.append)
    base, bad = finished
    defaults = ControlConfig()
    assert base.state.name == "COMPLETE" and base.params == {"yaw.pid.kp": defaults.yaw.pid.kp,
                                                             "gimbal.pid.kp": defaults.gimbal.pid.kp}
    assert bad.state.name == "PRUNED"
    assert 2 <= bad.user_attrs["pruned_at_checkpoint"] <= 3  # after the warm-up, before the end of the flight
    step = bad.user_attrs["pruned_at_checkpoint"]
    assert bad.intermediate_values[step] > base.intermediate_values[step]


@pytest.mark.slow
def test_a_multi_objective_study_reports_its_pareto_front(tmp_path, capsys, scenario_files):
    out = tmp_path / "out"
    objective = write(tmp_path / "objective.toml", "[multi_objective]\nenabled = true\n"
                                                   "metrics = ['centring_error_mean_fraction', 'velocity_jerk_rms_m_s3']\n")
    assert main(["tune", "--scenarios", str(scenario_files[0]), "--holdout", "none", "--workers", "1", "--trials", "3",
                 "--space", str(write(tmp_path / "space.toml", SMALL_SPACE)), "--objective", str(objective),
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "Pareto front (centring_error_mean_fraction, velocity_jerk_rms_m_s3" in printed
    assert (out / "pareto_front.png").is_file() and (out / "best_config.toml").is_file()
    rows = trial_rows(out)
    assert all(r["centring_error_mean_fraction"] and r["velocity_jerk_rms_m_s3"] for r in rows)
    pareto = json.loads((out / "summary.json").read_text())["pareto_front"]
    on_front = {r["number"] for r in rows if r["pareto_optimal"] == "true"}
    assert pareto and {str(p["number"]) for p in pareto} == on_front
