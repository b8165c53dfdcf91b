"""One-pass evaluation (OPE) of a tracker on one sequence, as the UAV123/OTB toolkits and pytracking do it.

All boxes are ``(x, y, w, h)`` in image pixels (top-left + size). Conventions, checked against the OTB/UAV123
MATLAB toolkit (``calcSeqErrRobust`` + ``perfPlot``) and pytracking's ``analysis/extract_results.py``:

* **First frame**: the prediction of frame 0 is replaced by the ground truth (the tracker was initialised
  with it) and the frame **is counted** (IoU 1, centre error 0).
* **Failed predictions**: a later frame whose predicted box is NaN/inf or has a width or height <= 0 (a
  result file's missing or unreadable line arrives here as NaN, see :mod:`sim_replay.evaluation.results_io`)
  is a failure: IoU 0 (no success at any threshold, 0 included, since success needs IoU > t) and an infinite
  centre error (no precision success at any threshold). The toolkits differ here and neither rule is safe to
  copy: the OTB/UAV123 MATLAB toolkit replaces such a box by the previous one, so an all-NaN result scores as
  a box frozen at the initialisation box (nearly the ground truth's score on a slow target); pytracking
  refuses a result with any NaN or negative size, repeats the previous box for a zero size and fills missing
  final rows with zero boxes (failures).
* **IoU**: the toolkits compute the intersection with the ``+1``-pixel convention
  (``min(x1+w1-1, x2+w2-1) - max(x1, x2) + 1``) but the areas as ``w*h``; the ``-1`` and ``+1`` cancel, so it
  equals the continuous IoU ``inter / (w1*h1 + w2*h2 - inter)`` used here
  (:func:`tracker.metrics.iou_xywh`, no ``+1`` anywhere).
* **Centre error**: Euclidean distance of the box centres in pixels. The toolkits' centre ``x + (w-1)/2``
  differs from ``x + w/2`` by the same 0.5 px for both boxes, so the distance is identical.
* **Normalised centre error** (LaSOT/TrackingNet style): the centre difference divided per axis by the
  ground-truth width/height, then the Euclidean norm (dimensionless).
* **Success curve**: fraction of frames with IoU **strictly greater** than each of the 21 thresholds
  0, 0.05, ..., 1; **AUC** = mean of the 21 values. **Precision curve**: fraction with centre error
  **less than or equal** to 0, 1, ..., 50 px; **P@20** = value at 20 px. **Normalised precision curve**:
  thresholds 0, 0.01, ..., 0.5; **NP** = value at 0.2 (pytracking's "Norm Precision"); its mean over the 51
  thresholds is also reported (the LaSOT paper's area under the curve).
* **Overall** scores average the per-sequence curves (each sequence weighs the same), then take AUC/P@20/NP.

Frames whose ground truth is absent or invalid (see :mod:`sim_replay.datasets.sequence`) are handled by an
:class:`InvalidGTPolicy`: the toolkits differ here, so the policy is explicit.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from tracker.metrics import iou_xywh

#: IoU thresholds of the success plot: 0, 0.05, ..., 1 (21 values, each the double nearest k/20).
OVERLAP_THRESHOLDS: np.ndarray = np.arange(21) / 20.0
#: Centre-error thresholds of the precision plot, pixels: 0, 1, ..., 50.
CENTER_THRESHOLDS_PX: np.ndarray = np.arange(51, dtype=np.float64)
#: Normalised centre-error thresholds: 0, 0.01, ..., 0.5 (dimensionless).
NORM_CENTER_THRESHOLDS: np.ndarray = np.arange(51) / 100.0
PRECISION_THRESHOLD_PX = 20.0
NORM_PRECISION_THRESHOLD = 0.2
_P20 = int(np.flatnonzero(CENTER_THRESHOLDS_PX == PRECISION_THRESHOLD_PX)[0])
_NP20 = int(np.flatnonzero(np.isclose(NORM_CENTER_THRESHOLDS, NORM_PRECISION_THRESHOLD))[0])


class InvalidGTPolicy(str, enum.Enum):
    """How frames without a valid ground-truth box enter the scores.

    * ``exclude``: they are left out of numerator and denominator of every curve (pytracking for OTB, GOT-10k,
      and all datasets other than UAV123 and LaSOT).
    * ``uav_toolkit``: the denominator is the full sequence length; such a frame never counts as a success in
      the success plot but always counts as a success in the precision plots (its error is set to -1). This is
      the UAV123/OTB MATLAB toolkit's behaviour and pytracking's for its ``uav`` dataset.
    * ``count_as_failure``: the denominator is the full sequence length and such a frame fails every curve
      (pytracking for LaSOT, where absent frames are occluded or out-of-view targets).
    """

    EXCLUDE = "exclude"
    UAV_TOOLKIT = "uav_toolkit"
    COUNT_AS_FAILURE = "count_as_failure"


@dataclass(frozen=True)
class Scores:
    """Curves and summary numbers (fractions in [0, 1]) for one sequence or averaged over several.

    Attributes:
        success_curve: (21,) success rate at :data:`OVERLAP_THRESHOLDS`.
        precision_curve: (51,) precision at :data:`CENTER_THRESHOLDS_PX` (pixels).
        norm_precision_curve: (51,) normalised precision at :data:`NORM_CENTER_THRESHOLDS`.
        mean_iou: mean IoU over the valid frames (average overlap).
        num_sequences: sequences averaged (1 for a single sequence).
        num_frames: frames in the sequence(s); num_valid_frames: of which with valid ground truth.
        num_failed_predictions: frames with valid ground truth (after frame 0) whose prediction is no valid box
            (NaN/inf, missing, non-positive size), scored as failures.
    """

    success_curve: np.ndarray
    precision_curve: np.ndarray
    norm_precision_curve: np.ndarray
    mean_iou: float
    num_sequences: int
    num_frames: int
    num_valid_frames: int
    num_failed_predictions: int = 0

    @property
    def auc(self) -> float:
        """Area under the success curve: the mean of its 21 values."""
        return float(np.mean(self.success_curve))

    @property
    def precision_20px(self) -> float:
        """Precision at a 20-pixel centre-error threshold."""
        return float(self.precision_curve[_P20])

    @property
    def norm_precision(self) -> float:
        """Normalised precision at threshold 0.2."""
        return float(self.norm_precision_curve[_NP20])

    @property
    def norm_precision_auc(self) -> float:
        """Mean of the normalised precision curve over 0..0.5."""
        return float(np.mean(self.norm_precision_curve))

    def summary(self) -> dict[str, float | int]:
        """The headline numbers as a JSON-ready dict (fractions in [0, 1])."""
        return {"auc": self.auc, "precision_20px": self.precision_20px, "norm_precision": self.norm_precision,
                "norm_precision_auc": self.norm_precision_auc, "mean_iou": self.mean_iou,
                "num_sequences": self.num_sequences, "num_frames": self.num_frames,
                "num_valid_frames": self.num_valid_frames, "num_failed_predictions": self.num_failed_predictions}


def failed_predictions(pred: np.ndarray) -> np.ndarray:
    """(N,) bool: True where a predicted ``x, y, w, h`` box is no valid box (a NaN/inf value, or a width or height
    <= 0). Frame 0 is never failed: its prediction is replaced by the ground truth."""
    boxes = np.asarray(pred, dtype=np.float64).reshape(-1, 4)
    with np.errstate(invalid="ignore"):
        failed = ~np.isfinite(boxes).all(axis=1) | ~(boxes[:, 2] > 0) | ~(boxes[:, 3] > 0)
    failed[:1] = False
    return failed


def evaluate_sequence(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray,
                      policy: InvalidGTPolicy = InvalidGTPolicy.EXCLUDE) -> Scores:
    """Score predictions ``pred`` (N, 4) against ground truth ``gt`` (N, 4) with validity mask ``valid`` (N,).

    ``gt[0]`` must be valid (it is the init box). Raises ``ValueError`` on shape mismatch.
    """
    gt = np.asarray(gt, dtype=np.float64).reshape(-1, 4)
    valid = np.asarray(valid, dtype=bool).reshape(-1)
    pred = np.asarray(pred, dtype=np.float64).reshape(-1, 4)
    if pred.shape != gt.shape or valid.shape[0] != gt.shape[0]:
        raise ValueError(f"predictions {pred.shape}, ground truth {gt.shape} and valid mask {valid.shape} differ")
    if not valid[0]:
        raise ValueError("the first frame's ground truth must be valid (it is the initialisation box)")
    policy = InvalidGTPolicy(policy)
    failed = failed_predictions(pred)[valid]
    pred = pred.copy()
    pred[0] = gt[0]
    p, g = pred[valid], gt[valid]
    p[failed] = g[failed]          # placeholders, so no NaN arithmetic; their scores are overwritten below
    with np.errstate(over="ignore", invalid="ignore"):     # huge finite boxes: an infinite area, IoU 0
        iou = iou_xywh(p, g)
        delta = (p[:, :2] + p[:, 2:] / 2.0) - (g[:, :2] + g[:, 2:] / 2.0)
        err = np.hypot(delta[:, 0], delta[:, 1])
        norm_delta = delta / g[:, 2:]
        norm_err = np.hypot(norm_delta[:, 0], norm_delta[:, 1])
    iou[failed | ~np.isfinite(iou)] = 0.0
    err[failed | np.isnan(err)] = np.inf
    norm_err[failed | np.isnan(norm_err)] = np.inf

    n_all, n_valid = gt.shape[0], int(valid.sum())
    n_invalid = n_all - n_valid
    success = (iou[:, None] > OVERLAP_THRESHOLDS[None, :]).sum(0).astype(np.float64)
    prec = (err[:, None] <= CENTER_THRESHOLDS_PX[None, :]).sum(0).astype(np.float64)
    norm_prec = (norm_err[:, None] <= NORM_CENTER_THRESHOLDS[None, :]).sum(0).astype(np.float64)
    if policy is InvalidGTPolicy.EXCLUDE:
        denom = n_valid
    elif policy is InvalidGTPolicy.UAV_TOOLKIT:
        denom = n_all
        prec += n_invalid
        norm_prec += n_invalid
    else:
        denom = n_all
    return Scores(success / denom, prec / denom, norm_prec / denom, float(iou.mean()), 1, n_all, n_valid,
                  int(failed.sum()))


def average_scores(scores: list[Scores]) -> Scores:
    """Average per-sequence curves (every sequence weighs the same, as the toolkits do)."""
    if not scores:
        raise ValueError("no sequences to average")
    return Scores(
        success_curve=np.mean([s.success_curve for s in scores], axis=0),
        precision_curve=np.mean([s.precision_curve for s in scores], axis=0),
        norm_precision_curve=np.mean([s.norm_precision_curve for s in scores], axis=0),
        mean_iou=float(np.mean([s.mean_iou for s in scores])),
        num_sequences=sum(s.num_sequences for s in scores),
        num_frames=sum(s.num_frames for s in scores),
        num_valid_frames=sum(s.num_valid_frames for s in scores),
        num_failed_predictions=sum(s.num_failed_predictions for s in scores),
    )
