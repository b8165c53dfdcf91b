"""`sglafollow replay` (main job) and `sglafollow run` from the command line."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import cv2
import pytest

from app.cli import main
from app.flight_record import read_record
from sim_replay.flights.loopback import free_port
from sim_replay.mock_autopilot import MockAutopilot, MockConfig
from sim_replay.synthetic.open_loop import render_sequence
from sim_replay.synthetic.scenario import load_scenario


@pytest.mark.slow
def test_replay_writes_the_report_folder(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["replay", "--scenario", "straight_road", "--duration", "4", "--out", str(out), "--quiet"]) == 0
    for name in ("record.jsonl", "video.mp4", "metrics.json", "index.html", "trajectory.png",
                 "errors_setpoints.png", "score_state.png"):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["overview"]["frames"] == 60
    assert metrics["target_in_frame_ratio"] > 0.9
    printed = capsys.readouterr().out
    assert "target in frame" in printed
    from tracker.weights import project_weights

    # Says plainly which tracker flew: the project's SGLATrack weights when shipped, else a classical one.
    assert ("project's weights" in printed) if project_weights() else ("MIL" in printed)
    img = cv2.imread(str(out / "trajectory.png"))
    assert img is not None and img.shape[0] > 200


@pytest.mark.slow
def test_replay_flies_with_nano(tmp_path, capsys, nano_models_dir):
    out = tmp_path / "nano"
    assert main(["replay", "--scenario", "straight_road", "--duration", "3", "--tracker", "nano", "--nano-models",
                 str(nano_models_dir), "--out", str(out), "--quiet", "--no-video"]) == 0
    assert read_record(out / "record.jsonl").header["tracker"] == "nano"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["target_in_frame_ratio"] > 0.9
    assert "nano" in capsys.readouterr().out


@pytest.mark.slow
def test_replay_of_a_record_with_the_same_and_other_gains(tmp_path, capsys):
    out = tmp_path / "flight"
    assert main(["replay", "--scenario", "straight_road", "--duration", "3", "--out", str(out), "--quiet",
                 "--no-video"]) == 0
    capsys.readouterr()
    assert main(["replay", "--record", str(out / "record.jsonl"), "--out", str(tmp_path / "same")]) == 0
    assert "identical to the recorded flight" in capsys.readouterr().out
    gains = tmp_path / "gains.toml"
    gains.write_text("[follow]\ndistance_source = 'ground_plane'\ndesired_distance_m = 25.0\nmax_speed_m_s = 10.0\n"
                     "[follow.forward_pid]\nkp = 0.1\n[height]\ndesired_height_m = 25.0\n"
                     "[limits]\nmax_horizontal_speed_m_s = 10.0\n[camera]\nhfov_deg = 70.0\n")
    assert main(["replay", "--record", str(out / "record.jsonl"), "--config", str(gains),
                 "--out", str(tmp_path / "other")]) == 0
    text = capsys.readouterr().out
    assert "frames differ" in text and "vx_body_m_s" in text
    assert (tmp_path / "other" / "metrics.json").is_file()


@pytest.mark.parametrize("argv, message", [
    (["replay", "--scenario", "no_such_scenario"], "unknown scenario"),
    (["replay", "--connect", "udpout:127.0.0.1:notaport"], "udpout"),
    (["replay", "--record", "/nonexistent/record.jsonl"], "flight record not found"),
    (["replay", "--checkpoint", "/nonexistent/ck.pth"], "checkpoint not found"),
    (["replay", "--duration", "-3"], "--duration"),
    (["replay", "--mock-latency", "fast"], "--mock-latency 'fast': give 'real' or a latency in milliseconds"),
    (["replay", "--mock-latency", "900"], "--mock-latency '900': milliseconds must be 0..500"),
    (["replay", "--connect", "udpout:127.0.0.1:14550", "--mock-latency", "real"], "mocked autopilot only"),
    (["replay", "--record", "/nonexistent/record.jsonl", "--mock-latency", "50"], "--mock-latency apply to a"),
])
@pytest.mark.slow
def test_replay_bad_input_is_a_clear_error(argv, message, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.slow
def test_replay_fault_options_inject_the_faults(tmp_path, capsys):
    """``--fault`` reaches FlightOptions: each fault is injected at its time, recorded as a fault event and
    printed; the pilot's mode change ends following."""
    out = tmp_path / "faults"
    assert main(["replay", "--scenario", "straight_road", "--tracker", "mil", "--duration", "4", "--no-video",
                 "--quiet", "--out", str(out), "--fault", "link-cut@0.5:1", "--fault", "camera-stall@1.5:1.8",
                 "--fault", "mode-change@2"]) == 0
    printed = capsys.readouterr().out
    record = read_record(out / "record.jsonl")
    faults = [(e["t_s"], e["detail"]) for e in record.events if e["kind"] == "fault"]
    expected = [(0.5, "link cut"), (1.0, "link restored"), (1.5, "camera stalls"), (2.0, "pilot switches to LOITER")]
    assert [d for _, d in faults] == [d for _, d in expected]
    half_frame = 0.5 / load_scenario("straight_road").camera.fps  # a fault happens on the frame nearest its time
    assert all(abs(t - want) <= half_frame + 1e-9 for (t, _), (want, _) in zip(faults, expected))
    for t, detail in faults:
        assert f"fault: {t:.2f} s: {detail}" in printed
    # The camera delivered nothing from 1.5 s to 1.8 s: the tracker saw no frame then.
    stalled = [f for f in record.frames if 1.5 + half_frame <= f["t_s"] < 1.8 - half_frame]
    assert stalled and all(f["tracker"]["box_xywh"] is None for f in stalled)
    # One second after the pilot left GUIDED the app no longer follows (it never re-enters GUIDED itself).
    late = [f["follow"]["state"] for f in record.frames if f["t_s"] >= 3.0]
    assert late and "following" not in late


