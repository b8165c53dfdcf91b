"""The ``nano`` tracker (OpenCV's TrackerNano with the NanoTrack v2 ONNX files) behind the tracker API.

The model files are not part of the project: the tests use the shared copy (``SGLAFOLLOW_NANO_MODELS``,
default ``../shared/models/nanotrack_v2``) and skip with the reason when it is absent.
"""
from __future__ import annotations

import pickle
import shutil

import cv2
import numpy as np
import pytest

from tracker.errors import TrackerError, TrackerInputError
from tracker.factory import build_tracker, create_tracker
from tracker.metrics import iou_xywh
from tracker.nano import BACKBONE_FILE, HEAD_FILE, NanoTracker
from tracker.spec import TrackerSpec


@pytest.fixture(scope="module")
def nano(nano_models_dir):
    return NanoTracker(nano_models_dir)


def _copy_models(src, dst, **replace):
    dst.mkdir()
    for name in (BACKBONE_FILE, HEAD_FILE):
        if name in replace:
            if replace[name] is not None:
                (dst / name).write_bytes(replace[name])
        else:
            shutil.copy(src / name, dst / name)
    return dst


def test_missing_folder_and_missing_file_are_named(tmp_path, nano_models_dir):
    with pytest.raises(TrackerError, match="model folder .*nowhere does not exist"):
        NanoTracker(tmp_path / "nowhere")
    (tmp_path / "file").write_text("x")
    with pytest.raises(TrackerError, match="is not a folder"):
        NanoTracker(tmp_path / "file")
    d = _copy_models(nano_models_dir, tmp_path / "no_head", **{HEAD_FILE: None})
    with pytest.raises(TrackerError, match=f"model file {d / HEAD_FILE} not found"):
        NanoTracker(d)


def test_empty_invalid_and_swapped_models_are_named(tmp_path, nano_models_dir):
    d = _copy_models(nano_models_dir, tmp_path / "empty", **{BACKBONE_FILE: b""})
    with pytest.raises(TrackerError, match=f"model file {d / BACKBONE_FILE} is empty"):
        NanoTracker(d)
    d = _copy_models(nano_models_dir, tmp_path / "garbage", **{HEAD_FILE: b"not an onnx model at all"})
    with pytest.raises(TrackerError, match=f"{d / HEAD_FILE} is not a valid ONNX model"):
        NanoTracker(d)
    swapped = tmp_path / "swapped"
    swapped.mkdir()
    shutil.copy(nano_models_dir / BACKBONE_FILE, swapped / HEAD_FILE)
    shutil.copy(nano_models_dir / HEAD_FILE, swapped / BACKBONE_FILE)
    with pytest.raises(TrackerError, match="do not work as the NanoTrack backbone and head"):
        NanoTracker(swapped)


def test_a_model_path_that_is_a_folder_is_named(tmp_path, nano_models_dir):
    d = _copy_models(nano_models_dir, tmp_path / "dir_head", **{HEAD_FILE: None})
    (d / HEAD_FILE).mkdir()
    with pytest.raises(TrackerError, match=f"{d / HEAD_FILE} is not a regular file"):
        NanoTracker(d)


def test_factory_builds_nano_only_with_a_model_folder(nano_models_dir):
    with pytest.raises(TrackerError, match="needs the folder of its two ONNX model files"):
        create_tracker("nano")
    spec = TrackerSpec("nano", nano_models=str(nano_models_dir))
    assert pickle.loads(pickle.dumps(spec)) == spec  # travels to worker processes and Ray tasks
    assert build_tracker(spec).name == "nano"


def test_bad_inputs_are_tracker_input_errors_not_cv2_crashes(nano):
    frame = np.zeros((120, 160, 3), np.uint8)
    with pytest.raises(TrackerInputError, match="outside"):
        nano.initialize(frame, (500, 10, 20, 20))
    with pytest.raises(TrackerInputError, match="non-positive size"):
        nano.initialize(frame, (10, 10, 0, 20))
    with pytest.raises(TrackerInputError, match="uint8"):
        nano.initialize(frame.astype(np.float32), (10, 10, 20, 20))
    with pytest.raises(TrackerInputError, match="H x W x 3"):
        nano.initialize(frame[..., 0], (10, 10, 20, 20))
    fresh = NanoTracker(nano.models_dir)
    with pytest.raises(TrackerError, match="before initialize"):
        fresh.track(frame)
    nano.initialize(frame, (10, 10, 20, 20))
    with pytest.raises(TrackerInputError, match="prior_box"):
        nano.track(frame, prior_box=(10, 10, float("nan"), 20))


