"""Scenarios of the synthetic aerial camera, as data: one TOML file each, plus the built-ins in
``sim_replay/synthetic/scenarios/``.

Units: metres, seconds, degrees in keys ending ``_deg`` (radians never appear in files). World frame NED
relative to home: ``north_m``, ``east_m``; heights are metres above the (flat) ground.

Every key is checked: an unknown key, a wrong type or an out-of-range value raises :class:`ScenarioError`
naming the file and the key (``targets[0].speeds: ...``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from tracker.strict_config import build_dataclass, read_toml

BUILTIN_DIR = Path(__file__).with_name("scenarios")
TEXTURE_NAMES = ("grass", "gravel", "brick", "moon", "camera")
TARGET_KINDS = ("car", "person", "truck")
OCCLUDER_KINDS = ("tree", "bridge")


class ScenarioError(ValueError):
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
    linear). ``size_m`` = [length, width, height] (default per kind). ``color_rgb`` 0..255.
    """

    waypoints: list[list[float]]
    speeds: list[list[float]]
    kind: str = "car"
    role: str = "target"
    color_rgb: list[int] = field(default_factory=lambda: [200, 40, 40])
    size_m: Optional[list[float]] = None
    start_offset_m: float = 0.0
    loop: bool = False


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
def _check(s: Scenario, errors: list[str]) -> None:
    def need(cond: bool, key: str, msg: str) -> None:
        if not cond:
            errors.append(f"{key}: {msg}")

    need(s.duration_s > 0, "duration_s", f"must be > 0, got {s.duration_s}")
    c = s.camera
    need(16 <= c.width_px <= 4096 and 16 <= c.height_px <= 4096, "camera", f"image size out of range: {c.width_px}x{c.height_px}")
    need(5 <= c.hfov_deg <= 150, "camera.hfov_deg", f"must be in [5, 150], got {c.hfov_deg}")
    need(0 < c.fps <= 120, "camera.fps", f"must be in (0, 120], got {c.fps}")
    v = s.vehicle
    need(1 <= v.height_m <= 500, "vehicle.height_m", f"must be in [1, 500], got {v.height_m}")
    need(-90 <= v.gimbal_pitch_deg <= 0, "vehicle.gimbal_pitch_deg", f"must be in [-90, 0], got {v.gimbal_pitch_deg}")
    need(v.follow_distance_m > 0.5, "vehicle.follow_distance_m", f"must be > 0.5, got {v.follow_distance_m}")
    need(0 < v.max_speed_m_s <= 30, "vehicle.max_speed_m_s", f"must be in (0, 30], got {v.max_speed_m_s}")
    g = s.ground
    for i, t in enumerate(g.textures):
        need(t in TEXTURE_NAMES, f"ground.textures[{i}]", f"unknown texture {t!r} (choose from {', '.join(TEXTURE_NAMES)})")
    need(len(g.textures) > 0, "ground.textures", "needs at least one texture")
    need(0.02 <= g.meters_per_px <= 1.0, "ground.meters_per_px", f"must be in [0.02, 1], got {g.meters_per_px}")
    e = s.effects
    need(0 <= e.lighting_amplitude < 0.5, "effects.lighting_amplitude", f"must be in [0, 0.5), got {e.lighting_amplitude}")
    need(e.lighting_period_s > 0, "effects.lighting_period_s", "must be > 0")
    need(0 <= e.noise_sigma <= 50, "effects.noise_sigma", f"must be in [0, 50], got {e.noise_sigma}")
    need(0 <= e.exposure_s <= 0.1, "effects.exposure_s", f"must be in [0, 0.1], got {e.exposure_s}")
    roles = [t.role for t in s.targets]
    need(roles.count("target") == 1, "targets", f"exactly one target with role 'target' is needed, got {roles.count('target')}")
    for i, t in enumerate(s.targets):
        k = f"targets[{i}]"
        need(t.kind in TARGET_KINDS, f"{k}.kind", f"unknown kind {t.kind!r} (choose from {', '.join(TARGET_KINDS)})")
        need(t.role in ("target", "distractor"), f"{k}.role", f"must be 'target' or 'distractor', got {t.role!r}")
        need(len(t.waypoints) >= 2 and all(len(w) == 2 for w in t.waypoints), f"{k}.waypoints",
             "needs at least 2 [north_m, east_m] rows")
        need(len(t.speeds) >= 1 and all(len(r) == 2 and r[1] >= 0 for r in t.speeds), f"{k}.speeds",
             "needs [time_s, speed_m_s] rows with speed >= 0")
        need(all(b[0] > a[0] for a, b in zip(t.speeds, t.speeds[1:])), f"{k}.speeds", "times must increase")
        need(len(t.color_rgb) == 3 and all(0 <= x <= 255 for x in t.color_rgb), f"{k}.color_rgb", "needs 3 values 0..255")
        need(t.size_m is None or (len(t.size_m) == 3 and all(x > 0 for x in t.size_m)), f"{k}.size_m",
             "needs [length, width, height] > 0")
    for i, o in enumerate(s.occluders):
        k = f"occluders[{i}]"
        need(o.kind in OCCLUDER_KINDS, f"{k}.kind", f"unknown kind {o.kind!r} (choose from {', '.join(OCCLUDER_KINDS)})")
        need(len(o.center_ne_m) == 2, f"{k}.center_ne_m", "needs [north_m, east_m]")
        need(0 < o.height_m < s.vehicle.height_m, f"{k}.height_m", f"must be in (0, vehicle.height_m), got {o.height_m}")
        need(o.radius_m > 0 and len(o.size_m) == 2 and all(x > 0 for x in o.size_m), f"{k}", "sizes must be > 0")


def scenario_from_dict(data: dict, source: str = "<scenario>") -> Scenario:
    """Build and validate a :class:`Scenario`; all problems are reported together."""
    errors: list[str] = []
    s = build_dataclass(Scenario, data, "", errors)
    if s is not None and not errors:
        _check(s, errors)
    if errors or s is None:
        raise ScenarioError(f"scenario {source}: " + "; ".join(errors))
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
    data = read_toml(p, "scenario file", ScenarioError)
    data.setdefault("name", p.stem)
    return scenario_from_dict(data, str(p))
