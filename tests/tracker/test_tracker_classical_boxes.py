"""Classical (OpenCV) trackers on boxes they cannot start on: a clear TrackerInputError, never cv2.error or a
hang; the ``track`` CLI turns it into exit 2 with one line (issue 15, defect 2)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from tracker.classical import MIN_BOX_SIDE_PX, OpenCVTracker
from tracker.errors import TrackerInputError

SHARED_VIDEO = Path("/work/shared/media/vtest.avi")


def _frame(w: int = 768, h: int = 576, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, (h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize("box, match", [
    ((760, 570, 100, 100), "covers only 8x6 px"),  # mostly outside the 768x576 frame
    ((100, 100, 4, 4), f"at least {MIN_BOX_SIDE_PX}x{MIN_BOX_SIDE_PX}"),  # MIL never returns from init on this
    ((0, 0, 768, 576), "cannot start"),  # no room for MIL's negative samples
])
def test_mil_refuses_boxes_it_cannot_start_on(box, match):
    t = OpenCVTracker("mil")
    with pytest.raises(TrackerInputError, match=match):
        t.initialize(_frame(), box)


def test_rejected_box_keeps_the_previous_target():
    f = _frame()
    t = OpenCVTracker("mil")
    t.initialize(f, (300, 200, 60, 60))
    with pytest.raises(TrackerInputError):
        t.initialize(f, (0, 0, 768, 576))
    r = t.track(f)
    assert abs(r.box_xywh[0] - 300) < 10 and abs(r.box_xywh[1] - 200) < 10 and r.score > 0.5


def test_box_partly_outside_is_clipped_and_tracked():
    f = _frame()
    t = OpenCVTracker("mil")
    t.initialize(f, (-32, -32, 64, 64))  # what a TRACK_POINT at (0, 0) becomes
    x, y, w, h = t.track(f).box_xywh
    assert (w, h) == (32, 32) and x >= 0 and y >= 0


def _video_768x576(tmp_path: Path) -> Path:
    if SHARED_VIDEO.is_file():
        cap = cv2.VideoCapture(str(SHARED_VIDEO))
        ok, img = cap.read()
        cap.release()
        if ok and img.shape[:2] == (576, 768):
            return SHARED_VIDEO
    path = tmp_path / "v768x576.avi"
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (768, 576))
    for i in range(5):
        out.write(_frame(seed=i)[:, :, ::-1].copy())
    out.release()
    return path


@pytest.mark.parametrize("box, match", [("760,570,100,100", "covers only"), ("0,0,768,576", "cannot start")])
def test_track_cli_with_mil_on_a_bad_box_exits_2(tmp_path, box, match):
    video = _video_768x576(tmp_path)
    r = subprocess.run([sys.executable, "-m", "app.cli", "track", "--input", str(video), "--tracker", "mil",
                        "--init-box", box, "--output", str(tmp_path / "o.txt")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "cv2.error" not in r.stderr
    errors = [ln for ln in r.stderr.splitlines() if "error" in ln]
    assert len(errors) == 1 and match in errors[0], r.stderr
