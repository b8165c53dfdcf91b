"""Per-frame arrays pulled out of a :class:`app.flight_record.FlightRecord`, checked once.

Every array has one entry per frame record, in file order. Units and frames as in the record:

* times in seconds (capture timestamps; simulated seconds in a simulation);
* boxes ``(x, y, w, h)`` in image pixels (top-left + size); a missing box is a row of NaN;
* commanded velocities in the body frame FRD (m/s, ``vz`` positive down), rates in rad/s, gimbal angle
  setpoints in radians relative to the body;
* positions ``north``/``east`` in metres (NED relative to home).

A frame missing a field the report needs raises :class:`common.errors.UserError` naming the file, the frame
index and the key; truth fields are optional (a real flight has none) and absent truth is NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from common.errors import UserError
from app.flight_record import FlightRecord
from control.state_machine import FollowState

_STATES = frozenset(s.value for s in FollowState)

_COMMAND_KEYS = ("vx_body_m_s", "vy_body_m_s", "vz_body_m_s", "yaw_rate_rad_s", "gimbal_pitch_rate_rad_s",
                 "gimbal_yaw_rate_rad_s", "gimbal_pitch_rad", "gimbal_yaw_rad")


@dataclass(frozen=True)
class FlightSeries:
    """The record's frames as arrays (see the module doc for units). ``N`` is the number of frames.

    Attributes:
        image_size_px: ``(width, height)`` of the camera image, pixels.
        t_s: (N,) capture timestamps, s.
        states: (N,) follow state names (``control.state_machine.FollowState`` values).
        transitions: per frame, the list of ``(from, to)`` state names of the transitions made in that step.
        tracker_active: (N,) bool, a target was being tracked.
        tracker_box_xywh / filtered_box_xywh: (N, 4) raw tracker / Kalman-filtered boxes, px (NaN if none).
        score: (N,) tracker score 0..1 (NaN if none).
        command: name -> (N,) commanded values (keys of ``_COMMAND_KEYS``), units in the names.
        command_mode / gimbal_mode: (N,) strings (``none``/``hold``/``follow``; ``rate``/``angle``/``none``).
        vehicle_ne_m: (N, 2) vehicle north/east from telemetry, m.
        latency_ms: stage name -> (N,) milliseconds (NaN where a frame lacks the stage).
        has_truth: (N,) bool, the frame has a ``truth`` block (simulation).
        truth_box_xywh: (N, 4) ground-truth box, px (NaN when absent or not in view).
        truth_visible_fraction: (N,) visible fraction of the target 0..1 (NaN without truth).
        truth_target_ne_m / truth_vehicle_ne_m: (N, 2) true positions north/east, m (NaN without truth).
        truth_distance_m: (N,) true horizontal vehicle-to-target distance, m (NaN without truth).
        truth_desired_distance_m: (N,) the follow distance the simulation reports, m (NaN without truth).
    """

    image_size_px: tuple[int, int]
    t_s: np.ndarray
    states: np.ndarray
    transitions: list[list[tuple[str, str]]]
    tracker_active: np.ndarray
    tracker_box_xywh: np.ndarray
    filtered_box_xywh: np.ndarray
    score: np.ndarray
    command: dict[str, np.ndarray]
    command_mode: np.ndarray
    gimbal_mode: np.ndarray
    vehicle_ne_m: np.ndarray
    latency_ms: dict[str, np.ndarray]
    has_truth: np.ndarray
    truth_box_xywh: np.ndarray
    truth_visible_fraction: np.ndarray
    truth_target_ne_m: np.ndarray
    truth_vehicle_ne_m: np.ndarray
    truth_distance_m: np.ndarray
    truth_desired_distance_m: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def image_diagonal_px(self) -> float:
        return math.hypot(*self.image_size_px)


class _Frames:
    """Field access with error messages naming the record file and frame."""

    def __init__(self, record: FlightRecord) -> None:
        self.record = record

    def fail(self, index: int, key: str, problem: str) -> UserError:
        frame_no = self.record.frames[index].get("frame", index)
        return UserError(f"flight record {self.record.path}, frame {frame_no}: {key} {problem}")

    def block(self, index: int, name: str) -> dict[str, Any]:
        value = self.record.frames[index].get(name)
        if not isinstance(value, dict):
            raise self.fail(index, name, f"must be an object, got {value!r}")
        return value

    def number(self, index: int, block: dict[str, Any], path: str, key: str, required: bool = True) -> float:
        if key not in block:
            if required:
                raise self.fail(index, f"{path}.{key}", "is missing")
            return math.nan
        value = block[key]
        if value is None:
            return math.nan
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(index, f"{path}.{key}", f"must be a number or null, got {value!r}")
        return float(value)

    def vector(self, index: int, block: dict[str, Any], path: str, key: str, size: int) -> list[float]:
        value = block.get(key)
        if value is None:
            return [math.nan] * size
        if (not isinstance(value, (list, tuple)) or len(value) != size
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise self.fail(index, f"{path}.{key}", f"must be null or a list of {size} numbers, got {value!r}")
        return [float(v) for v in value]

    def text(self, index: int, block: dict[str, Any], path: str, key: str) -> str:
        if key not in block:
            raise self.fail(index, f"{path}.{key}", "is missing")
        value = block[key]
        if not isinstance(value, str):
            raise self.fail(index, f"{path}.{key}", f"must be a string, got {value!r}")
        return value


def _image_size(record: FlightRecord) -> tuple[int, int]:
    size = record.header.get("image_size")
    if (not isinstance(size, (list, tuple)) or len(size) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in size)):
        raise UserError(f"flight record {record.path}: header image_size must be [width, height] in pixels, "
                        f"got {size!r}")
    return int(size[0]), int(size[1])


def _transitions(frames: _Frames, index: int, follow: dict[str, Any]) -> list[tuple[str, str]]:
    raw = follow.get("transitions") or []
    if not isinstance(raw, list):
        raise frames.fail(index, "follow.transitions", f"must be a list, got {raw!r}")
    out = []
    for item in raw:
        if not isinstance(item, dict) or not isinstance(item.get("from"), str) or not isinstance(item.get("to"), str):
            raise frames.fail(index, "follow.transitions", f"entry must have string 'from' and 'to', got {item!r}")
        out.append((item["from"], item["to"]))
    return out


def flight_series(record: FlightRecord) -> FlightSeries:
    """Arrays of ``record`` (see :class:`FlightSeries`); raises :class:`UserError` on malformed frames or an
    empty record."""
    if not record.frames:
        raise UserError(f"flight record {record.path} has no frames: nothing to report")
    image_size = _image_size(record)
    fr = _Frames(record)
    n = len(record.frames)
    t_s, states, transitions, active, score = [], [], [], [], []
    boxes_raw, boxes_filtered, vehicle_ne, modes, gimbal_modes = [], [], [], [], []
    command: dict[str, list[float]] = {k: [] for k in _COMMAND_KEYS}
    latency: dict[str, list[float]] = {}
    has_truth, truth_box, visible, target_ne, truth_vehicle_ne, distance, desired = [], [], [], [], [], [], []
    for i, frame in enumerate(record.frames):
        t = frame.get("t_s")
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise fr.fail(i, "t_s", f"must be a finite number of seconds, got {t!r}")
        if t_s and t < t_s[-1]:
            raise fr.fail(i, "t_s", f"goes backwards ({t!r} after {t_s[-1]!r}): timestamps must not decrease")
        t_s.append(float(t))
        trk, follow, cmd, tel = (fr.block(i, k) for k in ("tracker", "follow", "command", "telemetry"))
        state = fr.text(i, follow, "follow", "state")
        if state not in _STATES:
            raise fr.fail(i, "follow.state", f"is {state!r}, not one of {', '.join(sorted(_STATES))}")
        states.append(state)
        transitions.append(_transitions(fr, i, follow))
        active.append(bool(trk.get("active", False)))
        score.append(fr.number(i, trk, "tracker", "score", required=False))
        boxes_raw.append(fr.vector(i, trk, "tracker", "box_xywh", 4))
        boxes_filtered.append(fr.vector(i, follow, "follow", "box_xywh", 4))
        for key in _COMMAND_KEYS:
            command[key].append(fr.number(i, cmd, "command", key))
        modes.append(fr.text(i, cmd, "command", "mode"))
        gimbal_modes.append(str(cmd.get("gimbal_mode", "none")))
        vehicle_ne.append([fr.number(i, tel, "telemetry", "north_m"), fr.number(i, tel, "telemetry", "east_m")])
        lat = frame.get("latency_ms") or {}
        if not isinstance(lat, dict):
            raise fr.fail(i, "latency_ms", f"must be an object, got {lat!r}")
        for key in lat:
            latency.setdefault(str(key), [math.nan] * n)[i] = fr.number(i, lat, "latency_ms", key)
        truth: Optional[dict[str, Any]] = frame.get("truth")
        if truth is not None and not isinstance(truth, dict):
            raise fr.fail(i, "truth", f"must be an object or absent, got {truth!r}")
        has_truth.append(truth is not None)
        truth = truth or {}
        truth_box.append(fr.vector(i, truth, "truth", "box_xywh", 4))
        visible.append(fr.number(i, truth, "truth", "visible_fraction", required=False))
        target_ne.append(fr.vector(i, truth, "truth", "target_ne_m", 2))
        truth_vehicle_ne.append(fr.vector(i, truth, "truth", "vehicle_ne_m", 2))
        distance.append(fr.number(i, truth, "truth", "distance_m", required=False))
        desired.append(fr.number(i, truth, "truth", "desired_distance_m", required=False))
    arr = np.asarray
    return FlightSeries(
        image_size_px=image_size, t_s=arr(t_s, np.float64), states=arr(states, dtype=object),
        transitions=transitions, tracker_active=arr(active, bool), tracker_box_xywh=arr(boxes_raw, np.float64),
        filtered_box_xywh=arr(boxes_filtered, np.float64), score=arr(score, np.float64),
        command={k: arr(v, np.float64) for k, v in command.items()}, command_mode=arr(modes, dtype=object),
        gimbal_mode=arr(gimbal_modes, dtype=object), vehicle_ne_m=arr(vehicle_ne, np.float64),
        latency_ms={k: arr(v, np.float64) for k, v in latency.items()}, has_truth=arr(has_truth, bool),
        truth_box_xywh=arr(truth_box, np.float64), truth_visible_fraction=arr(visible, np.float64),
        truth_target_ne_m=arr(target_ne, np.float64), truth_vehicle_ne_m=arr(truth_vehicle_ne, np.float64),
        truth_distance_m=arr(distance, np.float64), truth_desired_distance_m=arr(desired, np.float64),
    )


def box_centres_px(boxes_xywh: np.ndarray) -> np.ndarray:
    """(N, 2) centres ``(x, y)`` in pixels of (N, 4) ``(x, y, w, h)`` boxes (NaN rows stay NaN)."""
    return boxes_xywh[:, :2] + boxes_xywh[:, 2:] / 2.0


def tracking_start_index(series: FlightSeries) -> Optional[int]:
    """Index of the first frame with an active tracker (tracking started), or None if it never started."""
    idx = np.flatnonzero(series.tracker_active)
    return int(idx[0]) if idx.size else None
