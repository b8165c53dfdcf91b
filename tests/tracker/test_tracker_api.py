"""The tracker interface: input validation, prior_box, inference modes, devices (random-weight model)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from tracker.errors import TrackerError, TrackerInputError
from tracker.factory import create_tracker
from tracker.models import build_sglatrack
from tracker.sglatrack import SGLATrackConfig, SGLATrackTracker


def _frame(seed: int = 0, h: int = 240, w: int = 320) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


@pytest.fixture(scope="module")
def network():
    torch.manual_seed(3)
    return build_sglatrack("deit")


def _tracker(network, **kw) -> SGLATrackTracker:
    """The tracker wrapper's behaviour does not depend on the backend: test it on the eager reference (the
    other backends are checked against it in test_tracker_backends.py)."""
    kw.setdefault("backend", "eager")
    return SGLATrackTracker(network, SGLATrackConfig(**kw))


@pytest.mark.parametrize(
    "frame, match",
    [
        (np.zeros((10, 10, 3), np.float32), "uint8"),
        (np.zeros((10, 10), np.uint8), "H x W x 3"),
        (np.zeros((10, 10, 4), np.uint8), "H x W x 3"),
        (np.zeros((0, 10, 3), np.uint8), "empty"),
        ([[0, 0, 0]], "numpy array"),
    ],
)
def test_bad_frames_are_rejected(network, frame, match):
    t = _tracker(network)
    with pytest.raises(TrackerInputError, match=match):
        t.initialize(frame, (1, 1, 5, 5))
    t.initialize(_frame(), (100, 100, 40, 30))
    with pytest.raises(TrackerInputError, match=match):
        t.track(frame)


@pytest.mark.parametrize(
    "box, match",
    [
        ((10, 10, 0, 5), "non-positive"),
        ((10, 10, -3, 5), "non-positive"),
        ((float("nan"), 10, 5, 5), "NaN"),
        ((10, 10, float("inf"), 5), "NaN or infinity"),
        ((400, 10, 5, 5), "outside"),
        ((-20, -20, 10, 10), "outside"),
        ((1, 2, 3), "4 numbers"),
        ("abc", "4 numbers"),
    ],
)
def test_bad_boxes_are_rejected_at_initialize(network, box, match):
    with pytest.raises(TrackerInputError, match=match):
        _tracker(network).initialize(_frame(), box)


def test_track_before_initialize_is_an_error(network):
    with pytest.raises(TrackerError, match="before initialize"):
        _tracker(network).track(_frame())


def test_prior_box_recentres_the_search(network):
    frame0, frame1 = _frame(0), _frame(1)
    a, b = _tracker(network), _tracker(network)
    a.initialize(frame0, (100, 100, 40, 30))
    b.initialize(frame0, (100, 100, 40, 30))
    ra = a.track(frame1)
    rb = b.track(frame1, prior_box=(20, 30, 40, 30))
    assert not ra.prior_used and rb.prior_used
    assert ra.box_xywh != rb.box_xywh
    # The prior replaces the previous state: the same prior as the state gives the same answer.
    c = _tracker(network)
    c.initialize(frame0, (100, 100, 40, 30))
    rc = c.track(frame1, prior_box=(100, 100, 40, 30))
    assert rc.box_xywh == ra.box_xywh
    with pytest.raises(TrackerInputError, match="prior_box"):
        c.track(frame1, prior_box=(1e6, 0, 5, 5))


def test_result_fields_and_latency(network):
    t = _tracker(network)
    t.initialize(_frame(0), (100, 100, 40, 30))
    r = t.track(_frame(1))
    x, y, w, h = r.box_xywh
    assert w >= 10 and h >= 10 and 0 <= x <= 320 - 10 and 0 <= y <= 240 - 10  # clip_box margin 10
    assert 0 < r.score < 1
    assert set(r.latency_ms) == {"preprocess", "network", "postprocess", "total"}
    assert all(v >= 0 for v in r.latency_ms.values())
    assert r.latency_ms["total"] >= r.latency_ms["network"]


def test_inference_modes_report_the_blocks_they_ran(network):
    frame0, frame1 = _frame(0), _frame(1)
    results = {}
    for mode in ("direct", "fixed", "full", "adaptive"):
        t = _tracker(network, mode=mode)
        t.initialize(frame0, (100, 100, 40, 30))
        results[mode] = t.track(frame1)
    d = results["direct"]
    assert d.blocks_run[:6] == (0, 1, 2, 3, 4, 5) and len(d.blocks_run) == 7 and d.blocks_run[6] == d.selected_block
    assert 6 <= d.selected_block <= 11
    assert results["fixed"].blocks_run == (0, 1, 2, 3, 4, 5, 6) and results["fixed"].selected_block is None
    assert results["full"].blocks_run == tuple(range(12)) and results["full"].selected_block is None
    ad = results["adaptive"].blocks_run
    assert list(ad[: len(ad) - 1]) == list(range(len(ad) - 1)) or ad == tuple(range(12))


def test_adaptive_threshold_controls_the_exit(network):
    """A low threshold saturates at once (exit after block 1 + one later block); an impossible one runs all."""
    frame0, frame1 = _frame(0), _frame(1)
    early = _tracker(network, mode="adaptive", saturation_threshold=0.01)
    early.initialize(frame0, (100, 100, 40, 30))
    r = early.track(frame1)
    assert r.blocks_run[:2] == (0, 1) and len(r.blocks_run) == 3 and 6 <= r.blocks_run[2] <= 11
    never = _tracker(network, mode="adaptive", saturation_threshold=0.999999)
    never.initialize(frame0, (100, 100, 40, 30))
    assert never.track(frame1).blocks_run == tuple(range(12))


def test_fixed_block_is_configurable(network):
    t = _tracker(network, mode="fixed", fixed_block=9)
    t.initialize(_frame(0), (100, 100, 40, 30))
    assert t.track(_frame(1)).blocks_run == (0, 1, 2, 3, 4, 5, 9)


@pytest.mark.parametrize("kw, match", [({"mode": "fast"}, "inference mode"), ({"fixed_block": 3}, "fixed_block"),
                                       ({"saturation_threshold": 1.5}, "saturation_threshold")])
def test_bad_config_is_rejected(network, kw, match):
    with pytest.raises(TrackerError, match=match):
        _tracker(network, **kw)


def test_cuda_only_when_asked_and_present(network):
    t = _tracker(network)
    assert next(t.network.parameters()).device.type == "cpu"
    if not torch.cuda.is_available():
        with pytest.raises(TrackerError, match="CUDA is not available"):
            _tracker(network, device="cuda")
    with pytest.raises(TrackerError, match="device"):
        _tracker(network, device="tpu")


@pytest.mark.parametrize("variant", ["vit", "eva"])
def test_other_variants_build_and_track(variant):
    torch.manual_seed(0)
    net = build_sglatrack(variant)
    t = SGLATrackTracker(net, SGLATrackConfig(variant=variant, backend="eager"))
    t.initialize(_frame(0), (100, 100, 40, 30))
    r = t.track(_frame(1))
    assert len(r.blocks_run) == 7 and np.all(np.isfinite(r.box_xywh))


def test_factory_names_and_errors():
    with pytest.raises(TrackerError, match="needs a checkpoint"):
        create_tracker("sglatrack")
    with pytest.raises(TrackerError, match="unknown tracker"):
        create_tracker("siamfc")
    assert create_tracker("mil").name == "mil"


@pytest.mark.parametrize("box, match", [
    ((0, 0, 1e12, 1e12), r"init box \(0.0, 0.0, 1000000000000.0, 1000000000000.0\) is too large for the 320x240 "
                         r"frame \(w and h may be at most 2 times the frame's: 640 x 480 px\)"),
    ((0, 0, 641, 100), "too large for the 320x240 frame"),
    ((0, 0, 100, 480.5), "too large for the 320x240 frame"),
    ((319.5, 10, 20, 20), r"overlaps the 320x240 frame by less than one pixel"),
    ((-19.5, 10, 20, 20), r"overlaps the 320x240 frame by less than one pixel"),
])
def test_absurd_boxes_are_rejected_by_every_tracker(network, box, match):
    """Issue 15: ``track --init-box 0,0,1e12,1e12`` overlapped the frame and ran into a traceback."""
    from tracker.classical import CLASSICAL_TRACKERS, OpenCVTracker

    trackers = [_tracker(network)]
    for name in CLASSICAL_TRACKERS:
        try:
            trackers.append(OpenCVTracker(name))
        except TrackerError:            # not in this OpenCV build
            pass
    assert len(trackers) >= 2
    for t in trackers:
        with pytest.raises(TrackerInputError, match=match):
            t.initialize(_frame(), box)
    t = _tracker(network)
    t.initialize(_frame(), (100, 100, 40, 30))
    with pytest.raises(TrackerInputError, match=match.replace("init box", "prior_box")):
        t.track(_frame(1), prior_box=box)


def test_boxes_up_to_twice_the_frame_and_one_pixel_of_overlap_are_accepted(network):
    t = _tracker(network)
    t.initialize(_frame(), (-160, -120, 640, 480))     # twice the frame, centred on it
    t.initialize(_frame(), (319, 239, 20, 20))          # one pixel inside the corner
    assert t.track(_frame(1)).box_xywh


def test_track_command_rejects_a_huge_init_box_with_one_line(tmp_path, capsys):
    from app.cli import main
    from app.demo_video import generate_demo_clip

    clip = generate_demo_clip(tmp_path / "c.mp4", num_frames=3)
    assert main(["track", "--input", str(clip.video_path), "--init-box", "0,0,1e12,1e12", "--tracker", "mil",
                 "--output", str(tmp_path / "o.txt")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "(0.0, 0.0, 1000000000000.0, 1000000000000.0) is too large for the" in err and " frame " in err


def test_template_update_refreshes_the_template_from_confident_frames_only(network):
    """``template_update_interval``: every N frames a frame scoring at least the minimum gives the template (the
    crop around its tracked box, as the first template); below the minimum the old template stays; 0 (the
    official tracker) never replaces it."""
    frames = [_frame(k) for k in range(7)]

    def templates(**kw):
        t = _tracker(network, **kw)
        t.initialize(frames[0], (100, 100, 40, 30))
        seen = [t.backend.template.clone()]
        for f in frames[1:]:
            t.track(f)
            if not torch.equal(t.backend.template, seen[-1]):
                seen.append(t.backend.template.clone())
        return len(seen) - 1

    assert templates() == 0
    assert templates(template_update_interval=2, template_update_min_score=1e-6) == 3  # frames 2, 4, 6
    assert templates(template_update_interval=2, template_update_min_score=1.0) == 0  # never that confident
    with pytest.raises(TrackerError, match="template_update_interval"):
        SGLATrackConfig(template_update_interval=-1).validate()
    with pytest.raises(TrackerError, match="template_update_min_score"):
        SGLATrackConfig(template_update_min_score=0.0).validate()
