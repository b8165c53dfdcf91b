"""Helpers of the tuning tests: short scenario files (a few seconds, small images), a deliberately poor
configuration, a small search space, and the trial table as dicts."""
from __future__ import annotations

import csv
from pathlib import Path

#: The tuned scenario: a car drives off and turns, 4 s at 10 fps, 320 x 180 pixels.
SHORT_SCENARIO = """
description = "test: a car drives off and turns, 4 s, small images"
duration_s = 4.0
seed = 11

[camera]
width_px = 320
height_px = 180
fps = 10.0

[vehicle]
height_m = 15.0
follow_distance_m = 15.0

[ground]
textures = ["grass", "gravel"]

[[targets]]
kind = "car"
color_rgb = [220, 40, 40]
waypoints = [[0, 0], [60, 30], [200, 30]]
speeds = [[0, 0.0], [0.5, 0.0], [2, 7.0]]
"""

#: The held-out scenario: another seed, the turn to the other side.
HELD_SCENARIO = (SHORT_SCENARIO.replace("seed = 11", "seed = 12")
                 .replace("[[0, 0], [60, 30], [200, 30]]", "[[0, 0], [50, -25], [200, -25]]")
                 .replace("turns, 4 s", "turns the other way, 4 s"))

#: Gains far too weak to keep the target centred.
POOR_CONFIG = """
[follow]
distance_source = "ground_plane"

[yaw.pid]
kp = 0.1

[gimbal.pid]
kp = 0.2
"""

#: A small space around sensible yaw and gimbal gains (the poor gains lie outside it).
SMALL_SPACE = """
[yaw.pid.kp]
low = 0.8
high = 3.0
log = true

[gimbal.pid.kp]
low = 1.0
high = 5.0
log = true

[yaw.pid.ki]
fixed = 0.0
"""


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def trial_rows(out: Path) -> list[dict[str, str]]:
    """The rows of ``trials.csv`` in ``out``."""
    with open(out / "trials.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))
