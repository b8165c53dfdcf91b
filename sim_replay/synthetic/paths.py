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
    ``loop`` it goes round again.

    ``turn_radius_m`` rounds every corner into a circular arc of that radius tangent to both legs (a car cannot
    turn its heading by 90 deg within a frame; at 6 m/s a 10 m radius is 3.6 m/s^2 of lateral acceleration). The
    arc is shrunk where a leg is too short for it (the tangent points stay within each leg's half); 0 keeps
    sharp corners (the heading jumps at each waypoint)."""

    def __init__(self, waypoints_ne_m: np.ndarray, speed_profile: np.ndarray, start_offset_m: float = 0.0,
                 loop: bool = False, turn_radius_m: float = 0.0) -> None:
        wp = np.asarray(waypoints_ne_m, np.float64).reshape(-1, 2)
        if len(wp) < 2:
            raise ValueError("a path needs at least 2 waypoints")
        seg = np.diff(wp, axis=0)
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        if np.any(lengths <= 0):
            raise ValueError("consecutive path waypoints must differ")
        if not turn_radius_m >= 0:
            raise ValueError(f"turn radius must be >= 0 m, got {turn_radius_m}")
        self.waypoints = wp
        self._pieces = _pieces(wp, float(turn_radius_m))
        self.cum = np.concatenate([[0.0], np.cumsum([p.length_m for p in self._pieces])])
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

    def polyline(self, step_m: float = 1.0) -> np.ndarray:
        """The path as (north, east) points (M x 2, metres): every leg's ends and the arcs sampled every
        ``step_m`` metres or finer (the road drawn under the path follows its rounded corners)."""
        points = []
        for piece in self._pieces:
            n = 1 if piece.turn == 0 else max(2, int(math.ceil(piece.length_m / step_m)))
            points.extend(piece.at(piece.length_m * k / n)[:2] for k in range(n))
        last = self._pieces[-1]
        points.append(last.at(last.length_m)[:2])
        return np.array(points, np.float64)

    def state(self, t_s: float) -> GroundState:
        s = self.distance(t_s)
        if self.loop:
            s = s % self.length_m
        moving = s < self.length_m or self.loop
        s = min(s, self.length_m)
        i = int(np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.cum) - 2))
        north, east, heading = self._pieces[i].at(s - self.cum[i])
        return GroundState(north, east, heading, self.speed(t_s) if moving else 0.0)


@dataclass(frozen=True)
class _Piece:
    """A straight leg (``turn == 0``) from ``start`` along the unit ``direction``, or an arc of ``radius_m``
    turning ``turn`` (+1: clockwise seen from above, towards east from north; -1: anticlockwise) from ``start``
    with initial ``direction``; both in (north, east) metres."""

    start: tuple[float, float]
    direction: tuple[float, float]
    length_m: float
    radius_m: float = 0.0
    turn: int = 0

    def at(self, s_m: float) -> tuple[float, float, float]:
        """(north, east, heading clockwise from north) after ``s_m`` metres along the piece."""
        (n0, e0), (dn, de) = self.start, self.direction
        if self.turn == 0:
            return n0 + s_m * dn, e0 + s_m * de, math.atan2(de, dn)
        phi = self.turn * s_m / self.radius_m  # heading change so far, clockwise positive
        # the centre lies to the right of the direction for a clockwise turn: right of (dn, de) is (-de, dn)
        cn, ce = n0 - self.turn * self.radius_m * de, e0 + self.turn * self.radius_m * dn
        c, sn = math.cos(phi), math.sin(phi)
        hn, he = dn * c - de * sn, dn * sn + de * c  # direction rotated clockwise by phi
        return cn + self.turn * self.radius_m * he, ce - self.turn * self.radius_m * hn, math.atan2(he, hn)


def _pieces(wp: np.ndarray, radius_m: float) -> list[_Piece]:
    """Legs and corner arcs of the polyline ``wp`` with corners rounded to ``radius_m`` (see :class:`PathMotion`)."""
    dirs = [(b - a) / float(np.hypot(*(b - a))) for a, b in zip(wp[:-1], wp[1:])]
    legs = [float(np.hypot(*(b - a))) for a, b in zip(wp[:-1], wp[1:])]
    cut_in = [0.0] * len(legs)  # length taken off each leg's start / end by the arcs
    cut_out = [0.0] * len(legs)
    arcs: list[_Piece | None] = []
    for k in range(1, len(wp) - 1):
        u, w = dirs[k - 1], dirs[k]
        cross = float(u[0] * w[1] - u[1] * w[0])  # > 0: the heading turns clockwise (north towards east)
        angle = math.atan2(abs(cross), float(np.dot(u, w)))
        if radius_m <= 0.0 or angle < 1e-6 or angle > math.pi - 1e-6:  # straight on, or a U-turn in place
            arcs.append(None)
            continue
        tangent = min(radius_m * math.tan(angle / 2.0), legs[k - 1] / 2.0, legs[k] / 2.0)
        r = tangent / math.tan(angle / 2.0)
        cut_out[k - 1], cut_in[k] = tangent, tangent
        a = wp[k] - tangent * u
        arcs.append(_Piece((float(a[0]), float(a[1])), (float(u[0]), float(u[1])), r * angle, r,
                           1 if cross > 0 else -1))
    pieces: list[_Piece] = []
    for k, (d, leg) in enumerate(zip(dirs, legs)):
        s0 = wp[k] + cut_in[k] * d
        pieces.append(_Piece((float(s0[0]), float(s0[1])), (float(d[0]), float(d[1])), leg - cut_in[k] - cut_out[k]))
        if k < len(arcs) and arcs[k] is not None:
            pieces.append(arcs[k])
    return [p for p in pieces if p.length_m > 0.0] or pieces[:1]
