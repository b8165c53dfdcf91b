"""The flight record: one JSON object per line (JSON Lines), written while the follow loop runs.

Line types (key ``type``):

* ``header`` (first line): ``version``, ``started_unix_s``, then the fields of :class:`RecordHeader`:
  ``image_size`` ``[w, h]`` (pixels), ``tracker``, ``source``, ``scenario`` (simulation only, else null),
  ``personality`` (the mocked autopilot's, else null), ``connect`` (the autopilot URL, null for a mock the
  harness started), ``control_config`` (the full control configuration as a nested dict, see
  ``sglafollow config --defaults``). A re-run record (``replay --record``) copies the recorded header and adds
  ``rerun_of``.
* ``frame`` (one per processed frame):
    - ``frame`` (index), ``t_s`` (capture timestamp, seconds; simulated seconds in a simulation),
    - ``latency_ms``: ``capture_to_tracker``, ``tracker``, ``filter_controller`` (= ``filter`` + ``controller``:
      box filter, then telemetry, state machine, controllers and limits), ``send``, ``total``
      (milliseconds from capture to the end of sending),
    - ``tracker``: ``box_xywh`` (pixels or null), ``score`` (0..1), ``selected_block``, ``prior_used``,
      ``active`` (a target is being tracked),
    - ``follow``: ``state``, ``box_xywh`` (filtered, pixels or null), ``coast_time_s``, ``position_std_px``,
      ``filter_accepted`` (bool or null), ``transitions`` (list of ``{from, to, reason, t_s}``),
    - ``command``: the :class:`control.command.FollowCommand` fields (``mode``, ``vx_body_m_s``,
      ``vy_body_m_s``, ``vz_body_m_s`` (down positive), ``yaw_rate_rad_s``, ``gimbal_mode``,
      ``gimbal_pitch_rate_rad_s``, ``gimbal_yaw_rate_rad_s``, ``gimbal_pitch_rad``, ``gimbal_yaw_rad``, ``reason``),
    - ``sent``: ``setpoint`` (bool: a velocity setpoint went on the wire), ``gimbal`` (bool),
    - ``telemetry``: the :class:`control.telemetry.VehicleTelemetry` fields used by the step,
    - ``truth`` (simulation only, else absent): ``box_xywh`` (pixels or null), ``visible_fraction``,
      ``target_ne_m`` ``[north, east]``, ``vehicle_ne_m``, ``vehicle_height_m``, ``distance_m``
      (horizontal vehicle-to-target distance, metres), ``desired_distance_m``.
* ``event``: ``t_s``, ``kind`` (``select``, ``engage``, ``stop``, ``link``, ``camera``, ...), ``detail``;
  ``select`` carries ``box_xywh``.
* ``footer`` (last line): ``frames``, ``dropped_frames``, ``ended`` (why the loop stopped).

Every line is flushed as it is written, so an interrupted flight leaves a readable record; the reader
accepts a record without footer (and reports it) but rejects malformed lines naming file and line number.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional, TextIO

from common.errors import UserError

if TYPE_CHECKING:
    from control.config import ControlConfig

RECORD_VERSION = 1


@dataclass(frozen=True)
class RecordHeader:
    """What a flight record's header says about the flight (the line adds ``version`` and ``started_unix_s``).

    Attributes:
        image_size: camera image ``(width, height)`` in pixels.
        tracker: the tracker's name (``sglatrack``, ``nano``, ``mil``, ...).
        source: where the frames came from, in words (camera, file, synthetic camera and scenario).
        control: the control configuration of the flight (written in full as ``control_config``).
        scenario: the simulated scenario's name (None for real footage).
        personality: the mocked autopilot's personality (None when the autopilot is not a mock the harness
            started).
        connect: the autopilot URL the link connected to (None for a mock the harness started).
    """

    image_size: tuple[int, int]
    tracker: str
    source: str
    control: "ControlConfig"
    scenario: Optional[str] = None
    personality: Optional[str] = None
    connect: Optional[str] = None

    def to_dict(self) -> dict[str, Any]:
        """The header fields as written (``control`` as the nested ``control_config`` dict)."""
        from control.config_io import config_to_dict

        return {"image_size": [int(self.image_size[0]), int(self.image_size[1])], "tracker": self.tracker,
                "source": self.source, "scenario": self.scenario, "personality": self.personality,
                "connect": self.connect, "control_config": config_to_dict(self.control)}


def json_safe(obj: Any) -> Any:
    """JSON-safe copy: NaN/inf become null, tuples lists."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return json_safe(obj.item())
    return obj


