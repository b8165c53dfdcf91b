"""Report plots as PNG (matplotlib, "Agg" backend: no display needed).

* ``trajectory.png``: top-down view, north up: x = east (m), y = north (m), equal aspect; start (circle) and
  end (square) markers. In a simulation the true vehicle and target paths (``truth.vehicle_ne_m``,
  ``truth.target_ne_m``: both in the simulation's world frame); in a real flight the vehicle path from telemetry
  (NED relative to home).
* ``errors_setpoints.png``: over time (s from the first frame): image-space error (px), commanded body
  velocities vx/vy/vz (m/s, FRD: vz positive down), yaw rate (deg/s) and gimbal commands (rates deg/s; angle
  setpoints deg on the right axis).
* ``score_state.png``: tracker score (0..1) over time with the follow state as a coloured band and step line.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from common.errors import UserError  # noqa: E402
from control.state_machine import FollowState  # noqa: E402
from sim_replay.report.series import FlightSeries, box_centres_px  # noqa: E402
from sim_replay.report.stats import runs  # noqa: E402

TRAJECTORY_PNG = "trajectory.png"
ERRORS_SETPOINTS_PNG = "errors_setpoints.png"
SCORE_STATE_PNG = "score_state.png"

#: Colour of each follow state in the state band.
STATE_COLOURS: dict[str, str] = {
    FollowState.IDLE.value: "#bdbdbd",
    FollowState.ACQUIRING.value: "#fdd835",
    FollowState.FOLLOWING.value: "#43a047",
    FollowState.COASTING.value: "#fb8c00",
    FollowState.LOST.value: "#e53935",
    FollowState.ABORTED.value: "#6a1b9a",
}
_STATE_ORDER = [s.value for s in FollowState]


def _save(fig: Any, path: Path) -> Path:
    try:
        fig.tight_layout()
        fig.savefig(path)
    except OSError as exc:
        raise UserError(f"cannot write plot {path}: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return path


def _path_with_markers(ax: Any, east_m: np.ndarray, north_m: np.ndarray, label: str, colour: str) -> None:
    ok = np.isfinite(east_m) & np.isfinite(north_m)
    if not ok.any():
        return
    e, n = east_m[ok], north_m[ok]
    ax.plot(e, n, color=colour, linewidth=1.8, label=label)
    ax.plot(e[0], n[0], "o", color=colour, markersize=8, markeredgecolor="black", label=f"{label} start")
    ax.plot(e[-1], n[-1], "s", color=colour, markersize=8, markeredgecolor="black", label=f"{label} end")


def plot_trajectory(series: FlightSeries, path: Path) -> Path:
    """Top-down trajectories (x = east, y = north, metres, equal aspect) of the vehicle and the true target.

    Truth and telemetry positions have different origins, so a simulation plots the truth of both."""
    fig, ax = plt.subplots(figsize=(7, 7), dpi=100)
    if series.has_truth.any():
        # truth positions share the simulation's world frame; telemetry is relative to home (another origin)
        vehicle, label, frame = series.truth_vehicle_ne_m, "vehicle (truth)", "simulation world frame"
    else:
        vehicle, label, frame = series.vehicle_ne_m, "vehicle (telemetry)", "NED relative to home"
    _path_with_markers(ax, vehicle[:, 1], vehicle[:, 0], label, "#1e88e5")
    _path_with_markers(ax, series.truth_target_ne_m[:, 1], series.truth_target_ne_m[:, 0], "target (truth)",
                       "#e53935")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="east (m)", ylabel="north (m)", title=f"Top-down trajectories (north up, {frame})")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def _image_error_panel(ax: Any, series: FlightSeries, t: np.ndarray) -> None:
    w, h = series.image_size_px
    centre = np.array([w / 2.0, h / 2.0])
    filtered = box_centres_px(series.filtered_box_xywh) - centre
    ax.plot(t, filtered[:, 0], color="#1e88e5", label="filtered box centre - image centre, x (px, right +)")
    ax.plot(t, filtered[:, 1], color="#8e24aa", label="filtered box centre - image centre, y (px, down +)")
    if series.has_truth.any():
        truth = box_centres_px(series.truth_box_xywh)
        ax.plot(t, np.hypot(*(truth - centre).T), color="black", linestyle="--",
                label="centring error |truth centre - image centre| (px)")
        tracked = box_centres_px(series.tracker_box_xywh)
        ax.plot(t, np.hypot(*(tracked - truth).T), color="#e53935", linestyle=":",
                label="tracker centre error vs truth (px)")
    ax.axhline(0.0, color="grey", linewidth=0.8)
    ax.set_ylabel("image error (px)")
    ax.legend(loc="upper right", fontsize=7)


def plot_errors_setpoints(series: FlightSeries, path: Path) -> Path:
    """Image-space error (px) and the setpoints (velocities, yaw rate, gimbal) over time."""
    t = series.t_s - series.t_s[0]
    c = series.command
    fig, axes = plt.subplots(4, 1, figsize=(10, 11), dpi=100, sharex=True)
    _image_error_panel(axes[0], series, t)
    for key, label in (("vx_body_m_s", "vx forward"), ("vy_body_m_s", "vy right"), ("vz_body_m_s", "vz down")):
        axes[1].plot(t, c[key], label=label)
    axes[1].set_ylabel("body velocity (m/s)")
    axes[1].legend(loc="upper right", fontsize=7)
    axes[2].plot(t, np.degrees(c["yaw_rate_rad_s"]), color="#00897b", label="yaw rate (+ = turn right)")
    axes[2].set_ylabel("yaw rate (deg/s)")
    axes[2].legend(loc="upper right", fontsize=7)
    rate_mode, angle_mode = series.gimbal_mode == "rate", series.gimbal_mode == "angle"
    gimbal = axes[3]
    gimbal.plot(t, np.where(rate_mode, np.degrees(c["gimbal_pitch_rate_rad_s"]), np.nan), label="pitch rate (+ up)")
    gimbal.plot(t, np.where(rate_mode, np.degrees(c["gimbal_yaw_rate_rad_s"]), np.nan), label="yaw rate (+ right)")
    gimbal.set_ylabel("gimbal rate (deg/s)")
    handles, labels = gimbal.get_legend_handles_labels()
    if angle_mode.any():
        angles = gimbal.twinx()
        angles.plot(t, np.where(angle_mode, np.degrees(c["gimbal_pitch_rad"]), np.nan), "--", color="#6d4c41",
                    label="pitch angle setpoint (deg)")
        angles.plot(t, np.where(angle_mode, np.degrees(c["gimbal_yaw_rad"]), np.nan), "--", color="#546e7a",
                    label="yaw angle setpoint (deg)")
        angles.set_ylabel("gimbal angle setpoint (deg)")
        more_handles, more_labels = angles.get_legend_handles_labels()
        handles, labels = handles + more_handles, labels + more_labels
    gimbal.legend(handles, labels, loc="upper right", fontsize=7)
    gimbal.set_xlabel("time since first frame (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title("Image-space error and setpoints")
    return _save(fig, path)


def plot_score_state(series: FlightSeries, path: Path) -> Path:
    """Tracker score over time, the follow state as a coloured background band and as a step line."""
    t = series.t_s - series.t_s[0]
    fig, (ax_score, ax_state) = plt.subplots(2, 1, figsize=(10, 6), dpi=100, sharex=True,
                                             gridspec_kw={"height_ratios": [2, 1]})
    end = t[-1] + (float(np.median(np.diff(t))) if t.size > 1 else 1.0)
    bounds = np.append(t, end)
    seen: set[str] = set()
    for state, start, stop in runs(list(series.states)):
        for ax in (ax_score, ax_state):
            ax.axvspan(bounds[start], bounds[stop], color=STATE_COLOURS[state], alpha=0.25, linewidth=0,
                       label=state if ax is ax_state and state not in seen else None)
        seen.add(state)
    ax_score.plot(t, series.score, color="black", linewidth=1.2, label="tracker score")
    ax_score.set(ylabel="tracker score (0..1)", ylim=(-0.02, 1.02), title="Tracker score and follow state")
    ax_score.legend(loc="lower left", fontsize=8)
    level = np.array([_STATE_ORDER.index(s) for s in series.states])
    ax_state.step(np.append(t, end), np.append(level, level[-1]), where="post", color="black", linewidth=1.2)
    ax_state.set_yticks(range(len(_STATE_ORDER)), _STATE_ORDER)
    ax_state.set(ylim=(-0.5, len(_STATE_ORDER) - 0.5), xlabel="time since first frame (s)", ylabel="follow state")
    ax_state.legend(loc="upper right", fontsize=7, ncol=min(len(seen), 6))
    for ax in (ax_score, ax_state):
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


def write_plots(series: FlightSeries, out_dir: Path) -> list[Path]:
    """Write the three report PNGs into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    with np.errstate(invalid="ignore"):
        return [plot_trajectory(series, out_dir / TRAJECTORY_PNG),
                plot_errors_setpoints(series, out_dir / ERRORS_SETPOINTS_PNG),
                plot_score_state(series, out_dir / SCORE_STATE_PNG)]


__all__ = ["ERRORS_SETPOINTS_PNG", "SCORE_STATE_PNG", "STATE_COLOURS", "TRAJECTORY_PNG", "write_plots",
           "plot_errors_setpoints", "plot_score_state", "plot_trajectory"]
