"""Tracker-level equivalence with the official tracker class (golden sequence.npz)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from tracker.preprocessing import Normalizer, sample_target
from tracker.sglatrack import SGLATrackConfig, SGLATrackTracker

BOX_TOL_PX = 1e-3


@pytest.fixture(scope="module")
def tracker(golden_checkpoint):
    return SGLATrackTracker.from_checkpoint(golden_checkpoint, SGLATrackConfig(backend="eager"))


def test_template_crop_and_tensor(golden_sequence):
    d = golden_sequence
    crop = sample_target(d["frames"][0], tuple(d["init_box"]), 2.0, 128)
    assert crop.crop_size_px == int(d["template_crop_sz"])
    assert crop.origin_xy == tuple(d["template_crop_xy1"].tolist())  # 80.5 -> 80: Python round, ties to even
    assert crop.resize_factor == pytest.approx(float(d["template_resize_factor"]), abs=0)
    np.testing.assert_array_equal(crop.image, d["template_crop"])
    np.testing.assert_allclose(Normalizer()(crop.image).numpy(), d["template_tensor"], rtol=0, atol=1e-6)


@pytest.mark.parametrize("run", ["closed", "open"])
def test_search_crop_geometry_every_frame(golden_sequence, run):
    d = golden_sequence
    for t in range(1, 40):
        crop = sample_target(d["frames"][t], tuple(d[f"{run}_state_in"][t - 1]), 4.0, 256)
        assert crop.crop_size_px == d[f"{run}_crop_sz"][t - 1], t
        assert crop.origin_xy == tuple(d[f"{run}_crop_xy1"][t - 1].tolist()), t
        assert crop.resize_factor == pytest.approx(d[f"{run}_resize_factor"][t - 1], abs=1e-12)
    for i, t in enumerate(d[f"{run}_crop_frames"]):
        crop = sample_target(d["frames"][t], tuple(d[f"{run}_state_in"][t - 1]), 4.0, 256)
        np.testing.assert_array_equal(crop.image, d[f"{run}_search_crops"][i])
    if run == "closed":
        crop = sample_target(d["frames"][1], tuple(d["closed_state_in"][0]), 4.0, 256)
        np.testing.assert_allclose(Normalizer()(crop.image).numpy(), d["closed_search_tensor_f1"], rtol=0, atol=1e-6)


def test_closed_loop_reproduces_official_boxes(tracker, golden_sequence):
    d = golden_sequence
    tracker.initialize(d["frames"][0], d["init_box"])
    for t in range(1, 40):
        r = tracker.track(d["frames"][t])
        np.testing.assert_allclose(r.box_xywh, d["closed_boxes"][t], rtol=0, atol=BOX_TOL_PX, err_msg=f"frame {t}")
        assert r.selected_block == d["closed_selected_block"][t - 1], t
        assert r.blocks_run == (0, 1, 2, 3, 4, 5, r.selected_block)
        assert 0.0 < r.score < 1.0 and r.score <= r.raw_score


def test_open_loop_with_prior_box_reproduces_official_boxes(tracker, golden_sequence):
    d = golden_sequence
    tracker.initialize(d["frames"][0], d["init_box"])
    padded = set(d["open_padded_frames"].tolist())
    assert padded  # the run does exercise border padding
    for t in range(1, 40):
        r = tracker.track(d["frames"][t], prior_box=d["openloop_states"][t])
        assert r.prior_used
        np.testing.assert_allclose(r.box_xywh, d["open_boxes"][t], rtol=0, atol=BOX_TOL_PX, err_msg=f"frame {t}")
        assert r.selected_block == d["open_selected_block"][t - 1], t


def test_network_decode_on_golden_crops(tracker, golden_sequence):
    """Network + postprocessing alone, fed the official crops (independent of our resize)."""
    d = golden_sequence
    tracker.initialize(d["frames"][0], d["init_box"])
    net = tracker.network
    for i, t in enumerate(d["open_crop_frames"]):
        search = Normalizer()(d["open_search_crops"][i])
        with torch.no_grad():
            out = net(tracker.backend.template, search)
        boxes, _, idx = net.box_head.decode(out.score_map * tracker.backend.window, out.size_map, out.offset_map)
        np.testing.assert_allclose(boxes[0].numpy(), d["open_pred_box_norm"][t - 1], rtol=0, atol=1e-5)
        assert int(idx[0]) == d["open_argmax_hann"][t - 1]
        _, _, idx_raw = net.box_head.decode(out.score_map, out.size_map, out.offset_map)
        assert int(idx_raw[0]) == d["open_argmax_nohann"][t - 1]
        np.testing.assert_allclose(out.backbone.pro[0].numpy(), d["open_pro"][t - 1], rtol=0, atol=1e-5)


@pytest.mark.slow
def test_fused_attention_stays_within_documented_tolerance(golden_checkpoint, golden_sequence):
    d = golden_sequence
    fast = SGLATrackTracker.from_checkpoint(golden_checkpoint, SGLATrackConfig(backend="eager", fused_attn=True))
    fast.initialize(d["frames"][0], d["init_box"])
    for t in range(1, 40):
        r = fast.track(d["frames"][t], prior_box=d["openloop_states"][t])
        np.testing.assert_allclose(r.box_xywh, d["open_boxes"][t], rtol=0, atol=BOX_TOL_PX, err_msg=f"frame {t}")
