"""``write_report`` and ``sglafollow report``: metrics.json (no NaN), real PNGs, index.html linking them and the
video, a real flight without truth, and clear errors for bad input."""
from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from common.errors import UserError
from report_records import make_frame, make_truth
from sim_replay.report import write_report

PLOTS = ("trajectory.png", "errors_setpoints.png", "score_state.png")


def _flight(n: int = 60, truth: bool = True) -> list[dict]:
    frames = []
    for i in range(n):
        t = i * 0.1
        state = "acquiring" if i < 5 else "coasting" if 30 <= i < 36 else "following"
        box = (300 + 30 * math.sin(t), 220 + 10 * math.cos(t), 30, 20)
        frames.append(make_frame(
            i, t, state=state, box=None if state == "coasting" else (box[0] + 2, box[1] - 1, 30, 20),
            score=0.2 if state == "coasting" else 0.8, vehicle_ne_m=(1.5 * t, 0.3 * t),
            command={"vx_body_m_s": min(4.0, t), "yaw_rate_rad_s": 0.2 * math.sin(3 * t)},
            truth=make_truth(box, distance_m=10 + math.sin(t), target_ne_m=(10 + 1.5 * t, 0.5 * t),
                             vehicle_ne_m=(1.5 * t, 0.3 * t)) if truth else None))
    return frames


def _strict_json(path: Path) -> dict:
    def reject(token: str):
        raise AssertionError(f"{path} holds {token}")
    return json.loads(path.read_text(), parse_constant=reject)


def _assert_real_png(path: Path) -> None:
    img = cv2.imread(str(path))
    assert img is not None, f"{path} is not a readable image"
    assert img.shape[0] >= 300 and img.shape[1] >= 300
    assert float(img.std()) > 5.0, f"{path} is blank"


def test_report_folder_with_truth(record_path, tmp_path):
    video = tmp_path / "media" / "annotated.mp4"
    video.parent.mkdir()
    video.write_bytes(b"\x00" * 64)  # the page only links it
    out = tmp_path / "report"
    summary = write_report(record_path(_flight()), out, video_path=video)
    data = _strict_json(out / "metrics.json")
    assert data["tracking"]["frames"] == 60 and 0 < data["tracking"]["success_auc"] <= 1
    assert data["coasting_episodes"]["count"] == 1 and data["unavailable"] == {}
    assert [p.name for p in summary.plots] == list(PLOTS)
    for name in PLOTS:
        _assert_real_png(out / name)
    page = (out / "index.html").read_text()
    for name in PLOTS:
        assert f'src="{name}"' in page
    assert '<video controls preload="metadata"' in page and '<source src="../media/annotated.mp4"' in page
    assert 'href="../media/annotated.mp4"' in page
    assert summary.poster_path is None and "poster=" not in page  # 64 zero bytes: no frame to show
    tracking = page[page.index("<code>tracking</code>"):page.index("<code>tracking_filtered</code>")]
    centring = page[page.index("<code>centring_error</code>"):page.index("<code>distance_error</code>")]
    assert "<td>success_auc</td>" in tracking and "<td>p95_px</td><td class=\"num\">" in centring
    assert "<script" not in page and "http" not in page  # self-contained


def test_real_flight_without_truth_still_reports(record_path, tmp_path):
    out = tmp_path / "report"
    summary = write_report(record_path(_flight(truth=False), scenario=None, footer=False), out)
    data = _strict_json(summary.metrics_path)
    for key in ("tracking", "tracking_filtered", "target_in_frame_ratio", "centring_error", "distance_error"):
        assert data[key] is None
        assert "no truth" in data["unavailable"][key] or "following" in data["unavailable"][key]
    assert "not a simulation" in data["unavailable"]["tracking"]
    assert data["overview"]["dropped_frames"] is None and "overview.dropped_frames" in data["unavailable"]
    assert data["coasting_episodes"]["count"] == 1
    assert data["smoothness"]["yaw_rate_zero_crossings"] > 0
    assert data["latency"]["total"]["p50_ms"] == pytest.approx(31.7)
    for name in PLOTS:
        _assert_real_png(out / name)
    page = summary.html_path.read_text()
    assert "Not available for this record" in page and "not a simulation" in page
    assert "No annotated video was given" in page


def test_cli_report_command(record_path, tmp_path, capsys):
    out = tmp_path / "cli_report"
    assert main(["report", "--record", str(record_path(_flight(20))), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "tracking AUC" in printed and str(out / "index.html") in printed
    assert (out / "metrics.json").is_file() and all((out / p).is_file() for p in PLOTS)


@pytest.mark.parametrize("problem, expected", [
    ("missing_record", "flight record not found"),
    ("bad_json", "line 2: not valid JSON"),
    ("missing_state", "frame 1: follow.state is missing"),
    ("bad_state", "follow.state is 'flying'"),
    ("missing_video", "annotated video not found"),
    ("no_frames", "has no frames"),
    ("time_backwards", "frame 2: t_s goes backwards"),
    ("no_image_size", "header image_size must be [width, height]"),
])
def test_cli_bad_input_exits_2_with_clear_message(record_path, tmp_path, capsys, problem, expected):
    record = record_path(_flight(3))
    args = ["report", "--record", str(record), "--out", str(tmp_path / "out")]
    if problem == "missing_record":
        args[2] = str(tmp_path / "nope.jsonl")
    elif problem == "bad_json":
        lines = record.read_text().splitlines()
        record.write_text("\n".join([lines[0], "{not json", *lines[1:]]) + "\n")
    elif problem in ("missing_state", "bad_state"):
        frames = _flight(3)
        if problem == "missing_state":
            del frames[1]["follow"]["state"]
        else:
            frames[1]["follow"]["state"] = "flying"
        args[2] = str(record_path(frames))
    elif problem == "missing_video":
        args += ["--video", str(tmp_path / "missing.mp4")]
    elif problem == "no_frames":
        args[2] = str(record_path([]))
    elif problem == "time_backwards":
        frames = _flight(3)
        frames[2]["t_s"] = 0.05
        args[2] = str(record_path(frames))
    elif problem == "no_image_size":
        lines = record.read_text().splitlines()
        header = json.loads(lines[0])
        del header["image_size"]
        record.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("sglafollow: error: ") and expected in err and "Traceback" not in err


def test_output_path_that_is_a_file_is_a_user_error(record_path, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(UserError, match="not a folder"):
        write_report(record_path(_flight(3)), blocker)


def test_metrics_json_never_holds_nan_for_degenerate_record(record_path, tmp_path):
    # one frame: no duration, no jerk, no crossings rate; still valid JSON with nulls
    summary = write_report(record_path([make_frame(0, 5.0, truth=make_truth())]), tmp_path / "one")
    data = _strict_json(summary.metrics_path)
    assert data["smoothness"]["yaw_rate_zero_crossings_per_min"] is None
    assert data["smoothness"]["velocity_jerk_rms_m_s3"] is None
    assert "smoothness.jerk" in data["unavailable"]
    assert np.isfinite(data["tracking"]["success_auc"])
