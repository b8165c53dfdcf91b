"""Command smoothness: yaw-rate zero crossings, RMS jerk of the commanded velocity and yaw rate, and how
often a command sits at its configured limit (saturation).

Commanded velocities are body FRD (m/s), the yaw rate rad/s, as in :class:`control.command.FollowCommand`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from control.command import CommandMode
from sim_replay.report.series import FlightSeries
from sim_replay.report.stats import rms_or_none

#: Yaw rates smaller than this (rad/s) are ignored when counting sign changes.
YAW_RATE_ZERO_BAND_RAD_S = 0.02
#: A command counts as saturated when its magnitude is at least ``limit * (1 - SATURATION_RTOL)``.
SATURATION_RTOL = 1e-6


@dataclass(frozen=True)
class Smoothness:
    """See :func:`smoothness` for the definitions.

    Attributes:
        yaw_rate_zero_crossings: sign changes of the commanded yaw rate (|rate| < 0.02 rad/s ignored).
        yaw_rate_zero_crossings_per_min: the same per minute of record duration (None for a zero duration).
        velocity_jerk_rms_m_s3: RMS norm of the second time derivative of the commanded body velocity, m/s^3.
        yaw_rate_jerk_rms_rad_s3: RMS of the second time derivative of the commanded yaw rate, rad/s^3.
        follow_frames: frames whose command mode is ``follow`` (the saturation denominator).
        saturation_fraction: command name -> fraction of the follow frames at its limit (commands whose limit
            the record's configuration lacks are left out and listed in ``saturation_unavailable``).
        saturation_any_fraction: fraction of the follow frames with at least one command at its limit.
        saturation_unavailable: command name -> why it could not be checked.
    """

    yaw_rate_zero_crossings: int
    yaw_rate_zero_crossings_per_min: Optional[float]
    velocity_jerk_rms_m_s3: Optional[float]
    yaw_rate_jerk_rms_rad_s3: Optional[float]
    follow_frames: int
    saturation_fraction: dict[str, Optional[float]]
    saturation_any_fraction: Optional[float]
    saturation_unavailable: dict[str, str]


def zero_crossings(values: np.ndarray, zero_band: float = YAW_RATE_ZERO_BAND_RAD_S) -> int:
    """Sign changes between consecutive samples with ``|value| >= zero_band`` (smaller ones are skipped)."""
    v = np.asarray(values, dtype=np.float64)
    signs = np.sign(v[np.isfinite(v) & (np.abs(v) >= zero_band)])
    return int(np.count_nonzero(signs[1:] != signs[:-1]))


def second_derivative(t_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Second time derivative of ``values`` ((N,) or (N, k)) sampled at ``t_s`` (s), by divided differences.

    Frames repeating the previous timestamp are dropped. With a constant step ``dt`` this is
    ``(v[i+2] - 2 v[i+1] + v[i]) / dt**2``; returns ``N - 2`` rows (empty for fewer than 3 samples).
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    keep = np.concatenate([[True], np.diff(t) > 0]) if t.size else np.zeros(0, bool)
    t, v = t[keep], v[keep]
    if t.size < 3:
        return v[:0]
    dt = np.diff(t)
    rate = np.diff(v, axis=0) / (dt if v.ndim == 1 else dt[:, None])
    mid_dt = (dt[1:] + dt[:-1]) / 2.0
    return np.diff(rate, axis=0) / (mid_dt if v.ndim == 1 else mid_dt[:, None])


def _limit(limits: dict[str, Any], key: str) -> Optional[float]:
    value = limits.get(key)
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return None


def _saturation_masks(series: FlightSeries, limits: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Per command name, a (N,) bool mask of the frames at its limit; and the commands without a limit."""
    c = series.command
    rate_mode, angle_mode = series.gimbal_mode == "rate", series.gimbal_mode == "angle"

    def at(magnitude: np.ndarray, limit: float) -> np.ndarray:
        return magnitude >= limit * (1.0 - SATURATION_RTOL)

    checks = {
        "horizontal_speed": ("max_horizontal_speed_m_s", 1.0,
                             lambda lim: at(np.hypot(c["vx_body_m_s"], c["vy_body_m_s"]), lim)),
        "vertical_speed": ("max_vertical_speed_m_s", 1.0, lambda lim: at(np.abs(c["vz_body_m_s"]), lim)),
        "yaw_rate": ("max_yaw_rate_deg_s", math.pi / 180.0, lambda lim: at(np.abs(c["yaw_rate_rad_s"]), lim)),
        "gimbal_pitch_rate": ("gimbal_max_rate_deg_s", math.pi / 180.0,
                              lambda lim: rate_mode & at(np.abs(c["gimbal_pitch_rate_rad_s"]), lim)),
        "gimbal_yaw_rate": ("gimbal_max_rate_deg_s", math.pi / 180.0,
                            lambda lim: rate_mode & at(np.abs(c["gimbal_yaw_rate_rad_s"]), lim)),
    }
    masks: dict[str, np.ndarray] = {}
    missing: dict[str, str] = {}
    for name, (key, scale, check) in checks.items():
        lim = _limit(limits, key)
        if lim is None or lim <= 0:
            missing[name] = f"control_config.limits.{key} missing or not a positive number"
            continue
        masks[name] = check(lim * scale)
    for axis in ("pitch", "yaw"):
        name = f"gimbal_{axis}_angle"
        lo, hi = _limit(limits, f"gimbal_{axis}_min_deg"), _limit(limits, f"gimbal_{axis}_max_deg")
        if lo is None or hi is None:
            missing[name] = f"control_config.limits.gimbal_{axis}_min_deg / _max_deg missing"
            continue
        angle = c[f"gimbal_{axis}_rad"]
        tol = SATURATION_RTOL * max(abs(lo), abs(hi), 1.0) * math.pi / 180.0
        masks[name] = angle_mode & ((angle <= math.radians(lo) + tol) | (angle >= math.radians(hi) - tol))
    return masks, missing


def smoothness(series: FlightSeries, control_config: dict[str, Any]) -> Smoothness:
    """Smoothness metrics over all frames of the record.

    * zero crossings of ``yaw_rate_rad_s`` (:func:`zero_crossings`), per minute of ``t_s[-1] - t_s[0]``;
    * RMS jerk: ``sqrt(mean(|d^2 v/dt^2|^2))`` of the commanded body velocity ``(vx, vy, vz)`` and of the yaw
      rate (:func:`second_derivative`);
    * saturation over the frames in command mode ``follow``: horizontal speed ``hypot(vx, vy)`` at
      ``limits.max_horizontal_speed_m_s``, ``|vz|`` at ``max_vertical_speed_m_s``, ``|yaw rate|`` at
      ``max_yaw_rate_deg_s``, gimbal rates (rate mode) at ``gimbal_max_rate_deg_s``, gimbal angles (angle mode)
      at ``gimbal_*_min_deg`` / ``gimbal_*_max_deg``.
    """
    c = series.command
    duration_s = float(series.t_s[-1] - series.t_s[0])
    crossings = zero_crossings(c["yaw_rate_rad_s"])
    velocity = np.stack([c["vx_body_m_s"], c["vy_body_m_s"], c["vz_body_m_s"]], axis=1)
    jerk = second_derivative(series.t_s, velocity)
    yaw_jerk = second_derivative(series.t_s, c["yaw_rate_rad_s"])
    limits = control_config.get("limits") if isinstance(control_config.get("limits"), dict) else {}
    masks, missing = _saturation_masks(series, limits)
    follow = series.command_mode == CommandMode.FOLLOW.value
    n_follow = int(follow.sum())
    fractions = {name: (float((m & follow).sum() / n_follow) if n_follow else None) for name, m in masks.items()}
    any_mask = np.zeros(series.num_frames, bool)
    for m in masks.values():
        any_mask |= m
    return Smoothness(
        yaw_rate_zero_crossings=crossings,
        yaw_rate_zero_crossings_per_min=crossings / (duration_s / 60.0) if duration_s > 0 else None,
        velocity_jerk_rms_m_s3=rms_or_none(np.linalg.norm(jerk, axis=1)) if jerk.size else None,
        yaw_rate_jerk_rms_rad_s3=rms_or_none(yaw_jerk),
        follow_frames=n_follow,
        saturation_fraction=fractions,
        saturation_any_fraction=float((any_mask & follow).sum() / n_follow) if n_follow and masks else None,
        saturation_unavailable=missing,
    )
