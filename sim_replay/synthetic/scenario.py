"""Scenarios of the synthetic aerial camera, as data: one TOML file each, plus the built-ins in
``sim_replay/synthetic/scenarios/``.

Units: metres, seconds, degrees in keys ending ``_deg`` (radians never appear in files). World frame NED
relative to home: ``north_m``, ``east_m``; heights are metres above the (flat) ground.

Every key is checked: an unknown key, a wrong type or an out-of-range value raises :class:`ScenarioError`
naming the file and the key (``targets[0].speeds: ...``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from common.errors import UserError
from common.strict_config import build_dataclass, raise_problems, read_config_file
from sim_replay.synthetic.paths import PathMotion

BUILTIN_DIR = Path(__file__).with_name("scenarios")
TEXTURE_NAMES = ("grass", "gravel", "brick", "moon", "camera")
TARGET_KINDS = ("car", "person", "truck")
#: Default ``[length, width, height]`` (m) of each target kind.
DEFAULT_TARGET_SIZES_M: dict[str, tuple[float, float, float]] = {
    "car": (4.5, 1.9, 1.5), "truck": (8.0, 2.5, 3.0), "person": (0.5, 0.6, 1.75)}
OCCLUDER_KINDS = ("tree", "bridge")


class ScenarioError(UserError, ValueError):
    """A scenario file or name is invalid; the message names the file and key."""


@dataclass
class CameraSpec:
    """Synthetic camera: image size (pixels), horizontal field of view (degrees), frame rate (Hz)."""

    width_px: int = 640
    height_px: int = 360
    hfov_deg: float = 70.0
    fps: float = 15.0


@dataclass
class VehicleSpec:
    """Vehicle start and follow geometry: start position (NED metres; default ``follow_distance_m`` behind
    the target), height above ground (m), initial yaw (deg, clockwise from north), gimbal pitch (deg,
    negative = down), desired follow distance (m, horizontal), the speed the follow controller may use
    (m/s). ``scripted_hover_after_s``: for open-loop
    renders (datasets, training) the scripted camera stops following and hovers from this time on."""

    start_north_m: Optional[float] = None
    start_east_m: Optional[float] = None
    height_m: float = 25.0
    yaw_deg: Optional[float] = None
    gimbal_pitch_deg: float = -45.0
    follow_distance_m: float = 25.0
    max_speed_m_s: float = 10.0
    scripted_hover_after_s: Optional[float] = None


@dataclass
class GroundSpec:
    """Ground imagery: scikit-image textures tiled into fields, roads drawn under the target paths."""

    textures: list[str] = field(default_factory=lambda: ["grass", "gravel"])
    road_width_m: float = 7.0
    meters_per_px: float = 0.1
    margin_m: float = 80.0


@dataclass
class EffectsSpec:
    """Image effects: lighting gain oscillation (fraction, period s), motion blur (exposure s), sensor
    noise (grey levels, standard deviation)."""

    lighting_amplitude: float = 0.08
    lighting_period_s: float = 20.0
    motion_blur: bool = True
    exposure_s: float = 0.01
    noise_sigma: float = 2.0


@dataclass
class TargetSpec:
    """A moving object on the ground: ``role`` target (the one to follow: exactly one) or distractor.

    ``waypoints`` are ``[north_m, east_m]`` rows; ``speeds`` are ``[time_s, speed_m_s]`` rows (piecewise
    linear). ``size_m`` = [length, width, height] (default per kind). ``color_rgb`` 0..255. ``turn_radius_m``
    rounds the path's corners into arcs of that radius (metres; 0 = sharp corners, the heading jumps at a
    waypoint: see :class:`sim_replay.synthetic.paths.PathMotion`).
    """

    waypoints: list[list[float]]
    speeds: list[list[float]]
    kind: str = "car"
    role: str = "target"
    color_rgb: list[int] = field(default_factory=lambda: [200, 40, 40])
    size_m: Optional[list[float]] = None
    start_offset_m: float = 0.0
    loop: bool = False
    turn_radius_m: float = 0.0

    def path_motion(self) -> PathMotion:
        """The object's motion along its (corner-rounded) path."""
        return PathMotion(np.array(self.waypoints), np.array(self.speeds), self.start_offset_m, self.loop,
                          self.turn_radius_m)

    def dimensions_m(self) -> tuple[float, float, float]:
        """``(length, width, height)`` in metres: ``size_m``, else the kind's default."""
        return tuple(self.size_m) if self.size_m else DEFAULT_TARGET_SIZES_M[self.kind]


@dataclass
class OccluderSpec:
    """Something above the ground that hides what passes below: a tree canopy (disc of ``radius_m``) or a
    bridge deck (``size_m`` = [length, width] along ``heading_deg``), at ``height_m`` above ground."""

    kind: str
    center_ne_m: list[float]
    height_m: float = 6.0
    radius_m: float = 4.0
    size_m: list[float] = field(default_factory=lambda: [8.0, 30.0])
    heading_deg: float = 0.0