class FlightRecorder:
    """Writes a flight record file line by line (flushed each line). Use as a context manager."""

    def __init__(self, path: str | Path, header: RecordHeader | Mapping[str, Any]) -> None:
        """Open ``path`` and write the header line: a :class:`RecordHeader`, or the mapping of a recorded header
        (a re-run copies it)."""
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._f: Optional[TextIO] = open(self.path, "w", encoding="utf-8")
        except OSError as exc:
            raise UserError(f"cannot write flight record {self.path}: {exc.strerror}") from None
        self.frames = 0
        fields = header.to_dict() if isinstance(header, RecordHeader) else dict(header)
        self._write({"type": "header", "version": RECORD_VERSION, "started_unix_s": time.time(), **fields})

    def _write(self, obj: dict[str, Any]) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps(json_safe(obj), separators=(",", ":")) + "\n")
        self._f.flush()

    def frame(self, data: dict[str, Any]) -> None:
        self.frames += 1
        self._write({"type": "frame", **data})

    def event(self, t_s: float, kind: str, detail: str = "", **extra: Any) -> None:
        self._write({"type": "event", "t_s": t_s, "kind": kind, "detail": detail, **extra})

    def close(self, ended: str = "end of source", dropped_frames: int = 0) -> None:
        if self._f is None:
            return
        self._write({"type": "footer", "frames": self.frames, "dropped_frames": dropped_frames, "ended": ended})
        self._f.close()
        self._f = None

    def __enter__(self) -> "FlightRecorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close("interrupted" if exc and exc[0] is not None else "end of source")


@dataclass
class FlightRecord:
    """A record read back: ``header``, ``frames`` and ``events`` (dicts as written), ``footer`` or None;
    ``entries`` holds frames and events in file order."""

    path: Path
    header: dict[str, Any]
    frames: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    footer: Optional[dict[str, Any]] = None
    entries: list[dict[str, Any]] = field(default_factory=list)


def read_record(path: str | Path) -> FlightRecord:
    """Read a flight record; raises :class:`UserError` naming the file and line for malformed content."""
    from app.record_schema import check_event, check_footer, check_frame, check_header

    p = Path(path)
    if not p.is_file():
        raise UserError(f"flight record not found: {p}")
    rec: Optional[FlightRecord] = None
    try:
        f = open(p, "rb")
    except OSError as exc:
        raise UserError(f"flight record {p}: cannot read ({exc.strerror})") from None
    with f:
        for n, raw in enumerate(f, 1):
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise UserError(f"flight record {p}, line {n}: not UTF-8 text (byte {exc.start + 1}); is this a "
                                f"flight record (JSON Lines)?") from None
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                raise UserError(f"flight record {p}, line {n}: not valid JSON ({exc.msg})") from None
            except RecursionError:
                raise UserError(f"flight record {p}, line {n}: JSON nested too deeply") from None
            kind = obj.get("type") if isinstance(obj, dict) else None
            if rec is None:
                if kind != "header":
                    raise UserError(f"flight record {p}, line {n}: first line must be the header, got {kind!r}")
                if obj.get("version") != RECORD_VERSION:
                    raise UserError(f"flight record {p}: version {obj.get('version')!r} not supported "
                                    f"(this build reads version {RECORD_VERSION})")
                check_header(p, n, obj)
                rec = FlightRecord(p, obj)
                continue
            if kind == "frame":
                check_frame(p, n, obj)
                rec.frames.append(obj)
                rec.entries.append(obj)
            elif kind == "event":
                check_event(p, n, obj)
                rec.events.append(obj)
                rec.entries.append(obj)
            elif kind == "footer":
                check_footer(p, n, obj)
                rec.footer = obj
            else:
                raise UserError(f"flight record {p}, line {n}: unknown line type {kind!r}")
    if rec is None:
        raise UserError(f"flight record {p} is empty")
    return rec
