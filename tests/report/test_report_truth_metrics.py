"""Truth-based report metrics on hand-computed records: OPE AUC / P@20, target in frame, centring, distance."""
from __future__ import annotations

import math

import pytest

from app.flight_record import read_record
from report_records import default_control_config, make_frame, make_truth
from sim_replay.report import compute_metrics

B = (100.0, 100.0, 20.0, 20.0)


def _metrics(record_path, frames, **kw):
    return compute_metrics(read_record(record_path(frames, **kw)))


def test_auc_precision_and_in_frame_hand_computed(record_path):
    frames = [
        # before tracking started: not scored, not in the in-frame denominator
        make_frame(0, 0.0, state="idle", box=None, score=None, active=False, truth=make_truth(B)),
        make_frame(1, 0.1, state="acquiring", box=B, truth=make_truth(B)),                 # init: IoU 1, err 0
        make_frame(2, 0.2, box=(110, 100, 20, 20), truth=make_truth(B)),                   # IoU 1/3, err 10 px
        make_frame(3, 0.3, box=None, score=0.1, truth=make_truth(B, visible=0.5)),         # no box: fails all
        make_frame(4, 0.4, state="coasting", box=(130, 100, 20, 20), truth=make_truth(B)),  # IoU 0, err 30 px
        make_frame(5, 0.5, state="coasting", box=B, truth=make_truth(None, visible=0.0)),  # no truth box
    ]
    m = _metrics(record_path, frames)
    t = m.tracking
    assert t.frames == 4 and t.frames_without_box == 1
    # success counts: IoU 1 beats 20 of the 21 thresholds, IoU 1/3 beats 0..0.30 (7 thresholds)
    assert t.success_auc == pytest.approx((20 + 7) / (21 * 4))
    assert t.precision_20px == pytest.approx(2 / 4)
    assert t.mean_iou == pytest.approx((1 + 1 / 3) / 4)
    # in frame: frames 1..5 have truth after the start; frames 1..4 have visible_fraction > 0
    assert m.target_in_frame_ratio == pytest.approx(4 / 5)
    assert "tracking" not in m.unavailable


def test_filtered_boxes_are_scored_separately(record_path):
    frames = [make_frame(0, 0.0, box=B, filtered=B, truth=make_truth(B)),
              make_frame(1, 0.1, box=(130, 100, 20, 20), filtered=(110, 100, 20, 20), truth=make_truth(B))]
    m = _metrics(record_path, frames)
    assert m.tracking.precision_20px == pytest.approx(1 / 2)
    assert m.tracking_filtered.precision_20px == pytest.approx(1.0)
    assert m.tracking_filtered.success_auc == pytest.approx((20 + 7) / (21 * 2))


def test_centring_error_px_and_fraction(record_path):
    # image 640 x 480: centre (320, 240), diagonal 800 px. Truth centres offset 0, 30, 40 (3-4-5: 50) and 80 px.
    offsets = [(0, 0), (30, 0), (30, 40), (0, 80)]
    frames = [make_frame(i, 0.1 * i, truth=make_truth((310 + dx, 230 + dy, 20, 20)))
              for i, (dx, dy) in enumerate(offsets)]
    frames.append(make_frame(4, 0.4, truth=make_truth((0, 0, 20, 20), visible=0.0)))  # not in frame: excluded
    c = _metrics(record_path, frames).centring_error
    errs = [0.0, 30.0, 50.0, 80.0]
    assert c.frames == 4
    assert c.mean_px == pytest.approx(40.0)
    assert c.p50_px == pytest.approx(40.0)           # numpy linear: between 30 and 50
    assert c.p95_px == pytest.approx(50 + 0.85 * 30)  # position 0.95 * 3 = 2.85
    assert c.mean_fraction == pytest.approx(40.0 / 800.0)
    assert c.p95_fraction == pytest.approx((50 + 0.85 * 30) / 800.0)
    assert max(errs) / 800.0 >= c.p95_fraction


def test_distance_error_while_following(record_path):
    frames = [make_frame(0, 0.0, state="acquiring", truth=make_truth(distance_m=30.0)),  # not following
              make_frame(1, 0.1, truth=make_truth(distance_m=12.0)),
              make_frame(2, 0.2, truth=make_truth(distance_m=9.0)),
              make_frame(3, 0.3, state="coasting", truth=make_truth(distance_m=50.0)),   # not following
              make_frame(4, 0.4, truth=make_truth(distance_m=10.5))]
    d = _metrics(record_path, frames).distance_error
    assert d.frames == 3 and d.desired_distance_m == 10.0
    assert d.desired_distance_source == "control_config.follow.desired_distance_m"
    assert d.mean_m == pytest.approx((2 + 1 + 0.5) / 3)
    assert d.p95_m == pytest.approx(1 + 0.9 * 1)  # sorted 0.5, 1, 2: position 1.9
    assert d.final_m == pytest.approx(0.5)
    assert d.mean_fraction_of_desired == pytest.approx((2 + 1 + 0.5) / 3 / 10.0)