def _vtest_frames(media_dir, n):
    cap = cv2.VideoCapture(str(media_dir / "vtest.avi"))
    frames = []
    while len(frames) < n:
        ok, bgr = cap.read()
        assert ok, "vtest.avi ended early"
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    cap.release()
    return frames


def test_follows_a_walking_pedestrian_in_real_footage(nano, media_dir):
    """vtest.avi (OpenCV's sample: pedestrians filmed from above): the person walking left on the right of
    frame 0 crosses about 200 px in 20 frames. The box must move with the person: it stays person-shaped, and
    in every frame the pixels that changed since the previous frame (the moving person) fill a large part of
    the box, many times their share of the whole image."""
    frames = _vtest_frames(media_dir, 21)
    init = (640, 240, 45, 82)
    nano.initialize(frames[0], init)
    boxes = []
    for prev, frame in zip(frames, frames[1:]):
        r = nano.track(frame)
        assert 0.0 <= r.score <= 1.0 and not r.prior_used and r.selected_block is None
        x, y, w, h = (int(round(v)) for v in r.box_xywh)
        moved = np.abs(cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY).astype(int)
                       - cv2.cvtColor(prev, cv2.COLOR_RGB2GRAY).astype(int)) > 25
        in_box = moved[max(0, y):y + h, max(0, x):x + w].mean()
        assert in_box > 0.25 and in_box > 10 * moved.mean(), (len(boxes) + 1, r.box_xywh, in_box, moved.mean())
        assert 1.3 < h / w < 3.5, r.box_xywh
        boxes.append(r.box_xywh)
    assert init[0] - boxes[-1][0] > 150  # it walked left, and the box went with it
    assert abs(boxes[-1][1] - init[1]) < 30


def _synthetic_scene(i: int, occluded: range):
    """A 480x360 smooth background with sensor noise, a 30x40 red/blue/yellow target moving right on a sine
    path (4 px per frame), hidden by a 100x200 grey pillar in the frames ``occluded``. Returns (frame RGB,
    true box)."""
    rng = np.random.default_rng(1000 + i)
    yy, xx = np.mgrid[0:360, 0:480]
    bg = np.stack([90 + 40 * np.sin(xx / 70.0), 110 + 30 * np.cos(yy / 50.0), 80 + 0 * xx], -1)
    frame = np.clip(bg + rng.normal(0, 4, bg.shape), 0, 255).astype(np.uint8)
    x, y = int(60 + 4 * i), int(150 + 20 * np.sin(i / 10))
    frame[y:y + 20, x:x + 30] = (220, 40, 40)
    frame[y + 20:y + 40, x:x + 30] = (30, 30, 200)
    frame[y + 15:y + 25, x + 10:x + 20] = (250, 250, 0)
    if i in occluded:
        frame[100:300, 200:300] = 128
    return frame, (float(x), float(y), 30.0, 40.0)


def test_synthetic_scene_follows_and_the_score_falls_when_the_target_is_hidden(nano):
    occluded = range(40, 52)
    frame, box = _synthetic_scene(0, occluded)
    nano.initialize(frame, box)
    visible_ious, visible_scores, hidden_scores = [], [], []
    for i in range(1, 52):
        frame, truth = _synthetic_scene(i, occluded)
        r = nano.track(frame)
        if i in occluded:
            hidden_scores.append(r.score)
        else:
            visible_ious.append(float(iou_xywh(np.asarray([r.box_xywh]), np.asarray([truth]))[0]))
            visible_scores.append(r.score)
    assert min(visible_ious) > 0.7, visible_ious
    # The tracker's own score: high while it sees the target, lower in every frame it is hidden. (It falls
    # only a little: NanoTrack scores background clutter as object-like; see docs/tracker.md.)
    assert min(visible_scores) > max(hidden_scores), (min(visible_scores), max(hidden_scores))
    assert np.mean(hidden_scores) < np.mean(visible_scores) - 0.02