def test_replay_malformed_scenario_file(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text("duration_s = 5\n[[targets]]\nwaypoints = [[0, 0], [10, 0]]\nspeeds = [[0, 1]]\nspeed = 3\n")
    assert main(["replay", "--scenario", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "targets[0].speed: unknown key (did you mean 'targets[0].speeds'?)" in capsys.readouterr().err


@pytest.mark.slow
def test_run_follows_from_a_video_and_shuts_down_cleanly_on_sigterm(tmp_path):
    """The onboard command against the mock (already flying in GUIDED), a real video file as camera, the
    target from --init-box; SIGTERM ends it with a brake and a complete flight record."""
    seq = render_sequence(load_scenario("straight_road"), num_frames=90)
    video = tmp_path / "cam.mp4"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 15, (640, 360))
    for f in seq.frames:
        w.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    w.release()
    port = free_port()
    mock = MockAutopilot(MockConfig(personality="ardupilot", listen=(f"udpin:127.0.0.1:{port}",),
                                    start_armed_in_air_alt_m=25.0, start_mode="GUIDED")).start()
    try:
        box = ",".join(f"{v:.1f}" for v in seq.gt_boxes[0])
        rec = tmp_path / "flight.jsonl"
        proc = subprocess.Popen([sys.executable, "-m", "app.cli", "run", "--connect", f"udpout:127.0.0.1:{port}",
                                 "--source", str(video), "--tracker", "mil", "--init-box", box, "--record", str(rec)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        t0 = mock.sim_time_s
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(mock.setpoints_since(t0)) < 20 and proc.poll() is None:
            time.sleep(0.1)
        assert len(mock.setpoints_since(t0)) >= 20, proc.stderr.read() if proc.poll() is not None else "no setpoints"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert "signal SIGTERM" in err and "Traceback" not in err
        r = read_record(rec)
        assert r.footer is not None and r.footer["ended"] == "signal SIGTERM"
        kinds = [e["kind"] for e in r.events]
        assert kinds[:2] == ["select", "engage"]
        time.sleep(0.3)
        last = mock.setpoints_since(t0)[-1]
        assert tuple(last.velocity_ned_m_s) == (0.0, 0.0, 0.0) and last.yaw_rate_rad_s == 0.0  # the final brake
    finally:
        mock.stop()


def test_run_bad_source_and_unreachable_autopilot(tmp_path, capsys):
    assert main(["run", "--connect", "udpout:127.0.0.1:9", "--source", str(tmp_path / "none.mp4"),
                 "--tracker", "mil"]) == 2
    assert "input not found" in capsys.readouterr().err