@dataclass
class Scenario:
    """One synthetic flight: duration (s), seed, camera, vehicle, ground, effects, targets, occluders."""

    name: str
    targets: list[TargetSpec]
    description: str = ""
    duration_s: float = 30.0
    seed: int = 0
    camera: CameraSpec = field(default_factory=CameraSpec)
    vehicle: VehicleSpec = field(default_factory=VehicleSpec)
    ground: GroundSpec = field(default_factory=GroundSpec)
    effects: EffectsSpec = field(default_factory=EffectsSpec)
    occluders: list[OccluderSpec] = field(default_factory=list)

    @property
    def target(self) -> TargetSpec:
        return next(t for t in self.targets if t.role == "target")


# ----------------------------------------------------------------------------------------------- parsing
#: Largest distance of any position (waypoint, start, occluder) from home, metres.
MAX_COORD_M = 10_000.0
#: Longest scenario, seconds.
MAX_DURATION_S = 3600.0
#: Fastest object speed in a speed profile, m/s (216 km/h).
MAX_OBJECT_SPEED_M_S = 60.0
#: Largest ground map (pixels, before its mip pyramid): 64 Mpx is about 256 MB of RGB with the pyramid.
MAX_GROUND_MAP_PX = 64_000_000


def _finite(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check(s: Scenario, errors: list[str]) -> None:
    """Append ``key: problem, got value`` for every value out of its range (NaN and inf are never in range)."""

    def need(cond: bool, key: str, msg: str) -> None:
        if not cond:
            errors.append(f"{key}: {msg}")

    def within(value: object, key: str, lo: float, hi: float, unit: str, lo_open: bool = False,
               hi_open: bool = False) -> None:
        ok = _finite(value) and (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
        rng = f"{'>' if lo_open else '>='} {lo:g} and {'<' if hi_open else '<='} {hi:g}"
        need(ok, key, f"must be {rng}{' ' + unit if unit else ''}, got {value!r}")

    def position(row: object, key: str) -> None:
        need(isinstance(row, list) and len(row) == 2 and all(_finite(v) and abs(v) <= MAX_COORD_M for v in row), key,
             f"must be [north_m, east_m], finite and within {MAX_COORD_M:g} m of home, got {row!r}")

    within(s.duration_s, "duration_s", 0, MAX_DURATION_S, "s", lo_open=True)
    within(s.seed, "seed", 0, 2**32, "", hi_open=True)
    c = s.camera
    need(16 <= c.width_px <= 4096 and 16 <= c.height_px <= 4096, "camera", f"image size out of range: {c.width_px}x{c.height_px}")
    within(c.hfov_deg, "camera.hfov_deg", 5, 150, "deg")
    within(c.fps, "camera.fps", 0, 120, "Hz", lo_open=True)
    v = s.vehicle
    for name in ("start_north_m", "start_east_m"):
        value = getattr(v, name)
        if value is not None:
            within(value, f"vehicle.{name}", -MAX_COORD_M, MAX_COORD_M, "m")
    within(v.height_m, "vehicle.height_m", 1, 500, "m")
    if v.yaw_deg is not None:
        within(v.yaw_deg, "vehicle.yaw_deg", -360, 360, "deg")
    within(v.gimbal_pitch_deg, "vehicle.gimbal_pitch_deg", -90, 0, "deg")
    within(v.follow_distance_m, "vehicle.follow_distance_m", 0.5, 1000, "m", lo_open=True)
    within(v.max_speed_m_s, "vehicle.max_speed_m_s", 0, 30, "m/s", lo_open=True)
    if v.scripted_hover_after_s is not None:
        within(v.scripted_hover_after_s, "vehicle.scripted_hover_after_s", 0, MAX_DURATION_S, "s")
    g = s.ground
    for i, t in enumerate(g.textures):
        need(t in TEXTURE_NAMES, f"ground.textures[{i}]", f"unknown texture {t!r} (choose from {', '.join(TEXTURE_NAMES)})")
    need(len(g.textures) > 0, "ground.textures", "needs at least one texture")
    within(g.road_width_m, "ground.road_width_m", 0.5, 50, "m")
    within(g.meters_per_px, "ground.meters_per_px", 0.02, 1.0, "m/px")
    within(g.margin_m, "ground.margin_m", 0, 1000, "m")
    e = s.effects
    within(e.lighting_amplitude, "effects.lighting_amplitude", 0, 0.5, "", hi_open=True)
    within(e.lighting_period_s, "effects.lighting_period_s", 0, MAX_DURATION_S, "s", lo_open=True)
    within(e.noise_sigma, "effects.noise_sigma", 0, 50, "grey levels")
    within(e.exposure_s, "effects.exposure_s", 0, 0.1, "s")
    roles = [t.role for t in s.targets]
    need(roles.count("target") == 1, "targets", f"exactly one target with role 'target' is needed, got {roles.count('target')}")
    for i, t in enumerate(s.targets):
        k = f"targets[{i}]"
        need(t.kind in TARGET_KINDS, f"{k}.kind", f"unknown kind {t.kind!r} (choose from {', '.join(TARGET_KINDS)})")
        need(t.role in ("target", "distractor"), f"{k}.role", f"must be 'target' or 'distractor', got {t.role!r}")
        need(len(t.waypoints) >= 2, f"{k}.waypoints", "needs at least 2 [north_m, east_m] rows")
        for j, w in enumerate(t.waypoints):
            position(w, f"{k}.waypoints[{j}]")
        rows_ok = all(isinstance(w, list) and len(w) == 2 and all(_finite(x) for x in w) for w in t.waypoints)
        for j in range(1, len(t.waypoints) if rows_ok else 0):
            a, b = t.waypoints[j - 1], t.waypoints[j]
            need(math.hypot(b[0] - a[0], b[1] - a[1]) > 0, f"{k}.waypoints[{j}]",
                 f"must differ from the previous waypoint, got {b!r} twice")
        need(len(t.speeds) >= 1, f"{k}.speeds", "needs [time_s, speed_m_s] rows")
        for j, r in enumerate(t.speeds):
            ok = (isinstance(r, list) and len(r) == 2 and _finite(r[0]) and 0 <= r[0] <= MAX_DURATION_S
                  and _finite(r[1]) and 0 <= r[1] <= MAX_OBJECT_SPEED_M_S)
            need(ok, f"{k}.speeds[{j}]", f"must be [time_s, speed_m_s] with time in [0, {MAX_DURATION_S:g}] s and "
                 f"speed in [0, {MAX_OBJECT_SPEED_M_S:g}] m/s, got {r!r}")
        times = [r[0] for r in t.speeds if isinstance(r, list) and r]
        need(all(b > a for a, b in zip(times, times[1:])), f"{k}.speeds", f"times must increase, got {times!r}")
        need(len(t.color_rgb) == 3 and all(0 <= x <= 255 for x in t.color_rgb), f"{k}.color_rgb",
             f"needs 3 values 0..255, got {t.color_rgb!r}")
        need(t.size_m is None or (len(t.size_m) == 3 and all(_finite(x) and 0 < x <= 50 for x in t.size_m)),
             f"{k}.size_m", f"needs [length, width, height], each > 0 and <= 50 m, got {t.size_m!r}")
        within(t.start_offset_m, f"{k}.start_offset_m", 0, 100_000, "m")
        within(t.turn_radius_m, f"{k}.turn_radius_m", 0, 1000, "m")
    for i, o in enumerate(s.occluders):
        k = f"occluders[{i}]"
        need(o.kind in OCCLUDER_KINDS, f"{k}.kind", f"unknown kind {o.kind!r} (choose from {', '.join(OCCLUDER_KINDS)})")
        position(o.center_ne_m, f"{k}.center_ne_m")
        need(_finite(o.height_m) and 0 < o.height_m < s.vehicle.height_m, f"{k}.height_m",
             f"must be in (0, vehicle.height_m), got {o.height_m!r}")
        within(o.radius_m, f"{k}.radius_m", 0, 100, "m", lo_open=True)
        need(len(o.size_m) == 2 and all(_finite(x) and 0 < x <= 1000 for x in o.size_m), f"{k}.size_m",
             f"needs [length, width], each > 0 and <= 1000 m, got {o.size_m!r}")
        within(o.heading_deg, f"{k}.heading_deg", -360, 360, "deg")
    if not errors:
        pts = [w for t in s.targets for w in t.waypoints]
        rows = (max(p[0] for p in pts) - min(p[0] for p in pts) + 2 * g.margin_m) / g.meters_per_px
        cols = (max(p[1] for p in pts) - min(p[1] for p in pts) + 2 * g.margin_m) / g.meters_per_px
        need(rows * cols <= MAX_GROUND_MAP_PX, "ground",
             f"the ground map would be {math.ceil(rows)} x {math.ceil(cols)} px ({rows * cols / 1e6:.0f} Mpx, at most "
             f"{MAX_GROUND_MAP_PX / 1e6:.0f}): shorten the target paths, lower ground.margin_m "
             f"({g.margin_m:g}) or raise ground.meters_per_px ({g.meters_per_px:g})")


def scenario_from_dict(data: dict, source: str = "<scenario>") -> Scenario:
    """Build and validate a :class:`Scenario`; all problems are reported together."""
    errors: list[str] = []
    s = build_dataclass(Scenario, data, "", errors)
    if s is not None and not errors:
        _check(s, errors)
    raise_problems(errors, f"scenario {source}", ScenarioError)
    return s


def builtin_scenarios() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a TOML scenario file by path."""
    p = Path(name_or_path)
    if p.suffix.lower() != ".toml" and not p.exists():
        p = BUILTIN_DIR / f"{name_or_path}.toml"
        if not p.is_file():
            raise ScenarioError(f"unknown scenario {name_or_path!r}; built-ins: {', '.join(builtin_scenarios())} "
                                "(or give the path of a .toml file)")
    data = read_config_file(p, "scenario file", ScenarioError)
    data.setdefault("name", p.stem)
    return scenario_from_dict(data, str(p))
