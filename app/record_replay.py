"""Re-running a flight record offline through the follow logic (``sglafollow replay --record FILE``).

The recorded tracker outputs, telemetry and operator events (target selection, engagement, stop) are fed
to a fresh :class:`control.follow.Follower` built from a (possibly different) control configuration. With
the recorded configuration the filter and controller outputs are reproduced exactly; with changed gains
you see what they would have commanded on the same flight.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from common.errors import UserError
from app.flight_record import FlightRecord, FlightRecorder
from app.follow_loop import command_to_dict, follow_step_to_dict
from control.config import ControlConfig
from control.config_io import config_from_dict
from control.follow import Follower
from control.state_machine import ACTIVE_STATES
from control.telemetry import VehicleTelemetry

_NUMERIC_COMMAND_FIELDS = ("vx_body_m_s", "vy_body_m_s", "vz_body_m_s", "yaw_rate_rad_s", "gimbal_pitch_rate_rad_s",
                           "gimbal_yaw_rate_rad_s", "gimbal_pitch_rad", "gimbal_yaw_rad")


@dataclass
class RerunResult:
    """Outcome of a re-run: the new per-frame follow outputs (``frames``: dicts with ``follow`` and
    ``command`` as in the record), and how they compare with the recorded ones."""

    frames: list[dict[str, Any]]
    compared_frames: int
    differing_frames: int
    state_changes: int
    max_abs_diff: dict[str, float]

    @property
    def identical(self) -> bool:
        return self.differing_frames == 0


def recorded_control_config(record: FlightRecord) -> ControlConfig:
    """The control configuration stored in the record's header."""
    data = record.header.get("control_config")
    if not isinstance(data, dict):
        raise UserError(f"flight record {record.path}: header has no control_config")
    return config_from_dict(data, f"{record.path} (header control_config)")


def _telemetry(d: dict[str, Any], where: str) -> VehicleTelemetry:
    names = {f.name for f in dataclasses.fields(VehicleTelemetry)}
    unknown = set(d) - names
    if unknown:
        raise UserError(f"{where}: unknown telemetry fields {sorted(unknown)}")
    return VehicleTelemetry(**{k: (math.nan if v is None else v) for k, v in d.items()})


def rerun(record: FlightRecord, control: Optional[ControlConfig] = None) -> RerunResult:
    """Feed the record through a new follower (``control`` or the recorded configuration)."""
    follower = Follower(control or recorded_control_config(record))
    size = record.header.get("image_size")
    image_size = (int(size[0]), int(size[1])) if size else None
    out: list[dict[str, Any]] = []
    max_diff = {k: 0.0 for k in _NUMERIC_COMMAND_FIELDS}
    differing = state_changes = 0
    for entry in record.entries:
        t = float(entry["t_s"])
        if entry["type"] == "event":
            kind = entry.get("kind")
            if kind == "select" and follower.state in ACTIVE_STATES:
                follower.stop(t, "new target selected")
            elif kind == "engage":
                follower.start(t)
            elif kind == "stop":
                follower.stop(t, entry.get("detail") or "stopped")
            continue
        trk = entry["tracker"]
        box = trk.get("box_xywh")
        score = trk.get("score")
        where = f"{record.path}, frame {entry.get('frame')}"
        step = follower.step(t, tuple(box) if box else None, 0.0 if score is None else float(score),
                             _telemetry(entry["telemetry"], where), image_size=image_size)
        cmd = command_to_dict(step.command)
        new = {"follow": follow_step_to_dict(step), "command": cmd}
        out.append(new)
        old = entry["command"]
        diff = False
        for k in _NUMERIC_COMMAND_FIELDS:
            a, b = old.get(k), cmd.get(k)
            a = math.nan if a is None else float(a)
            b = math.nan if b is None else float(b)
            if math.isnan(a) and math.isnan(b):
                continue
            d = abs(a - b) if not (math.isnan(a) or math.isnan(b)) else math.inf
            max_diff[k] = max(max_diff[k], d)
            diff |= d != 0.0
        if old.get("mode") != cmd["mode"] or entry["follow"].get("state") != new["follow"]["state"]:
            diff = True
            state_changes += entry["follow"].get("state") != new["follow"]["state"]
        differing += diff
    return RerunResult(out, len(out), differing, state_changes, max_diff)


def write_rerun_record(record: FlightRecord, result: RerunResult, path: Path, control: ControlConfig) -> Path:
    """A new flight record: the original with ``follow`` / ``command`` replaced by the re-run's."""
    header = {k: v for k, v in record.header.items() if k not in ("type", "version", "started_unix_s")}
    header["control_config"] = dataclasses.asdict(control)
    header["rerun_of"] = str(record.path)
    frames = iter(result.frames)
    with FlightRecorder(path, header) as rec:
        for entry in record.entries:
            if entry["type"] == "event":
                rec.event(entry["t_s"], entry.get("kind", ""), entry.get("detail", ""),
                          **{k: v for k, v in entry.items() if k not in ("type", "t_s", "kind", "detail")})
            else:
                new = next(frames)
                rec.frame({**{k: v for k, v in entry.items() if k != "type"}, **new,
                           "sent": {"setpoint": False, "gimbal": False}})
    return Path(path)
