"""``sglafollow track`` / ``model-info`` end to end: real OpenCV video and image I/O, real models."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from app.demo_video import generate_demo_clip
from tracker.metrics import iou_xywh


def _read_boxes(p: Path) -> np.ndarray:
    return np.array([[float(v) for v in ln.split(",")] for ln in p.read_text().splitlines()])


def _count_frames(p: Path) -> int:
    cap = cv2.VideoCapture(str(p))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def test_unknown_subcommand_and_bad_arguments_exit_2():
    for argv in (["sglafollow-nope"], ["track", "--mode", "turbo"], ["model-info", "--variant", "resnet"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2


def test_console_script_user_error_has_no_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "app.cli", "track", "--input", str(tmp_path / "missing.mp4"),
                        "--init-box", "1,2,3,4", "--tracker", "mil"], capture_output=True, text=True)
    assert r.returncode == 2
    assert "input not found" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("box", ["1,2,3", "a,b,c,d", "1,2,0,4", "1,2,nan,4"])
def test_bad_init_box(tmp_path, capsys, box):
    clip = generate_demo_clip(tmp_path / "c.mp4", num_frames=3)
    assert main(["track", "--input", str(clip.video_path), "--init-box", box, "--tracker", "mil",
                 "--output", str(tmp_path / "o.txt")]) == 2
    assert "--init-box" in capsys.readouterr().err


def test_init_box_outside_the_first_frame(tmp_path, capsys):
    clip = generate_demo_clip(tmp_path / "c.mp4", num_frames=3)
    assert main(["track", "--input", str(clip.video_path), "--init-box", "5000,10,20,20", "--tracker", "mil",
                 "--output", str(tmp_path / "o.txt")]) == 2
    assert "outside" in capsys.readouterr().err


@pytest.mark.slow
def test_sglatrack_without_checkpoint_or_missing_checkpoint(tmp_path, capsys):
    from tracker.weights import project_weights

    clip = generate_demo_clip(tmp_path / "c.mp4", num_frames=3)
    base = ["track", "--input", str(clip.video_path), "--init-box", "10,10,20,20", "--output", str(tmp_path / "o")]
    if project_weights() is None:  # no weights installed: the best classical tracker flies, and says so
        assert main(base + ["--quiet"]) == 0
        assert "(classical), because no SGLATrack checkpoint was given" in capsys.readouterr().err
    else:  # the shipped weights are the default, and the user is told what they are
        assert main(base + ["--quiet"]) == 0
        assert "project's weights" in capsys.readouterr().err
    assert main(base + ["--checkpoint", str(tmp_path / "none.pth")]) == 2
    assert "checkpoint not found" in capsys.readouterr().err


def test_unavailable_classical_tracker_is_a_clear_error(tmp_path, capsys):
    if hasattr(cv2, "TrackerKCF") or hasattr(cv2, "TrackerKCF_create") or hasattr(getattr(cv2, "legacy", None),
                                                                              "TrackerKCF_create"):
        pytest.skip("this OpenCV build has KCF")
    clip = generate_demo_clip(tmp_path / "c.mp4", num_frames=3)
    assert main(["track", "--input", str(clip.video_path), "--init-box", "10,10,20,20", "--tracker", "kcf",
                 "--output", str(tmp_path / "o")]) == 2
    assert "opencv-contrib" in capsys.readouterr().err


@pytest.mark.slow
def test_mil_tracks_the_generated_clip_and_writes_video(tmp_path, capsys):
    clip = generate_demo_clip(tmp_path / "clip.mp4", num_frames=40)
    out, vid = tmp_path / "res.txt", tmp_path / "annotated.mp4"
    init = ",".join(str(v) for v in clip.init_box)
    assert main(["track", "--input", str(clip.video_path), "--init-box", init, "--tracker", "mil",
                 "--output", str(out), "--video", str(vid)]) == 0
    boxes = _read_boxes(out)
    assert boxes.shape == (40, 4)
    np.testing.assert_allclose(boxes[0], clip.init_box)
    # MIL is not deterministic (random sampling inside OpenCV, not seeded by cv2.setRNGSeed) and drifts off now and
    # then later in the clip (mean IoU over the clip 0.30-0.65 in 10 runs, which failed a 0.35 bound): it is held
    # to following the target over the first 10 frames (0.51-0.74 in the same runs).
    assert iou_xywh(boxes[1:11], clip.gt_boxes[1:11]).mean() > 0.4
    assert _count_frames(vid) == 40
    assert "FPS" in capsys.readouterr().err


@pytest.mark.slow
def test_sglatrack_on_png_directory_equals_official_benchmark_loop(tmp_path, golden_checkpoint, golden_sequence):
    """The official benchmark loop writes frames as PNG and reads them back: so does this test, via the CLI,
    for a directory and for a printf pattern."""
    d = golden_sequence
    frames_dir = tmp_path / "seq"
    frames_dir.mkdir()
    for i, f in enumerate(d["frames"]):
        cv2.imwrite(str(frames_dir / f"{i + 1:04d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    init = ",".join(repr(float(v)) for v in d["init_box"])
    for src in (str(frames_dir), str(frames_dir / "%04d.png"), str(frames_dir / "*.png")):
        out = tmp_path / "res.txt"
        assert main(["track", "--checkpoint", str(golden_checkpoint), "--input", src, "--init-box", init,
                     "--backend", "eager", "--output", str(out), "--quiet"]) == 0
        np.testing.assert_allclose(_read_boxes(out), d["closed_boxes"], rtol=0, atol=1e-3)


def test_unreadable_image_names_the_file(tmp_path, capsys):
    d = tmp_path / "imgs"
    d.mkdir()
    cv2.imwrite(str(d / "0001.png"), np.zeros((50, 60, 3), np.uint8))
    (d / "0002.png").write_bytes(b"garbage")
    assert main(["track", "--input", str(d), "--init-box", "5,5,20,20", "--tracker", "mil",
                 "--output", str(tmp_path / "o.txt")]) == 2
    assert "0002.png" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_runs_from_a_fresh_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["track", "--demo", "--tracker", "mil", "--quiet"]) == 0
    res = tmp_path / "results" / "demo" / "track_mil.txt"
    assert _read_boxes(res).shape == (90, 4)
    assert _count_frames(tmp_path / "results" / "demo" / "track_mil.mp4") == 90
    assert "mean IoU" in capsys.readouterr().err


def test_model_info_prints_paper_numbers(capsys):
    assert main(["model-info"]) == 0
    out = capsys.readouterr().out
    assert "5.81 M    1.68 G" in out and "7.98 M    2.39 G" in out
    assert main(["model-info", "--variant", "eva", "--json"]) == 0
    assert '"layer_adaptive"' in capsys.readouterr().out


@pytest.mark.slow
def test_real_footage_smoke(media_dir, tmp_path):
    """Real MJPEG footage decodes and MIL follows a walking pedestrian (no ground truth exists for this clip;
    the pedestrian initialised here walks about 110 px to the left in the first 30 frames)."""
    out = tmp_path / "vtest.txt"
    src = media_dir / "vtest.avi"
    cap = cv2.VideoCapture(str(src))
    frames = []
    for _ in range(30):
        ok, f = cap.read()
        assert ok
        frames.append(f)
    cap.release()
    short = tmp_path / "short.avi"
    w = cv2.VideoWriter(str(short), cv2.VideoWriter_fourcc(*"MJPG"), 10, (768, 576))
    for f in frames:
        w.write(f)
    w.release()
    assert main(["track", "--input", str(short), "--init-box", "500,157,30,77", "--tracker", "mil",
                 "--output", str(out), "--quiet"]) == 0
    boxes = _read_boxes(out)
    assert boxes.shape == (30, 4) and np.all(np.isfinite(boxes))
    assert boxes[0, 0] - boxes[-1, 0] > 30  # followed the pedestrian leftwards, not stuck on the background


def test_track_with_nano_on_real_footage(media_dir, nano_models_dir, tmp_path, capsys):
    """``track --tracker nano --nano-models DIR`` on the first 21 frames of vtest.avi written as JPEGs: the
    pedestrian walking left from the right edge crosses about 200 px, and the box goes with it."""
    cap = cv2.VideoCapture(str(media_dir / "vtest.avi"))
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(21):
        ok, f = cap.read()
        assert ok
        cv2.imwrite(str(frames / f"{i:04d}.jpg"), f)
    cap.release()
    out = tmp_path / "nano.txt"
    assert main(["track", "--input", str(frames), "--init-box", "640,240,45,82", "--tracker", "nano",
                 "--nano-models", str(nano_models_dir), "--output", str(out), "--quiet"]) == 0
    boxes = _read_boxes(out)
    assert boxes.shape == (21, 4)
    assert boxes[0, 0] - boxes[-1, 0] > 150 and abs(boxes[-1, 1] - boxes[0, 1]) < 30
    assert "FPS tracker only" in capsys.readouterr().err
