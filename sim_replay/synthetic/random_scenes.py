"""Randomised scenarios for training data (domain randomisation): paths with turns, target kinds, colours and
sizes, speeds, flight heights, gimbal pitch, field of view, textures, distractors and occluders.

Seeds: training uses seeds >= 1000 by convention; the held-out benchmark scenes use the built-in scenarios
and small seeds, so training and evaluation never share a scene.
"""
from __future__ import annotations

import math

import numpy as np

from sim_replay.synthetic.scenario import TEXTURE_NAMES, Scenario, scenario_from_dict


def _path(rng: np.random.Generator, length_m: float) -> list[list[float]]:
    pts = [[0.0, 0.0]]
    heading = rng.uniform(-math.pi, math.pi)
    remaining = length_m
    while remaining > 0:
        seg = min(remaining, rng.uniform(15, 60))
        heading += rng.choice([0.0, rng.uniform(-math.pi / 2, math.pi / 2)], p=[0.4, 0.6])
        n, e = pts[-1]
        pts.append([n + seg * math.cos(heading), e + seg * math.sin(heading)])
        remaining -= seg
    return pts


def random_scenario(seed: int, duration_s: float = 12.0) -> Scenario:
    """A random scene; the same seed gives the same scenario."""
    rng = np.random.default_rng(seed)
    kind = str(rng.choice(["car", "car", "truck", "person"]))
    speed = rng.uniform(0.8, 2.0) if kind == "person" else rng.uniform(2.0, 12.0)
    height = rng.uniform(8, 25) if kind == "person" else rng.uniform(15, 60)
    colour = [int(c) for c in rng.integers(20, 250, 3)]
    path = _path(rng, speed * duration_s + 20)
    speeds = [[0.0, float(speed * rng.uniform(0.3, 1.0))]]
    t = 0.0
    while t < duration_s:
        t += rng.uniform(2, 6)
        speeds.append([t, float(speed * rng.uniform(0.0, 1.3))])
    targets = [{"kind": kind, "color_rgb": colour, "waypoints": path, "speeds": speeds}]
    for _ in range(int(rng.integers(0, 3))):  # distractors, sometimes look-alikes
        c = colour if rng.random() < 0.4 else [int(v) for v in rng.integers(20, 250, 3)]
        c = [int(np.clip(v + rng.integers(-15, 16), 0, 255)) for v in c]
        off = rng.uniform(-25, 25, 2)
        wp = [[p[0] + off[0], p[1] + off[1]] for p in _path(rng, speed * duration_s + 20)]
        targets.append({"kind": kind if rng.random() < 0.6 else "car", "role": "distractor", "color_rgb": c,
                        "waypoints": wp, "speeds": [[0.0, float(speed * rng.uniform(0.5, 1.2))]]})
    occluders = []
    for _ in range(int(rng.integers(0, 4))):
        p = path[int(rng.integers(0, len(path)))]
        occluders.append({"kind": "tree", "center_ne_m": [p[0] + rng.uniform(-8, 8), p[1] + rng.uniform(-8, 8)],
                          "radius_m": float(rng.uniform(2, 5)), "height_m": float(min(height - 1, rng.uniform(5, 9)))})
    textures = [str(t) for t in rng.choice(TEXTURE_NAMES, size=int(rng.integers(1, 4)), replace=False)]
    data = {
        "name": f"random_{seed}", "description": "randomised training scene", "duration_s": duration_s,
        "seed": int(seed),
        "camera": {"hfov_deg": float(rng.uniform(50, 90)), "fps": 15.0},
        "vehicle": {"height_m": float(height), "follow_distance_m": float(height * rng.uniform(0.3, 1.2)),
                    "gimbal_pitch_deg": float(-rng.uniform(30, 80))},
        "ground": {"textures": textures, "road_width_m": 2.0 if kind == "person" else float(rng.uniform(5, 9)),
                   "margin_m": 60.0},
        "effects": {"lighting_amplitude": float(rng.uniform(0, 0.2)), "noise_sigma": float(rng.uniform(0, 5)),
                    "motion_blur": bool(rng.random() < 0.7), "exposure_s": float(rng.uniform(0.0, 0.02))},
        "targets": targets, "occluders": occluders,
    }
    return scenario_from_dict(data, f"random scene {seed}")
