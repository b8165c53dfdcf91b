"""Metrics that need the simulation's ground truth (``truth`` block per frame): tracking accuracy, target in
frame (of all and of the unoccluded time), centring error, distance error and lost episodes outside occlusions.
Each function returns ``(result, None)`` or ``(None, reason)`` when the record cannot give the metric (e.g. a real
flight has no truth)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from control.state_machine import FollowState
from sim_replay.evaluation.ope import InvalidGTPolicy, evaluate_sequence
from sim_replay.report.series import FlightSeries, box_centres_px, tracking_start_index
from sim_replay.report.stats import mean_or_none, percentile_or_none, runs

NO_TRUTH = "the record has no truth blocks (not a simulation)"
NOT_STARTED = "tracking never started (no frame with an active tracker)"

#: A target in the image with less than this visible fraction is "occluded" (at least 90 % hidden: the
#: full-occlusion level of the synthetic dataset, ``sim_replay.datasets.synthetic.FULL_OCCLUSION_FRACTION``).
OCCLUDED_MAX_VISIBLE_FRACTION = 0.1


@dataclass(frozen=True)
class TrackingAccuracy:
    """One-pass evaluation of a box stream against the truth box (fractions in [0, 1]).

    Attributes:
        frames: frames scored (truth box present, from the tracking start on).
        frames_without_box: of which the stream had no box (they fail every threshold).
        success_auc: mean of the success curve (fraction with IoU > 0, 0.05, ..., 1).
        precision_20px: fraction with centre error <= 20 px.
        mean_iou: mean IoU, frames without box counting 0.
    """

    frames: int
    frames_without_box: int
    success_auc: float
    precision_20px: float
    mean_iou: float


@dataclass(frozen=True)
class CentringError:
    """Distance of the truth box centre from the image centre over the frames with the target in frame.

    ``*_px`` in pixels, ``*_fraction`` as a fraction of the image diagonal.
    """

    frames: int
    mean_px: float
    p50_px: float
    p95_px: float
    mean_fraction: float
    p50_fraction: float
    p95_fraction: float


@dataclass(frozen=True)
class DistanceError:
    """``|truth.distance_m - desired_distance_m|`` (metres) over the frames in state ``following``.

    ``desired_distance_source`` says where the desired distance came from: the header's
    ``control_config.follow.desired_distance_m`` or, when the header lacks it, each frame's
    ``truth.desired_distance_m``.
    """

    frames: int
    desired_distance_m: Optional[float]
    desired_distance_source: str
    mean_m: float
    p95_m: float
    final_m: float
    mean_fraction_of_desired: float


@dataclass(frozen=True)
class InFrameOfVisible:
    """Target in frame over the frames in which it was not occluded (see :func:`occluded_mask`).

    Attributes:
        frames: frames counted (truth block, from the tracking start on, target not occluded).
        in_frame_frames: of which the target was in frame (``visible_fraction > 0``).
        occluded_frames: frames left out because the target was occluded.
        ratio: ``in_frame_frames / frames`` (0..1).
    """

    frames: int
    in_frame_frames: int
    occluded_frames: int
    ratio: float


@dataclass(frozen=True)
class LostOutsideOcclusion:
    """Lost episodes (runs of state ``lost``) split by whether an occlusion explains them.

    An episode counts as *after an occlusion* when the target was occluded (:func:`occluded_mask`) in one of
    its frames or in the frames since the last ``following`` frame before it (the coasting that led to it).

    Attributes:
        total: lost episodes.
        after_occlusion: of which after an occlusion.
        outside_occlusion: the others (``total - after_occlusion``).
    """

    total: int
    after_occlusion: int
    outside_occlusion: int


Result = tuple[Optional[Any], Optional[str]]


def _truth_frames_after_start(series: FlightSeries) -> tuple[Optional[np.ndarray], Optional[str]]:
    """Bool mask of the frames with a truth block from the tracking start on, or a reason."""
    if not series.has_truth.any():
        return None, NO_TRUTH
    start = tracking_start_index(series)
    if start is None:
        return None, NOT_STARTED
    mask = series.has_truth.copy()
    mask[:start] = False
    return mask, None


def tracking_accuracy(series: FlightSeries, boxes_xywh: np.ndarray) -> Result:
    """Score ``boxes_xywh`` (N, 4 px; NaN = no box) with :func:`sim_replay.evaluation.ope.evaluate_sequence`.

    Frames scored: a truth box present, from the first frame with an active tracker on. The first scored frame
    is the initialisation frame (OPE convention: counted with the truth box). A frame without a box fails every
    threshold: it is passed to the OPE as an invalid frame under the ``count_as_failure`` policy.
    """
    mask, reason = _truth_frames_after_start(series)
    if mask is None:
        return None, reason
    mask &= np.isfinite(series.truth_box_xywh).all(axis=1)
    if not mask.any():
        return None, "no frame with a truth box after tracking started"
    gt = series.truth_box_xywh[mask]
    pred = boxes_xywh[mask]
    has_box = np.isfinite(pred).all(axis=1) & (pred[:, 2] > 0) & (pred[:, 3] > 0)
    scored = has_box.copy()
    scored[0] = True  # the initialisation frame: OPE replaces its prediction by the truth box
    s = evaluate_sequence(pred, gt, scored, InvalidGTPolicy.COUNT_AS_FAILURE)
    n = int(mask.sum())
    return TrackingAccuracy(frames=n, frames_without_box=int(n - scored.sum()), success_auc=s.auc,
                            precision_20px=s.precision_20px,
                            mean_iou=s.mean_iou * s.num_valid_frames / s.num_frames), None


def in_frame_mask(series: FlightSeries) -> tuple[Optional[np.ndarray], Optional[np.ndarray], Optional[str]]:
    """``(denominator, numerator)`` masks of the target-in-frame ratio, or a reason.

    Denominator: frames with a truth block from the tracking start on; numerator: of those, truth
    ``visible_fraction > 0``.
    """
    mask, reason = _truth_frames_after_start(series)
    if mask is None:
        return None, None, reason
    if not mask.any():
        return None, None, "no frame with a truth block after tracking started"
    with np.errstate(invalid="ignore"):
        visible = mask & (series.truth_visible_fraction > 0)
    return mask, visible, None


def occluded_mask(series: FlightSeries) -> np.ndarray:
    """(N,) bool: the target was occluded, i.e. the truth box is present (its projection reaches the image)
    and either nothing of it is visible (``visible_fraction == 0``), or it lies wholly inside the image (the box
    does not touch the border, so nothing is cut off by the image edge) with ``visible_fraction`` below
    :data:`OCCLUDED_MAX_VISIBLE_FRACTION`. A target cut by the image border is never counted as occluded (its
    small visible fraction may come from leaving the field of view)."""
    w, h = series.image_size_px
    box = series.truth_box_xywh
    with np.errstate(invalid="ignore"):
        has_box = np.isfinite(box).all(axis=1)
        inside = (box[:, 0] > 0) & (box[:, 1] > 0) & (box[:, 0] + box[:, 2] < w) & (box[:, 1] + box[:, 3] < h)
        vis = series.truth_visible_fraction
        hidden = vis <= 0
        mostly_hidden = inside & (vis < OCCLUDED_MAX_VISIBLE_FRACTION)
    return has_box & np.isfinite(vis) & (hidden | mostly_hidden)


def target_in_frame_of_visible(series: FlightSeries) -> Result:
    """Target in frame over the unoccluded frames after tracking started (see :class:`InFrameOfVisible`)."""
    denominator, numerator, reason = in_frame_mask(series)
    if denominator is None:
        return None, reason
    occluded = denominator & occluded_mask(series)
    counted = denominator & ~occluded
    if not counted.any():
        return None, "the target is occluded in every frame after tracking started"
    n, k = int(counted.sum()), int((numerator & counted).sum())
    return InFrameOfVisible(frames=n, in_frame_frames=k, occluded_frames=int(occluded.sum()), ratio=k / n), None


def lost_outside_occlusion(series: FlightSeries) -> Result:
    """Lost episodes with and without an occlusion that explains them (see :class:`LostOutsideOcclusion`)."""
    if not series.has_truth.any():
        return None, NO_TRUTH
    occluded = occluded_mask(series)
    following = series.states == FollowState.FOLLOWING.value
    lost_runs = [(start, stop) for label, start, stop in runs(list(series.states)) if label == FollowState.LOST.value]
    after = 0
    for start, stop in lost_runs:
        before = np.flatnonzero(following[:start])
        lead_in = int(before[-1]) + 1 if before.size else 0
        after += bool(occluded[lead_in:stop].any())
    return LostOutsideOcclusion(total=len(lost_runs), after_occlusion=after,
                                outside_occlusion=len(lost_runs) - after), None


def target_in_frame_ratio(series: FlightSeries) -> Result:
    """Fraction (0..1) of the frames after tracking started in which the target is visible (see
    :func:`in_frame_mask`)."""
    denominator, numerator, reason = in_frame_mask(series)
    if denominator is None:
        return None, reason
    return float(numerator.sum() / denominator.sum()), None


def centring_error(series: FlightSeries) -> Result:
    """Truth box centre to image centre distance over the frames counted as "in frame" by
    :func:`target_in_frame_ratio` that have a truth box."""
    _, numerator, reason = in_frame_mask(series)
    if numerator is None:
        return None, reason
    mask = numerator & np.isfinite(series.truth_box_xywh).all(axis=1)
    if not mask.any():
        return None, "the target is never in frame after tracking started"
    w, h = series.image_size_px
    centres = box_centres_px(series.truth_box_xywh[mask])
    err_px = np.hypot(centres[:, 0] - w / 2.0, centres[:, 1] - h / 2.0)
    frac = err_px / series.image_diagonal_px
    return CentringError(frames=int(mask.sum()), mean_px=mean_or_none(err_px), p50_px=percentile_or_none(err_px, 50),
                         p95_px=percentile_or_none(err_px, 95), mean_fraction=mean_or_none(frac),
                         p50_fraction=percentile_or_none(frac, 50), p95_fraction=percentile_or_none(frac, 95)), None


def _configured_desired_distance_m(header: dict[str, Any]) -> Optional[float]:
    follow = (header.get("control_config") or {}).get("follow")
    value = follow.get("desired_distance_m") if isinstance(follow, dict) else None
    if isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value):
        return float(value)
    return None


def distance_error(series: FlightSeries, header: dict[str, Any]) -> Result:
    """Distance error while following (see :class:`DistanceError`)."""
    if not series.has_truth.any():
        return None, NO_TRUTH
    following = series.states == FollowState.FOLLOWING.value
    mask = following & np.isfinite(series.truth_distance_m)
    if not mask.any():
        return None, "no frame in state following with a truth distance"
    desired = _configured_desired_distance_m(header)
    if desired is not None:
        desired_m, source = np.full(int(mask.sum()), desired), "control_config.follow.desired_distance_m"
    else:
        desired_m, source = series.truth_desired_distance_m[mask], "truth.desired_distance_m"
        if not np.isfinite(desired_m).all():
            return None, ("the header's control_config has no follow.desired_distance_m and some following frames "
                          "lack truth.desired_distance_m")
    err = np.abs(series.truth_distance_m[mask] - desired_m)
    if not (desired_m > 0).all():
        return None, f"the desired distance ({source}) must be positive, got {float(desired_m.min())!r}"
    return DistanceError(frames=int(mask.sum()), desired_distance_m=desired, desired_distance_source=source,
                         mean_m=mean_or_none(err), p95_m=percentile_or_none(err, 95), final_m=float(err[-1]),
                         mean_fraction_of_desired=mean_or_none(err / desired_m)), None
