"""Builders of small synthetic flight records for the report tests, written with the app's real
:class:`app.flight_record.FlightRecorder` (so the tests read exactly what the app writes). Imported by name
from the tests beside it (the basename is unique in tests/)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Sequence

from app.flight_record import FlightRecorder
from control.config import ControlConfig
from control.config_io import config_to_dict

IMAGE_SIZE = (640, 480)
ZERO_COMMAND = {"mode": "follow", "vx_body_m_s": 0.0, "vy_body_m_s": 0.0, "vz_body_m_s": 0.0, "yaw_rate_rad_s": 0.0,
                "gimbal_mode": "rate", "gimbal_pitch_rate_rad_s": 0.0, "gimbal_yaw_rate_rad_s": 0.0,
                "gimbal_pitch_rad": 0.0, "gimbal_yaw_rad": 0.0, "reason": "test"}


def _box(box: Optional[Sequence[float]]) -> Optional[list[float]]:
    return None if box is None else list(box)


def make_frame(i: int, t_s: float, *, state: str = "following", box: Optional[Sequence[float]] = (310, 230, 20, 20),
               score: Optional[float] = 0.9, filtered: Optional[Sequence[float]] = None,
               active: bool = True, command: Optional[dict[str, Any]] = None,
               transitions: Sequence[tuple[str, str]] = (), latency: Optional[dict[str, float]] = None,
               truth: Optional[dict[str, Any]] = None, vehicle_ne_m: tuple[float, float] = (0.0, 0.0)) -> dict:
    """One frame line's payload (the fields the follow loop writes)."""
    data = {
        "frame": i, "t_s": t_s,
        "latency_ms": latency if latency is not None else {"capture_to_tracker": 1.0, "tracker": 30.0,
                                                           "filter_controller": 0.5, "send": 0.2, "total": 31.7},
        "tracker": {"box_xywh": _box(box), "score": score, "selected_block": 6,
                    "prior_used": False, "active": active},
        "follow": {"state": state, "box_xywh": _box(filtered if filtered is not None else box),
                   "coast_time_s": 0.0, "position_std_px": 2.0, "filter_accepted": True,
                   "transitions": [{"from": a, "to": b, "reason": "test", "t_s": t_s} for a, b in transitions]},
        "command": {**ZERO_COMMAND, **(command or {})},
        "sent": {"setpoint": True, "gimbal": True},
        "telemetry": {"roll_rad": 0.0, "pitch_rad": 0.0, "yaw_rad": 0.0, "height_agl_m": 10.0,
                      "north_m": vehicle_ne_m[0], "east_m": vehicle_ne_m[1], "down_m": -10.0,
                      "gimbal_pitch_rad": -0.5, "gimbal_yaw_rad": 0.0, "pilot_mode_ok": True, "link_ok": True,
                      "camera_ok": True},
    }
    if truth is not None:
        data["truth"] = truth
    return data


def make_truth(box: Optional[Sequence[float]] = (310, 230, 20, 20), visible: float = 1.0, distance_m: float = 10.0,
               target_ne_m: tuple[float, float] = (10.0, 0.0), vehicle_ne_m: tuple[float, float] = (0.0, 0.0),
               desired_distance_m: float = 10.0) -> dict:
    return {"box_xywh": _box(box), "visible_fraction": visible,
            "target_ne_m": list(target_ne_m), "vehicle_ne_m": list(vehicle_ne_m), "vehicle_height_m": 10.0,
            "distance_m": distance_m, "desired_distance_m": desired_distance_m}


def default_control_config() -> dict:
    return config_to_dict(ControlConfig())


def write_record(path: Path, frames: Sequence[dict], *, control_config: Optional[dict] = None,
                 footer: bool = True, dropped_frames: int = 0, scenario: Optional[str] = "unit-test",
                 image_size: Sequence[int] = IMAGE_SIZE) -> Path:
    """Write a record with ``frames`` through :class:`FlightRecorder`; without ``footer`` the file ends like an
    interrupted flight."""
    header = {"image_size": list(image_size), "tracker": "test-tracker", "source": "synthetic",
              "scenario": scenario,
              "control_config": control_config if control_config is not None else default_control_config()}
    with FlightRecorder(path, header) as rec:
        for f in frames:
            rec.frame(f)
        rec.close("end of source", dropped_frames=dropped_frames)
    if not footer:  # an interrupted flight: the footer line never got written
        lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
        assert '"type":"footer"' in lines[-1]
        path.write_text("".join(lines[:-1]), encoding="utf-8")
    return path
