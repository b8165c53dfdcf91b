"""Type checks of flight-record lines as they are read (see :mod:`app.flight_record` for the format).

:func:`check_line` checks the fields every consumer of a record relies on (``report``, ``replay --record``,
``tune --records``) and raises :class:`UserError` naming the input record, the line and the field, so that a
wrongly typed record is rejected when it is read, not later in some computation (or, worse, in a derived
record whose name the user never gave). Fields a consumer treats as optional may be absent; present, they
must have the type below. Numbers are JSON numbers (not booleans); ``null`` stands for "not available".
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from common.errors import UserError

_FRAME_BLOCKS = ("tracker", "telemetry", "command", "follow")
_COMMAND_NUMBERS = ("vx_body_m_s", "vy_body_m_s", "vz_body_m_s", "yaw_rate_rad_s", "gimbal_pitch_rate_rad_s",
                    "gimbal_yaw_rate_rad_s", "gimbal_pitch_rad", "gimbal_yaw_rad")
#: Largest magnitude of a record time stamp, seconds (about 31 years: anything beyond is not a flight time).
MAX_TIME_S = 1e9
_TRUTH_NUMBERS = ("visible_fraction", "vehicle_height_m", "distance_m", "desired_distance_m", "vehicle_speed_m_s")


class _Line:
    """One record line with error messages naming the file, the line number and the field."""

    def __init__(self, path: Path, line_no: int) -> None:
        self.path = path
        self.line_no = line_no

    def fail(self, key: str, problem: str, value: Any) -> UserError:
        shown = repr(value)
        if len(shown) > 60:
            shown = shown[:57] + "..."
        return UserError(f"flight record {self.path}, line {self.line_no}: {key} {problem}, got {shown}")

    def block(self, obj: dict[str, Any], key: str, required: bool = True) -> dict[str, Any] | None:
        if key not in obj and not required:
            return None
        value = obj.get(key)
        if not isinstance(value, dict):
            raise self.fail(key, "must be an object", value)
        return value

    def number(self, obj: dict[str, Any], key: str, where: str, *, finite: bool = False,
               nullable: bool = True) -> None:
        if key not in obj:
            return
        value = obj[key]
        if value is None and nullable:
            return
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(f"{where}{key}", "must be a number" + (" or null" if nullable else ""), value)
        if finite and not math.isfinite(value):
            raise self.fail(f"{where}{key}", "must be finite", value)

    def time(self, obj: dict[str, Any]) -> None:
        """The line's ``t_s``: a finite number of seconds, at most :data:`MAX_TIME_S` in magnitude."""
        self.number(obj, "t_s", "", finite=True, nullable=False)
        if abs(obj["t_s"]) > MAX_TIME_S:
            raise self.fail("t_s", f"must be a time in seconds within +-{MAX_TIME_S:g}", obj["t_s"])

    def text(self, obj: dict[str, Any], key: str, where: str, required: bool = False) -> None:
        if key not in obj:
            if required:
                raise self.fail(f"{where}{key}", "is missing", None)
            return
        if not isinstance(obj[key], str):
            raise self.fail(f"{where}{key}", "must be a string", obj[key])

    def flag(self, obj: dict[str, Any], key: str, where: str) -> None:
        if key in obj and obj[key] is not None and not isinstance(obj[key], bool):
            raise self.fail(f"{where}{key}", "must be true, false or null", obj[key])

    def vector(self, obj: dict[str, Any], key: str, where: str, size: int) -> None:
        if key not in obj or obj[key] is None:
            return
        value = obj[key]
        if (not isinstance(value, list) or len(value) != size
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise self.fail(f"{where}{key}", f"must be null or a list of {size} numbers", value)


def check_header(path: Path, line_no: int, obj: dict[str, Any]) -> None:
    """The header's typed fields: ``image_size`` (two positive numbers), ``control_config`` (an object)."""
    line = _Line(path, line_no)
    size = obj.get("image_size")
    if "image_size" in obj and size is not None and (
            not isinstance(size, list) or len(size) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                       for v in size)):
        raise line.fail("image_size", "must be [width, height] in pixels (two positive numbers)", size)
    if "control_config" in obj and obj["control_config"] is not None and not isinstance(obj["control_config"], dict):
        raise line.fail("control_config", "must be an object", obj["control_config"])
    for key in ("tracker", "source", "scenario"):
        if obj.get(key) is not None:
            line.text(obj, key, "")


