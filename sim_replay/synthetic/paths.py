"""Scripted ground paths: a polyline of waypoints driven with a speed profile.

World frame: NED metres relative to home (north, east; the ground is ``down = 0``). Time in seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GroundState:
    """Where a path-following object is: ``north_m``, ``east_m``, ``heading_rad`` (clockwise from north),
    ``speed_m_s``."""

    north_m: float
    east_m: float
    heading_rad: float
    speed_m_s: float


class PathMotion:
    """Moves along ``waypoints_ne_m`` (N x 2, metres) with the speed profile ``speed_profile`` (rows of
    ``time_s, speed_m_s``, piecewise linear, held after the last row). Stops at the end of the path; with
    ``loop`` it goes round again."""

    def __init__(self, waypoints_ne_m: np.ndarray, speed_profile: np.ndarray, start_offset_m: float = 0.0,
                 loop: bool = False) -> None:
        wp = np.asarray(waypoints_ne_m, np.float64).reshape(-1, 2)
        if len(wp) < 2:
            raise ValueError("a path needs at least 2 waypoints")
        seg = np.diff(wp, axis=0)
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        if np.any(lengths <= 0):
            raise ValueError("consecutive path waypoints must differ")
        self.waypoints = wp
        self.cum = np.concatenate([[0.0], np.cumsum(lengths)])
        self.length_m = float(self.cum[-1])
        sp = np.asarray(speed_profile, np.float64).reshape(-1, 2)
        if np.any(np.diff(sp[:, 0]) <= 0):
            raise ValueError("speed profile times must increase")
        if np.any(sp[:, 1] < 0):
            raise ValueError("speeds must be >= 0")
        self.profile = sp
        self.start_offset_m = float(start_offset_m)
        self.loop = loop

    def speed(self, t_s: float) -> float:
        """Commanded speed at time ``t_s`` (m/s)."""
        return float(np.interp(t_s, self.profile[:, 0], self.profile[:, 1]))

    def distance(self, t_s: float) -> float:
        """Distance travelled along the path by ``t_s`` (metres): integral of the speed profile."""
        times, speeds = self.profile[:, 0], self.profile[:, 1]
        t = max(0.0, float(t_s))
        knots = np.concatenate([[0.0], times[(times > 0) & (times < t)], [t]])
        v = np.interp(knots, times, speeds)
        return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(knots))) + self.start_offset_m

    def state(self, t_s: float) -> GroundState:
        s = self.distance(t_s)
        if self.loop:
            s = s % self.length_m
        moving = s < self.length_m or self.loop
        s = min(s, self.length_m)
        i = int(np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.cum) - 2))
        frac = (s - self.cum[i]) / (self.cum[i + 1] - self.cum[i])
        p = self.waypoints[i] + frac * (self.waypoints[i + 1] - self.waypoints[i])
        d = self.waypoints[i + 1] - self.waypoints[i]
        heading = math.atan2(d[1], d[0])
        return GroundState(float(p[0]), float(p[1]), heading, self.speed(t_s) if moving else 0.0)
