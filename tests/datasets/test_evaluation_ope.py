"""OPE numbers pinned on hand-computed cases, and checked against an independent re-implementation of the
OTB/UAV123 toolkit arithmetic (``+1``-pixel IoU, ``(w-1)/2`` centres)."""
from __future__ import annotations

import numpy as np
import pytest

from sim_replay.evaluation.ope import (CENTER_THRESHOLDS_PX, NORM_CENTER_THRESHOLDS, OVERLAP_THRESHOLDS,
                                       InvalidGTPolicy, average_scores, evaluate_sequence, failed_predictions)

NAN = float("nan")
GT = np.array([[0, 0, 10, 10]] * 5, dtype=float)
GT[3] = NAN
VALID = np.array([True, True, True, False, True])
PRED = np.array([
    [50, 50, 3, 3],    # frame 0: replaced by the ground truth -> IoU 1, error 0
    [5, 0, 10, 10],    # IoU 50/150 = 1/3, centre error 5 px, normalised 0.5
    [30, 0, 10, 10],   # IoU 0, error 30 px, normalised 3
    [0, 0, 10, 10],    # ground truth invalid
    [0, 0, 20, 10],    # IoU 100/200 = 0.5 exactly, error 5 px, normalised 0.5 exactly
], dtype=float)


def test_thresholds_are_the_toolkit_sets():
    assert len(OVERLAP_THRESHOLDS) == 21 and OVERLAP_THRESHOLDS[0] == 0 and OVERLAP_THRESHOLDS[-1] == 1
    assert OVERLAP_THRESHOLDS[10] == 0.5 and OVERLAP_THRESHOLDS[3] == 0.15
    assert CENTER_THRESHOLDS_PX.tolist() == list(range(51))
    assert len(NORM_CENTER_THRESHOLDS) == 51 and NORM_CENTER_THRESHOLDS[20] == 0.2 and NORM_CENTER_THRESHOLDS[-1] == 0.5


def test_hand_computed_exclude():
    s = evaluate_sequence(PRED, GT, VALID, InvalidGTPolicy.EXCLUDE)
    # IoUs of the 4 valid frames: 1, 1/3, 0, 0.5; success counts IoU > t (strict)
    expected = np.array([3] * 7 + [2] * 3 + [1] * 10 + [0]) / 4
    np.testing.assert_allclose(s.success_curve, expected)
    assert s.auc == pytest.approx(9.25 / 21)
    assert s.success_curve[10] == 0.25          # IoU exactly 0.5 is not a success at 0.5
    assert s.precision_curve[4] == 0.25 and s.precision_curve[5] == 0.75   # error exactly 5 counts at 5 (<=)
    assert s.precision_20px == 0.75 and s.precision_curve[30] == 1.0
    assert s.norm_precision == 0.25 and s.norm_precision_curve[50] == 0.75
    assert s.mean_iou == pytest.approx((1 + 1 / 3 + 0 + 0.5) / 4)
    assert (s.num_frames, s.num_valid_frames, s.num_sequences) == (5, 4, 1)


def test_hand_computed_uav_toolkit_and_count_as_failure():
    u = evaluate_sequence(PRED, GT, VALID, InvalidGTPolicy.UAV_TOOLKIT)
    np.testing.assert_allclose(u.success_curve, np.array([3] * 7 + [2] * 3 + [1] * 10 + [0]) / 5)
    assert u.auc == pytest.approx(7.4 / 21)
    assert u.precision_20px == pytest.approx(4 / 5)   # the invalid frame counts as a precision success
    assert u.norm_precision == pytest.approx(2 / 5)
    assert u.precision_curve[0] == pytest.approx(2 / 5)
    f = evaluate_sequence(PRED, GT, VALID, InvalidGTPolicy.COUNT_AS_FAILURE)
    assert f.auc == pytest.approx(7.4 / 21) and f.precision_20px == pytest.approx(3 / 5)
    assert f.norm_precision == pytest.approx(1 / 5)


def test_perfect_tracker_and_first_frame_counted():
    gt = np.array([[3, 4, 10, 20], [5, 6, 10, 20]], float)
    s = evaluate_sequence(np.array([[0, 0, 1, 1], [5, 6, 10, 20]], float), gt, np.ones(2, bool))
    assert s.auc == pytest.approx(20 / 21) and s.precision_20px == 1 and s.norm_precision == 1
    # a tracker that loses the target right after frame 0 still gets frame 0 (IoU 1) in the score
    lost = evaluate_sequence(np.array([[0, 0, 1, 1], [200, 200, 10, 20]], float), gt, np.ones(2, bool))
    assert lost.auc == pytest.approx(0.5 * 20 / 21) and lost.precision_20px == 0.5


def test_broken_predictions_are_failures_not_the_previous_box():
    pred = np.array([[NAN] * 4, [2, 0, 10, 10], [NAN, 1, 2, 3], [1, 1, 0, 5], [4, 0, -3, 10], [0, 0, np.inf, 5]])
    assert failed_predictions(pred).tolist() == [False, False, True, True, True, True]
    gt = np.array([[0, 0, 10, 10], [2, 0, 10, 10]] + [[2, 0, 10, 10]] * 4, float)
    s = evaluate_sequence(pred, gt, np.ones(6, bool))
    # frames 0 (the init box) and 1 are exact (IoU 1 > t for 20 of 21 thresholds, error 0); 2..5 fail everything.
    # The OTB repair would have copied frame 1's exact box into frames 2..5 (AUC 20/21).
    assert s.auc == pytest.approx(2 / 6 * 20 / 21)
    assert s.success_curve[0] == pytest.approx(2 / 6)     # IoU 0 is no success even at threshold 0
    assert s.precision_curve[-1] == pytest.approx(2 / 6) and s.norm_precision_curve[-1] == pytest.approx(2 / 6)
    assert s.mean_iou == pytest.approx(2 / 6) and s.num_failed_predictions == 4