def check_frame(path: Path, line_no: int, obj: dict[str, Any]) -> None:
    """A ``frame`` line: the blocks exist and their fields have the documented types."""
    line = _Line(path, line_no)
    for key in ("t_s", *_FRAME_BLOCKS):
        if key not in obj:
            raise UserError(f"flight record {path}, line {line_no}: frame without {key!r}")
    line.time(obj)
    if "frame" in obj and (isinstance(obj["frame"], bool) or not isinstance(obj["frame"], int)):
        raise line.fail("frame", "must be an integer", obj["frame"])
    trk = line.block(obj, "tracker")
    line.vector(trk, "box_xywh", "tracker.", 4)
    line.number(trk, "score", "tracker.")
    line.number(trk, "selected_block", "tracker.")
    line.flag(trk, "active", "tracker.")
    line.flag(trk, "prior_used", "tracker.")
    tel = line.block(obj, "telemetry")
    for key, value in tel.items():
        if value is not None and not isinstance(value, (int, float)):
            raise line.fail(f"telemetry.{key}", "must be a number, true/false or null", value)
    cmd = line.block(obj, "command")
    for key in _COMMAND_NUMBERS:
        line.number(cmd, key, "command.")
    for key in ("mode", "gimbal_mode", "reason"):
        line.text(cmd, key, "command.")
    fol = line.block(obj, "follow")
    line.text(fol, "state", "follow.")
    line.vector(fol, "box_xywh", "follow.", 4)
    line.number(fol, "coast_time_s", "follow.")
    line.number(fol, "position_std_px", "follow.")
    line.flag(fol, "filter_accepted", "follow.")
    transitions = fol.get("transitions", [])
    if not isinstance(transitions, list) or not all(isinstance(t, dict) for t in transitions):
        raise line.fail("follow.transitions", "must be a list of objects", transitions)
    for t in transitions:
        for key in ("from", "to", "reason"):
            line.text(t, key, "follow.transitions[].")
        line.number(t, "t_s", "follow.transitions[].")
    lat = line.block(obj, "latency_ms", required=False)
    if lat is not None:
        for key in lat:
            line.number(lat, key, "latency_ms.")
    sent = line.block(obj, "sent", required=False)
    if sent is not None:
        for key in sent:
            line.flag(sent, key, "sent.")
    truth = line.block(obj, "truth", required=False)
    if truth is not None:
        line.vector(truth, "box_xywh", "truth.", 4)
        line.vector(truth, "target_ne_m", "truth.", 2)
        line.vector(truth, "vehicle_ne_m", "truth.", 2)
        for key in _TRUTH_NUMBERS:
            line.number(truth, key, "truth.")


def check_event(path: Path, line_no: int, obj: dict[str, Any]) -> None:
    """An ``event`` line: finite ``t_s``, string ``kind`` / ``detail``, a ``select``'s ``box_xywh``."""
    line = _Line(path, line_no)
    if "t_s" not in obj:
        raise UserError(f"flight record {path}, line {line_no}: event without 't_s'")
    line.time(obj)
    line.text(obj, "kind", "", required=True)
    line.text(obj, "detail", "")
    line.vector(obj, "box_xywh", "", 4)


def check_footer(path: Path, line_no: int, obj: dict[str, Any]) -> None:
    """The footer: counts are numbers, ``ended`` a string."""
    line = _Line(path, line_no)
    line.number(obj, "frames", "")
    line.number(obj, "dropped_frames", "")
    line.text(obj, "ended", "")
