"""Open-loop renders of a scenario: a scripted camera follows the target (with lag and wobble), giving video
sequences with exact ground truth for benchmarks and training. The closed-loop flight (camera driven by a
vehicle's MAVLink telemetry) is in the replay loop instead.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Iterator, Optional

import numpy as np

from sim_replay.synthetic.camera import CameraPose, RenderedFrame, SyntheticCamera
from sim_replay.synthetic.scenario import Scenario


@dataclass(frozen=True)
class ScriptedFollow:
    """Scripted camera motion: the vehicle trails the target by the scenario's follow distance, with a first
    order lag ``lag_s`` (s) on the target's position, a random position wobble ``wobble_m`` (m) and aim error
    ``aim_wobble_rad`` (rad)."""

    lag_s: float = 1.2
    wobble_m: float = 0.8
    aim_wobble_rad: float = 0.03


def _smooth_noise(rng: np.random.Generator, n: int, dt: float, tau_s: float) -> np.ndarray:
    """Unit-variance first-order (Ornstein-Uhlenbeck) noise sampled every ``dt`` seconds."""
    a = math.exp(-dt / tau_s)
    out = np.zeros(n)
    x = rng.normal()
    for i in range(n):
        x = a * x + math.sqrt(1 - a * a) * rng.normal()
        out[i] = x
    return out


def scripted_poses(scenario: Scenario, times_s: np.ndarray, follow: ScriptedFollow = ScriptedFollow(),
                   seed: Optional[int] = None) -> list[CameraPose]:
    """Camera poses at ``times_s`` for the scripted follower of :func:`render_sequence`."""
    cam_rng = np.random.default_rng((scenario.seed if seed is None else seed) + 4000)
    tgt = scenario.target
    motion = tgt.path_motion()
    v = scenario.vehicle
    n = len(times_s)
    dt = float(times_s[1] - times_s[0]) if n > 1 else 1.0 / scenario.camera.fps
    wob = [_smooth_noise(cam_rng, n, dt, 2.0) for _ in range(4)]
    st0 = motion.state(0.0)
    lag_n, lag_e = st0.north_m, st0.east_m
    heading = st0.heading_rad
    hover_pos = None
    poses = []
    a = 1 - math.exp(-dt / follow.lag_s)
    for i, t in enumerate(times_s):
        st = motion.state(float(t))
        lag_n += a * (st.north_m - lag_n)
        lag_e += a * (st.east_m - lag_e)
        dn, de = st.north_m - lag_n, st.east_m - lag_e
        if math.hypot(dn, de) > 0.5:
            heading = math.atan2(de, dn)
        if v.start_north_m is not None and i == 0:
            cn, ce = v.start_north_m, v.start_east_m if v.start_east_m is not None else 0.0
        else:
            cn = lag_n - v.follow_distance_m * math.cos(heading) + follow.wobble_m * wob[0][i]
            ce = lag_e - v.follow_distance_m * math.sin(heading) + follow.wobble_m * wob[1][i]
        if v.scripted_hover_after_s is not None and t >= v.scripted_hover_after_s:
            if hover_pos is None:
                hover_pos = (cn, ce, heading)
            cn, ce, _ = hover_pos
        h = v.height_m + 0.3 * follow.wobble_m * wob[2][i]
        rel_n, rel_e = st.north_m - cn, st.east_m - ce
        horiz = max(math.hypot(rel_n, rel_e), 0.5)
        yaw = math.atan2(rel_e, rel_n) + follow.aim_wobble_rad * wob[3][i]
        pitch = -math.atan2(h, horiz) + follow.aim_wobble_rad * wob[2][i]
        if hover_pos is not None:
            yaw = hover_pos[2]
            pitch = math.radians(v.gimbal_pitch_deg)
        poses.append(CameraPose(cn, ce, h, yaw, max(-math.pi / 2, min(0.0, pitch))))
    # Angular rates for motion blur.
    out = []
    for i, p in enumerate(poses):
        j = max(i - 1, 0)
        yr = (p.yaw_rad - poses[j].yaw_rad) / dt if i else 0.0
        pr = (p.gimbal_pitch_rad - poses[j].gimbal_pitch_rad) / dt if i else 0.0
        out.append(dataclasses.replace(p, yaw_rate_rad_s=yr, pitch_rate_rad_s=pr))
    return out


#: A frame whose target is less than this fraction visible has no ground-truth box (absent).
MIN_VISIBLE_FRACTION = 0.1


@dataclass
class RenderedSequence:
    """A rendered open-loop sequence: RGB ``frames``, ``gt_boxes`` (N, 4) pixels with NaN rows where the
    target is not visible, per-frame ``visible_fraction``, ``in_frame_fraction`` and ``occluded_fraction``
    (0..1), whether a distractor was in view in any frame (``distractor_seen``), ``fps``."""

    name: str
    frames: list[np.ndarray]
    gt_boxes: np.ndarray
    visible_fraction: np.ndarray
    in_frame_fraction: np.ndarray
    occluded_fraction: np.ndarray
    distractor_seen: bool
    fps: float


def iter_open_loop(scenario: Scenario, num_frames: Optional[int] = None, seed: Optional[int] = None,
                   effects: bool = True, follow: ScriptedFollow = ScriptedFollow(),
                   camera: Optional[SyntheticCamera] = None, stride: int = 1) -> Iterator[RenderedFrame]:
    """Render the scenario frame by frame with the scripted follower (``seed`` varies the wobble); with
    ``stride`` > 1 only every ``stride``-th frame is rendered (the motion is still simulated at full rate)."""
    fps = scenario.camera.fps
    n = num_frames if num_frames is not None else int(scenario.duration_s * fps)
    times = np.arange(n) / fps
    cam = camera or SyntheticCamera(scenario)
    for i, (t, pose) in enumerate(zip(times, scripted_poses(scenario, times, follow, seed))):
        if i % stride == 0:
            yield cam.render(float(t), pose, effects=effects)


def render_sequence(scenario: Scenario, num_frames: Optional[int] = None, seed: Optional[int] = None,
                    min_visible: float = MIN_VISIBLE_FRACTION, effects: bool = True, stride: int = 1) -> RenderedSequence:
    """Render a whole open-loop sequence in memory (every ``stride``-th of ``num_frames`` frames). Frames whose
    target is less than ``min_visible`` visible get a NaN ground-truth row (absent)."""
    frames, boxes, vis, in_frame, occ, distractor_seen = [], [], [], [], [], False
    for f in iter_open_loop(scenario, num_frames, seed, effects, stride=stride):
        frames.append(f.image)
        tb = f.target
        boxes.append(tb.box_xywh if tb.box_xywh is not None and tb.visible_fraction >= min_visible
                     else (np.nan,) * 4)
        vis.append(tb.visible_fraction)
        in_frame.append(tb.in_frame_fraction)
        occ.append(tb.occluded_fraction)
        distractor_seen |= any(d.visible_fraction > 0 for d in f.distractors)
    return RenderedSequence(scenario.name, frames, np.asarray(boxes, np.float64).reshape(-1, 4), np.asarray(vis),
                            np.asarray(in_frame), np.asarray(occ), distractor_seen, scenario.camera.fps)