def test_all_nan_result_scores_as_a_tracker_lost_after_frame_0():
    n = 30
    gt = np.column_stack([np.full(n, 100.0), np.full(n, 80.0), np.full(n, 40.0), np.full(n, 30.0)])
    gt[:, 0] += np.arange(n) * 0.5      # a slow target: a box frozen at the init box stays near it
    exact = evaluate_sequence(gt, gt, np.ones(n, bool))
    nan = evaluate_sequence(np.full((n, 4), NAN), gt, np.ones(n, bool))
    frozen = evaluate_sequence(np.repeat(gt[:1], n, axis=0), gt, np.ones(n, bool))
    assert exact.auc == pytest.approx(20 / 21)
    assert nan.auc == pytest.approx(20 / 21 / n) and nan.precision_20px == pytest.approx(1 / n)
    assert frozen.auc > 0.5 > nan.auc      # what the OTB repair turned an all-NaN result into
    assert nan.num_failed_predictions == n - 1


def test_failed_predictions_on_invalid_ground_truth_follow_the_policy():
    """A missing box on a frame without ground truth is not a tracking failure: the GT policy decides."""
    pred = PRED.copy()
    pred[3] = NAN
    for policy in InvalidGTPolicy:
        a, b = evaluate_sequence(PRED, GT, VALID, policy), evaluate_sequence(pred, GT, VALID, policy)
        np.testing.assert_array_equal(a.success_curve, b.success_curve)
        np.testing.assert_array_equal(a.precision_curve, b.precision_curve)
        assert b.num_failed_predictions == 0


def test_huge_finite_boxes_score_without_nan():
    gt = np.array([[0, 0, 10, 10]] * 3, float)
    pred = np.array([[0, 0, 10, 10], [0, 0, 1e308, 1e308], [-1e308, -1e308, 1e308, 1e308]])
    s = evaluate_sequence(pred, gt, np.ones(3, bool))
    assert np.isfinite(s.success_curve).all() and s.success_curve[0] == pytest.approx(1 / 3)
    assert s.precision_curve[-1] == pytest.approx(1 / 3) and np.isfinite(s.mean_iou)


def test_average_weighs_sequences_equally():
    a = evaluate_sequence(PRED, GT, VALID)
    b = evaluate_sequence(GT[:2], GT[:2], VALID[:2])   # perfect, 2 frames
    m = average_scores([a, b])
    assert m.auc == pytest.approx((9.25 / 21 + 20 / 21) / 2)
    assert (m.num_sequences, m.num_frames) == (2, 7)


def test_shape_errors():
    with pytest.raises(ValueError, match="differ"):
        evaluate_sequence(PRED[:3], GT, VALID)
    with pytest.raises(ValueError, match="first frame"):
        evaluate_sequence(PRED, GT, np.array([False, True, True, False, True]))


def _toolkit_reference(pred, gt):
    """Independent transcription of the OTB/UAV123 toolkit arithmetic for all-valid ground truth."""
    pred = pred.copy()
    pred[0] = gt[0]
    l = np.maximum(pred[:, 0], gt[:, 0])
    r = np.minimum(pred[:, 0] + pred[:, 2] - 1, gt[:, 0] + gt[:, 2] - 1)
    t = np.maximum(pred[:, 1], gt[:, 1])
    b = np.minimum(pred[:, 1] + pred[:, 3] - 1, gt[:, 1] + gt[:, 3] - 1)
    inter = np.maximum(0, r - l + 1) * np.maximum(0, b - t + 1)
    iou = inter / (pred[:, 2] * pred[:, 3] + gt[:, 2] * gt[:, 3] - inter)
    cp = pred[:, :2] + (pred[:, 2:] - 1) / 2
    cg = gt[:, :2] + (gt[:, 2:] - 1) / 2
    err = np.sqrt(((cp - cg) ** 2).sum(1))
    nerr = np.sqrt(((cp / gt[:, 2:] - cg / gt[:, 2:]) ** 2).sum(1))
    succ = np.array([(iou > th).mean() for th in np.arange(0, 1.0001, 0.05)])
    prec = np.array([(err <= th).mean() for th in range(51)])
    nprec = np.array([(nerr <= th).mean() for th in np.arange(51) / 100])
    return succ, prec, nprec


def test_matches_toolkit_arithmetic_on_random_boxes():
    rng = np.random.default_rng(7)
    n = 400
    gt = np.column_stack([rng.uniform(0, 300, n), rng.uniform(0, 200, n), rng.uniform(5, 80, n),
                          rng.uniform(5, 80, n)])
    pred = gt + rng.normal(0, 12, size=(n, 4))
    pred[:, 2:] = np.abs(pred[:, 2:]) + 1
    s = evaluate_sequence(pred, gt, np.ones(n, bool))
    succ, prec, nprec = _toolkit_reference(pred, gt)
    np.testing.assert_allclose(s.success_curve, succ, atol=1e-12)
    np.testing.assert_allclose(s.precision_curve, prec, atol=1e-12)
    np.testing.assert_allclose(s.norm_precision_curve, nprec, atol=1e-12)
