"""Configuration of the autopilot link (dataclasses) and its validation from a plain mapping.

Units are in the names: ``_s`` seconds, ``_hz`` hertz, ``_m_s`` metres per second, ``_rad_s`` radians
per second, ``_rad`` radians, ``_m`` metres. :func:`link_config_from_mapping` turns a mapping (e.g. the
``mavlink:`` section of a YAML file) into a :class:`LinkConfig` with the project's one strict loader, rejecting
unknown keys and bad values with a :class:`LinkConfigError` that names the key and the value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from app.mavlink.errors import LinkConfigError
from common.strict_config import build_dataclass, raise_problems

#: Telemetry the link asks the autopilot to stream (message name -> rate in Hz).
DEFAULT_STREAM_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 4.0,
    "ATTITUDE": 20.0,
    "LOCAL_POSITION_NED": 20.0,
    "GLOBAL_POSITION_INT": 5.0,
    "HOME_POSITION": 0.5,
    "EXTENDED_SYS_STATE": 4.0,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 1.0,
    "GIMBAL_DEVICE_ATTITUDE_STATUS": 10.0,
}


@dataclass
class SetpointLimits:
    """Clamp applied to every velocity setpoint before it is sent (body frame, FRD)."""

    max_horizontal_speed_m_s: float = 5.0
    max_up_speed_m_s: float = 1.5
    max_down_speed_m_s: float = 1.0
    max_yaw_rate_rad_s: float = 1.0


@dataclass
class GimbalConfig:
    """Gimbal control: protocol ``auto`` (v2 if the autopilot answers GIMBAL_MANAGER_INFORMATION, else
    legacy), ``v2``, ``legacy`` (MAV_CMD_DO_MOUNT_CONTROL) or ``none``."""

    protocol: str = "auto"
    gimbal_device_id: int = 0
    discovery_timeout_s: float = 2.0
    max_pitch_rate_rad_s: float = 1.5
    max_yaw_rate_rad_s: float = 1.5
    # Used until GIMBAL_MANAGER_INFORMATION reports the real limits (and always for legacy mounts).
    pitch_min_rad: float = -math.pi / 2
    pitch_max_rad: float = math.radians(30.0)
    yaw_min_rad: float = -math.pi
    yaw_max_rad: float = math.pi


@dataclass
class CameraTrackingConfig:
    """The camera-tracking protocol server (the app plays MAVLink camera component ``camera_component``)."""

    enabled: bool = True
    camera_component: int = 100
    gcs_system_ids: tuple[int, ...] = (255, 245)
    default_status_rate_hz: float = 0.0
    max_status_rate_hz: float = 30.0
    vendor_name: str = "sglafollow"
    model_name: str = "SGLATrack"
    resolution_h: int = 1280
    resolution_v: int = 720


@dataclass
class SigningConfig:
    """MAVLink 2 signing. ``key_file`` holds the 32-byte secret as 64 hex characters (or raw bytes)."""

    key_file: str | None = None
    link_id: int = 0
    accept_unsigned: bool = False


@dataclass
class LinkConfig:
    """Everything :class:`app.mavlink.link.AutopilotLink` needs.

    ``url`` is any pymavlink connection string: ``udpin:0.0.0.0:14550``, ``udpout:127.0.0.1:14550``,
    ``tcp:127.0.0.1:5760``, or a serial device ``/dev/ttyAMA0`` (with ``baud``).

    Link loss: the autopilot's HEARTBEAT is *overdue* (the link counts as lost) once it is later than its
    expected arrival (last HEARTBEAT + the measured interval) by ``heartbeat_missed_allowed`` more
    intervals plus ``heartbeat_margin_s`` seconds, and never later than ``link_timeout_s`` (also the bound
    until the interval is measured). At 4 Hz that is 1.0 s.
    """

    url: str = "udpin:0.0.0.0:14550"
    baud: int = 921600
    system_id: int = 1
    component_id: int = 191
    target_system: int = 1
    target_component: int = 1
    heartbeat_rate_hz: float = 1.0
    discovery_timeout_s: float = 30.0
    link_timeout_s: float = 2.0
    heartbeat_missed_allowed: int = 2
    heartbeat_margin_s: float = 0.25
    command_timeout_s: float = 1.0
    command_retries: int = 3
    stream_rates_hz: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_STREAM_RATES_HZ))
    follow_mode: str | None = None
    setpoint_timeout_s: float = 0.5
    airborne_min_relative_alt_m: float = 0.5
    limits: SetpointLimits = field(default_factory=SetpointLimits)
    gimbal: GimbalConfig = field(default_factory=GimbalConfig)
    camera_tracking: CameraTrackingConfig = field(default_factory=CameraTrackingConfig)
    signing: SigningConfig = field(default_factory=SigningConfig)

    def __post_init__(self) -> None:
        validate_link_config(self)


_PREFIX = "mavlink config: "


def _fail(key: str, value: object, why: str) -> LinkConfigError:
    return LinkConfigError(f"{_PREFIX}{key} = {value!r}: {why}")


def _check_positive(where: str, obj: object, names: tuple[str, ...], allow_zero: bool = False) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise _fail(f"{where}{name}", value, "must be a finite number")
        if value < 0 or (value == 0 and not allow_zero):
            raise _fail(f"{where}{name}", value, "must be > 0" if not allow_zero else "must be >= 0")


def _check_id(key: str, value: object, low: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 255:
        raise _fail(key, value, f"must be an integer {low}..255")


def validate_link_config(cfg: LinkConfig) -> None:
    """Check every value of a :class:`LinkConfig`; raises :class:`LinkConfigError` naming the key."""
    if not isinstance(cfg.url, str) or not cfg.url.strip():
        raise _fail("url", cfg.url, "must be a pymavlink connection string such as udpin:0.0.0.0:14550")
    for key in ("system_id", "component_id", "target_system", "target_component"):
        _check_id(key, getattr(cfg, key))
    _check_positive("", cfg, ("baud", "heartbeat_rate_hz", "discovery_timeout_s", "link_timeout_s",
                              "command_timeout_s", "setpoint_timeout_s"))
    _check_positive("", cfg, ("airborne_min_relative_alt_m",), allow_zero=True)
    _check_positive("", cfg, ("heartbeat_margin_s",))
    if (isinstance(cfg.heartbeat_missed_allowed, bool) or not isinstance(cfg.heartbeat_missed_allowed, int)
            or not 0 <= cfg.heartbeat_missed_allowed <= 100):
        raise _fail("heartbeat_missed_allowed", cfg.heartbeat_missed_allowed, "must be an integer 0..100")
    if isinstance(cfg.command_retries, bool) or not isinstance(cfg.command_retries, int) or cfg.command_retries < 0:
        raise _fail("command_retries", cfg.command_retries, "must be an integer >= 0")
    if not isinstance(cfg.stream_rates_hz, dict):
        raise _fail("stream_rates_hz", cfg.stream_rates_hz, "must be a mapping MESSAGE_NAME -> Hz")
    from app.mavlink.dialect import mav

    for name, rate in cfg.stream_rates_hz.items():
        if f"MAVLINK_MSG_ID_{name}" not in vars(mav):
            raise _fail(f"stream_rates_hz.{name}", rate, "unknown MAVLink message name")
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) or rate < 0:
            raise _fail(f"stream_rates_hz.{name}", rate, "must be a rate in Hz >= 0 (0 = leave unchanged)")
    if cfg.follow_mode is not None and (not isinstance(cfg.follow_mode, str) or not cfg.follow_mode.strip()):
        raise _fail("follow_mode", cfg.follow_mode, "must be a mode name (GUIDED, OFFBOARD) or null for automatic")
    _check_positive("limits.", cfg.limits, ("max_horizontal_speed_m_s", "max_up_speed_m_s", "max_down_speed_m_s",
                                            "max_yaw_rate_rad_s"))
    g = cfg.gimbal
    if g.protocol not in ("auto", "v2", "legacy", "none"):
        raise _fail("gimbal.protocol", g.protocol, "must be one of auto, v2, legacy, none")
    _check_id("gimbal.gimbal_device_id", g.gimbal_device_id, low=0)
    _check_positive("gimbal.", g, ("discovery_timeout_s", "max_pitch_rate_rad_s", "max_yaw_rate_rad_s"))
    if not g.pitch_min_rad < g.pitch_max_rad or not g.yaw_min_rad < g.yaw_max_rad:
        raise _fail("gimbal.pitch_min_rad/pitch_max_rad/yaw_min_rad/yaw_max_rad",
                    (g.pitch_min_rad, g.pitch_max_rad, g.yaw_min_rad, g.yaw_max_rad), "each min must be < max")
    c = cfg.camera_tracking
    _check_id("camera_tracking.camera_component", c.camera_component)
    if not isinstance(c.gcs_system_ids, (tuple, list)) or not c.gcs_system_ids:
        raise _fail("camera_tracking.gcs_system_ids", c.gcs_system_ids, "must be a non-empty list of system ids")
    for sysid in c.gcs_system_ids:
        _check_id("camera_tracking.gcs_system_ids", sysid)
    c.gcs_system_ids = tuple(c.gcs_system_ids)
    _check_positive("camera_tracking.", c, ("default_status_rate_hz",), allow_zero=True)
    _check_positive("camera_tracking.", c, ("max_status_rate_hz", "resolution_h", "resolution_v"))
    s = cfg.signing
    if s.key_file is not None and (not isinstance(s.key_file, str) or not s.key_file):
        raise _fail("signing.key_file", s.key_file, "must be a path or null")
    _check_id("signing.link_id", s.link_id, low=0)


def link_config_from_mapping(data: Mapping[str, Any]) -> LinkConfig:
    """Build and validate a :class:`LinkConfig` from a mapping with the project's strict loader
    (:mod:`common.strict_config`): unknown keys and wrongly typed values are errors, and keys left out keep their
    defaults; ``stream_rates_hz`` entries are added to the default rates. Raises :class:`LinkConfigError` with
    one line ``mavlink config: <key>: <problem>`` per problem (the value checks of :func:`validate_link_config`
    report the first bad value)."""
    if isinstance(data, Mapping) and isinstance(data.get("stream_rates_hz"), Mapping):
        data = {**data, "stream_rates_hz": {**DEFAULT_STREAM_RATES_HZ, **data["stream_rates_hz"]}}
    problems: list[str] = []
    try:
        cfg = build_dataclass(LinkConfig, data, "", problems)
    except LinkConfigError as exc:  # a value check in LinkConfig.__post_init__
        problems.append(str(exc).removeprefix(_PREFIX))
    raise_problems(problems, _PREFIX.rstrip(": "), LinkConfigError)
    return cfg