def test_distance_error_uses_configured_distance_not_truth(record_path):
    cfg = default_control_config()
    cfg["follow"]["desired_distance_m"] = 15.0
    frames = [make_frame(0, 0.0, truth=make_truth(distance_m=12.0, desired_distance_m=10.0))]
    d = _metrics(record_path, frames, control_config=cfg).distance_error
    assert d.final_m == pytest.approx(3.0)


def test_distance_error_falls_back_to_truth_desired_distance_and_says_so(record_path):
    cfg = default_control_config()
    del cfg["follow"]["desired_distance_m"]
    frames = [make_frame(0, 0.0, truth=make_truth(distance_m=12.0, desired_distance_m=8.0))]
    d = _metrics(record_path, frames, control_config=cfg).distance_error
    assert d.desired_distance_source == "truth.desired_distance_m" and d.desired_distance_m is None
    assert d.final_m == pytest.approx(4.0)
    assert d.mean_fraction_of_desired == pytest.approx(4.0 / 8.0)


def test_in_frame_of_visible_time_leaves_occluded_frames_out(record_path):
    hidden = (100.0, 100.0, 20.0, 20.0)  # inside the 640 x 480 image
    frames = [make_frame(0, 0.0, truth=make_truth()),
              make_frame(1, 0.1, state="coasting", truth=make_truth(hidden, visible=0.0)),    # fully hidden
              make_frame(2, 0.2, state="coasting", truth=make_truth(hidden, visible=0.05)),   # 95 % hidden
              make_frame(3, 0.3, truth=make_truth(None, visible=0.0)),                        # out of view
              make_frame(4, 0.4, truth=make_truth((630.0, 100.0, 10.0, 20.0), visible=0.05)),  # cut by the border
              make_frame(5, 0.5, truth=make_truth())]
    m = _metrics(record_path, frames)
    r = m.target_in_frame_of_visible
    assert r.occluded_frames == 2 and r.frames == 4 and r.in_frame_frames == 3
    assert r.ratio == pytest.approx(3 / 4)
    assert m.target_in_frame_ratio == pytest.approx(4 / 6)  # the plain ratio counts the occlusion as out of frame


def test_lost_episodes_after_an_occlusion_are_told_apart(record_path):
    inside, edge = (100.0, 100.0, 20.0, 20.0), (0.0, 100.0, 8.0, 20.0)
    frames = [make_frame(0, 0.0, truth=make_truth()),
              # 1: occluded while coasting, lost while still hidden, re-acquired
              make_frame(1, 0.1, state="coasting", box=None, truth=make_truth(inside, visible=0.0)),
              make_frame(2, 0.2, state="lost", box=None, truth=make_truth(inside, visible=0.0)),
              make_frame(3, 0.3, state="acquiring", truth=make_truth()),
              # lost again before following: the same occlusion still explains it
              make_frame(4, 0.4, state="lost", box=None, truth=make_truth()),
              make_frame(5, 0.5, truth=make_truth()),
              # 2: leaves the image at the left border (small visible part, but cut by the edge): not an occlusion
              make_frame(6, 0.6, state="coasting", box=None, truth=make_truth(edge, visible=0.05)),
              make_frame(7, 0.7, state="lost", box=None, truth=make_truth(None, visible=0.0)),
              make_frame(8, 0.8, truth=make_truth()),
              # 3: lost with the target in plain view
              make_frame(9, 0.9, state="lost", box=None, truth=make_truth())]
    lost = _metrics(record_path, frames).lost_outside_occlusion
    assert lost.total == 4 and lost.after_occlusion == 2 and lost.outside_occlusion == 2


def test_lost_outside_occlusion_needs_truth(record_path):
    m = _metrics(record_path, [make_frame(0, 0.0, state="lost", box=None)])
    assert m.lost_outside_occlusion is None and "not a simulation" in m.unavailable["lost_outside_occlusion"]
    assert m.lost_episodes.count == 1


def test_never_started_tracking_is_reported_unavailable(record_path):
    frames = [make_frame(i, 0.1 * i, state="idle", box=None, score=None, active=False, truth=make_truth())
              for i in range(3)]
    m = _metrics(record_path, frames)
    assert m.tracking is None and m.target_in_frame_ratio is None and m.centring_error is None
    assert "never started" in m.unavailable["tracking"]
    assert "following" in m.unavailable["distance_error"]
    assert not math.isnan(m.overview.duration_s)
