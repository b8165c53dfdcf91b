"""Follow-quality metrics of issue 16 that need the simulation's ground truth: command smoothness while the
vehicle follows a *steady* target, gimbal-rate noise, re-acquisition after occlusions and the engagement
transient.

Definitions (times in seconds of capture time, velocities body FRD m/s, rates rad/s unless the name says deg):

* **steady following** frames: state ``following``, at least :data:`SETTLE_AFTER_ENGAGE_S` after the latest
  engagement (``acquiring -> following``), and the true target's ground acceleration (finite differences of
  ``truth.target_ne_m``, averaged over :data:`SMOOTHING_WINDOW_S`) below :data:`STEADY_MAX_ACCEL_M_S2`
  (this also excludes turns: a turn is a centripetal acceleration).
* **velocity jerk RMS (steady)**: RMS norm of the second time derivative of the commanded body velocity
  (:func:`sim_replay.report.smoothness.second_derivative`) over the steady frames, m/s^3.
* **gimbal-rate noise RMS (steady)**: commanded gimbal pitch and yaw rates minus their centred moving mean over
  :data:`SMOOTHING_WINDOW_S`, RMS of the norm over the steady frames, deg/s (what a steady target does not
  need: chatter from pixel noise).
* **re-acquisition after occlusion**: every occlusion (a run of occluded frames, see
  :func:`sim_replay.report.truth_metrics.occluded_mask`, of at least :data:`MIN_OCCLUSION_S`, after tracking
  started) is re-acquired when the state is ``following`` at some frame within :data:`REACQUIRE_WITHIN_S`
  after the occlusion ends.
* **engagement transient**: during the first :data:`ENGAGE_WINDOW_S` after every engagement, the frames whose
  commanded forward speed opposes the needed one: needed closing speed ``v_target . u + (d - d_follow) /
  NEEDED_TIME_CONSTANT_S`` (``u`` the horizontal unit vector vehicle -> target, ``d`` the true distance), both it
  and the command larger than :data:`AGAINST_MIN_SPEED_M_S` in magnitude and of opposite sign.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from control.state_machine import FollowState
from sim_replay.report.series import FlightSeries, tracking_start_index
from sim_replay.report.smoothness import second_derivative
from sim_replay.report.stats import rms_or_none, runs
from sim_replay.report.truth_metrics import NO_TRUTH, occluded_mask

#: Frames this soon after an engagement are not "steady following" (s): the soft start and the pull-in.
SETTLE_AFTER_ENGAGE_S = 3.0
#: Target ground acceleration below which the target counts as steady (m/s^2).
STEADY_MAX_ACCEL_M_S2 = 0.3
#: Window of the moving means (target velocity, gimbal rate), s.
SMOOTHING_WINDOW_S = 1.0
#: Occlusions shorter than this are ignored (s).
MIN_OCCLUSION_S = 0.3
#: An occlusion counts as re-acquired when the state is following within this time after it ends (s).
REACQUIRE_WITHIN_S = 3.0
#: Window after an engagement checked for setpoints against the needed motion (s).
ENGAGE_WINDOW_S = 3.0
#: Time constant turning a distance error into a needed closing speed (s).
NEEDED_TIME_CONSTANT_S = 2.0
#: Speeds below this (m/s) are neither "needed" nor "against".
AGAINST_MIN_SPEED_M_S = 0.2

_ENGAGE = (FollowState.ACQUIRING.value, FollowState.FOLLOWING.value)


@dataclass(frozen=True)
class FollowQuality:
    """See the module doc for the definitions.

    Attributes:
        steady_frames: frames counted as steady following.
        velocity_jerk_rms_steady_m_s3: RMS commanded-velocity jerk over them, m/s^3 (None without steady frames).
        gimbal_rate_noise_rms_deg_s: RMS gimbal-rate noise over them, deg/s (None without steady frames).
        occlusions: occlusions after the tracking start.
        occlusions_reacquired: of which re-acquired.
        engagements: engagements (``acquiring -> following``).
        engage_against_frames: frames of the engagement windows commanding against the needed motion.
        engage_worst_against_m_s: largest such opposing forward speed, m/s (0 when none).
    """

    steady_frames: int
    velocity_jerk_rms_steady_m_s3: Optional[float]
    gimbal_rate_noise_rms_deg_s: Optional[float]
    occlusions: int
    occlusions_reacquired: int
    engagements: int
    engage_against_frames: int
    engage_worst_against_m_s: float


def _moving_mean(t_s: np.ndarray, values: np.ndarray, window_s: float) -> np.ndarray:
    """Centred moving mean over ``window_s`` of (N,) or (N, k) ``values`` (NaN entries ignored)."""
    v = np.asarray(values, dtype=np.float64)
    flat = v.reshape(v.shape[0], -1)
    out = np.full_like(flat, np.nan)
    lo = np.searchsorted(t_s, t_s - window_s / 2.0, side="left")
    hi = np.searchsorted(t_s, t_s + window_s / 2.0, side="right")
    ok = np.isfinite(flat)
    csum = np.vstack([np.zeros((1, flat.shape[1])), np.cumsum(np.where(ok, flat, 0.0), axis=0)])
    ccount = np.vstack([np.zeros((1, flat.shape[1])), np.cumsum(ok, axis=0)])
    total, count = csum[hi] - csum[lo], ccount[hi] - ccount[lo]
    np.divide(total, count, out=out, where=count > 0)
    return out.reshape(v.shape)


def _derivative(t_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Time derivative of (N, k) ``values`` by ``np.gradient`` (NaN where the time steps do not advance)."""
    if t_s.size < 2:
        return np.full_like(values, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.gradient(values, t_s, axis=0)


def engagement_indices(series: FlightSeries) -> list[int]:
    """Frames at which follow engaged (a recorded ``acquiring -> following`` transition)."""
    return [i for i, tr in enumerate(series.transitions) if _ENGAGE in tr]


def steady_following_mask(series: FlightSeries) -> np.ndarray:
    """(N,) bool: steady-following frames (see the module doc)."""
    t = series.t_s
    following = series.states == FollowState.FOLLOWING.value
    since = np.full(t.shape, -np.inf)
    for i in engagement_indices(series):
        since[i:] = t[i]
    settled = (t - since) >= SETTLE_AFTER_ENGAGE_S
    velocity = _moving_mean(t, _derivative(t, series.truth_target_ne_m), SMOOTHING_WINDOW_S)
    accel = _moving_mean(t, _derivative(t, velocity), SMOOTHING_WINDOW_S)
    with np.errstate(invalid="ignore"):
        steady_target = np.linalg.norm(accel, axis=1) < STEADY_MAX_ACCEL_M_S2
    return following & settled & steady_target


def _jerk_steady(series: FlightSeries, steady: np.ndarray) -> Optional[float]:
    c = series.command
    t = series.t_s
    velocity = np.stack([c["vx_body_m_s"], c["vy_body_m_s"], c["vz_body_m_s"]], axis=1)
    keep = np.concatenate([[True], np.diff(t) > 0]) if t.size else np.zeros(0, bool)
    jerk = second_derivative(t, velocity)
    if not jerk.size:
        return None
    centre = np.flatnonzero(keep)[1:-1]  # the kept frame each second difference is centred on
    rows = steady[centre]
    return rms_or_none(np.linalg.norm(jerk[rows], axis=1)) if rows.any() else None


def _gimbal_noise(series: FlightSeries, steady: np.ndarray) -> Optional[float]:
    c = series.command
    rates = np.stack([c["gimbal_pitch_rate_rad_s"], c["gimbal_yaw_rate_rad_s"]], axis=1)
    noise = rates - _moving_mean(series.t_s, rates, SMOOTHING_WINDOW_S)
    if not steady.any():
        return None
    value = rms_or_none(np.linalg.norm(noise[steady], axis=1))
    return None if value is None else math.degrees(value)


def _occlusions(series: FlightSeries) -> tuple[int, int]:
    start = tracking_start_index(series)
    if start is None:
        return 0, 0
    occluded = occluded_mask(series)
    occluded[:start] = False
    t = series.t_s
    following = series.states == FollowState.FOLLOWING.value
    found = reacquired = 0
    for label, a, b in runs(["o" if x else "-" for x in occluded]):
        if label != "o":
            continue
        end_t = t[b - 1] if b - 1 < t.size else t[-1]
        if end_t - t[a] < MIN_OCCLUSION_S or b >= t.size:
            continue  # too short, or the record ends inside it
        found += 1
        window = (t >= t[b]) & (t <= t[b] + REACQUIRE_WITHIN_S)
        reacquired += bool((following & window).any())
    return found, reacquired


def _engagement(series: FlightSeries) -> tuple[int, int, float]:
    t = series.t_s
    engaged = engagement_indices(series)
    target_v = _moving_mean(t, _derivative(t, series.truth_target_ne_m), SMOOTHING_WINDOW_S)
    line = series.truth_target_ne_m - series.truth_vehicle_ne_m
    with np.errstate(invalid="ignore", divide="ignore"):
        u = line / np.linalg.norm(line, axis=1, keepdims=True)
        needed = (np.sum(target_v * u, axis=1)
                  + (series.truth_distance_m - series.truth_desired_distance_m) / NEEDED_TIME_CONSTANT_S)
    vx = series.command["vx_body_m_s"]
    window = np.zeros(t.shape, bool)
    for i in engaged:
        window |= (t >= t[i]) & (t < t[i] + ENGAGE_WINDOW_S)
    with np.errstate(invalid="ignore"):
        against = (window & (np.abs(needed) > AGAINST_MIN_SPEED_M_S) & (np.abs(vx) > AGAINST_MIN_SPEED_M_S)
                   & (np.sign(needed) != np.sign(vx)))
    worst = float(np.max(np.abs(vx[against]))) if against.any() else 0.0
    return len(engaged), int(against.sum()), worst


def follow_quality(series: FlightSeries) -> tuple[Optional[FollowQuality], Optional[str]]:
    """The follow-quality metrics of ``series``, or ``(None, reason)`` without ground truth."""
    if not series.has_truth.any():
        return None, NO_TRUTH
    steady = steady_following_mask(series)
    occlusions, reacquired = _occlusions(series)
    engagements, against, worst = _engagement(series)
    return FollowQuality(steady_frames=int(steady.sum()), velocity_jerk_rms_steady_m_s3=_jerk_steady(series, steady),
                         gimbal_rate_noise_rms_deg_s=_gimbal_noise(series, steady), occlusions=occlusions,
                         occlusions_reacquired=reacquired, engagements=engagements, engage_against_frames=against,
                         engage_worst_against_m_s=worst), None
