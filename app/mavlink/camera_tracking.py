"""Camera-tracking protocol server: the app acts as MAVLink camera component (MAV_TYPE_CAMERA, id 100).

A ground station (or the autopilot forwarding for it, ArduPilot's CAMn_TRK_*) sends
MAV_CMD_CAMERA_TRACK_RECTANGLE (normalised top-left / bottom-right, 0..1 of the image width/height),
MAV_CMD_CAMERA_TRACK_POINT (normalised x, y, radius) or MAV_CMD_CAMERA_STOP_TRACKING. Each is ACKed and
becomes an event on :attr:`CameraTrackingServer.events` (a ``queue.Queue``). The app reports the
tracker's state with :meth:`set_status`; CAMERA_TRACKING_IMAGE_STATUS is published at the interval the
ground station sets with MAV_CMD_SET_MESSAGE_INTERVAL. Only configured ground-station system ids may
command; others get MAV_RESULT_DENIED.

The ACK of a target selection (TRACK_RECTANGLE / TRACK_POINT) must say whether tracking really started.
Without a consumer of :attr:`CameraTrackingServer.events` the server ACKs a well-formed request at once
(ACCEPTED); once the follow loop has called :meth:`CameraTrackingServer.defer_selection_acks`, the ACK is
sent by the loop through :meth:`CameraTrackingServer.resolve` after the tracker tried the box: ACCEPTED, or
DENIED together with a STATUSTEXT from the camera component giving the reason. A request the loop did not
take within ``selection_ack_timeout_s`` (no camera frame) is answered TEMPORARILY_REJECTED.
"""
from __future__ import annotations

import logging
import math
import queue
import threading
import time
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Callable

from app.mavlink.dialect import mav
from app.mavlink.config import CameraTrackingConfig

log = logging.getLogger(__name__)
_NAN = float("nan")


class TrackingStatus(IntEnum):
    """CAMERA_TRACKING_STATUS_FLAGS values."""

    IDLE = mav.CAMERA_TRACKING_STATUS_FLAGS_IDLE
    ACTIVE = mav.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
    ERROR = mav.CAMERA_TRACKING_STATUS_FLAGS_ERROR
    COASTING = mav.CAMERA_TRACKING_STATUS_FLAGS_COASTING


@dataclass(frozen=True)
class TrackRectangleRequest:
    """"Start tracking this box": normalised image coordinates (0..1, origin top-left)."""

    top_left_x: float
    top_left_y: float
    bottom_right_x: float
    bottom_right_y: float
    source_system: int
    source_component: int
    request_id: int = 0


@dataclass(frozen=True)
class TrackPointRequest:
    """"Start tracking what is at this point": normalised x, y and radius (0..1)."""

    x: float
    y: float
    radius: float
    source_system: int
    source_component: int
    request_id: int = 0


@dataclass(frozen=True)
class StopTrackingRequest:
    """"Stop tracking"."""

    source_system: int
    source_component: int


TrackingEvent = TrackRectangleRequest | TrackPointRequest | StopTrackingRequest
SelectionRequest = TrackRectangleRequest | TrackPointRequest

_COMMAND_OF = {TrackRectangleRequest: mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, TrackPointRequest: mav.MAV_CMD_CAMERA_TRACK_POINT}
#: STATUSTEXT carries 50 characters; longer texts go in chunks (MAVLink 2 ``id`` / ``chunk_seq``).
_STATUSTEXT_CHUNK = 50
_STATUSTEXT_MAX_CHUNKS = 4


def _normalised(*values: float) -> bool:
    return all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in values)


class CameraTrackingServer:
    """``link.camera_tracking``: commands in as events, tracking status out."""

    def __init__(self, cfg: CameraTrackingConfig, system_id: int, send: Callable[[Any], None], encoder: Any) -> None:
        self.cfg = cfg
        self.system_id = system_id
        self._send = send
        self.encoder = encoder
        self.events: "queue.Queue[TrackingEvent]" = queue.Queue(maxsize=1000)
        self._lock = threading.Lock()
        self._status = TrackingStatus.IDLE
        self._mode = mav.CAMERA_TRACKING_MODE_NONE
        self._box: tuple[float, float, float, float] | None = None
        self._point: tuple[float, float, float] | None = None
        self._interval_s: float | None = (1.0 / cfg.default_status_rate_hz) if cfg.default_status_rate_hz > 0 else None
        self._next_status_s = 0.0
        self.denied_commands = 0
        self.accepted_commands = 0
        self.selection_ack_timeout_s = 1.0
        self._defer = False
        self._pending: dict[int, tuple[SelectionRequest, float]] = {}
        self._expired: set[int] = set()
        self._next_request_id = 1
        self._next_text_id = 1

    def defer_selection_acks(self, timeout_s: float = 1.0) -> None:
        """From now on a target selection is ACKed by :meth:`resolve` (the consumer's real outcome), or
        TEMPORARILY_REJECTED when nobody took it within ``timeout_s`` seconds."""
        with self._lock:
            self._defer = True
            self.selection_ack_timeout_s = float(timeout_s)

    def take(self, request: TrackingEvent) -> bool:
        """Claim a selection request before acting on it; False when it already timed out (skip it).
        Requests not received from the wire (``request_id`` 0, e.g. put on the queue by a simulation) are
        always taken."""
        if not isinstance(request, (TrackRectangleRequest, TrackPointRequest)) or request.request_id == 0:
            return True
        with self._lock:
            self._pending.pop(request.request_id, None)
            if request.request_id in self._expired:
                self._expired.discard(request.request_id)
                return False
            return True

    def resolve(self, request: TrackingEvent, accepted: bool, reason: str = "") -> None:
        """Send the final ACK of a deferred selection (after :meth:`take`): ACCEPTED, or DENIED plus a
        STATUSTEXT ``tracking request denied: <reason>`` to the requester."""
        if not isinstance(request, (TrackRectangleRequest, TrackPointRequest)) or not self._defer \
                or request.request_id == 0:
            return
        command = _COMMAND_OF[type(request)]
        if accepted:
            self.accepted_commands += 1
            result = mav.MAV_RESULT_ACCEPTED
        else:
            self.denied_commands += 1
            result = mav.MAV_RESULT_DENIED
            self.send_statustext(f"tracking request denied: {reason}", mav.MAV_SEVERITY_WARNING)
        self._send(self.encoder.command_ack_encode(command, result, 0, 0, request.source_system,
                                                   request.source_component))

    def send_statustext(self, text: str, severity: int) -> None:
        """STATUSTEXT from the camera component; texts over 50 characters are sent in chunks."""
        data = text.encode("utf-8")
        chunks = [data[i:i + _STATUSTEXT_CHUNK] for i in range(0, len(data), _STATUSTEXT_CHUNK)]
        chunks = chunks[:_STATUSTEXT_MAX_CHUNKS] or [b""]
        text_id = 0
        if len(chunks) > 1:
            with self._lock:
                text_id = self._next_text_id
                self._next_text_id = self._next_text_id % 65535 + 1
        for seq, chunk in enumerate(chunks):
            self._send(self.encoder.statustext_encode(severity, chunk, text_id, seq))

    def _expire(self, now_s: float) -> None:
        with self._lock:
            expired = [rid for rid, (_, deadline) in self._pending.items() if now_s >= deadline]
            requests = [self._pending.pop(rid)[0] for rid in expired]
            self._expired.update(expired)
        for request in requests:
            self.denied_commands += 1
            log.warning("camera tracking: %s not taken within %.1f s (no camera frame)", type(request).__name__,
                        self.selection_ack_timeout_s)
            self.send_statustext("tracking request not started: no camera frame", mav.MAV_SEVERITY_WARNING)
            self._send(self.encoder.command_ack_encode(_COMMAND_OF[type(request)], mav.MAV_RESULT_TEMPORARILY_REJECTED,
                                                       0, 0, request.source_system, request.source_component))

    # ---------------------------------------------------------------- app side
    def set_status(self, status: TrackingStatus, box: tuple[float, float, float, float] | None = None) -> None:
        """Report the tracker state; ``box`` = normalised (top_left_x, top_left_y, bottom_right_x, bottom_right_y)."""
        if box is not None and not _normalised(*box):
            raise ValueError(f"tracking box {box!r} must be four normalised coordinates in [0, 1]")
        with self._lock:
            self._status = TrackingStatus(status)
            if box is not None:
                self._box = tuple(float(v) for v in box)  # type: ignore[assignment]
                self._mode = mav.CAMERA_TRACKING_MODE_RECTANGLE
            elif status == TrackingStatus.IDLE:
                self._box, self._point, self._mode = None, None, mav.CAMERA_TRACKING_MODE_NONE

    @property
    def status_interval_s(self) -> float | None:
        """Current CAMERA_TRACKING_IMAGE_STATUS interval in seconds (``None`` = not streamed)."""
        return self._interval_s

    # ---------------------------------------------------------------- wire side
    def status_message(self) -> Any:
        """The CAMERA_TRACKING_IMAGE_STATUS for the current state."""
        with self._lock:
            box = self._box or (_NAN, _NAN, _NAN, _NAN)
            point = self._point or (_NAN, _NAN, _NAN)
            target = mav.CAMERA_TRACKING_TARGET_DATA_IN_STATUS if (self._box or self._point) else \
                mav.CAMERA_TRACKING_TARGET_DATA_NONE
            return self.encoder.camera_tracking_image_status_encode(int(self._status), self._mode, target, *point,
                                                                    *box, 0)

    def camera_information(self) -> Any:
        """CAMERA_INFORMATION advertising tracking-point and tracking-rectangle capability."""
        flags = mav.CAMERA_CAP_FLAGS_HAS_TRACKING_POINT | mav.CAMERA_CAP_FLAGS_HAS_TRACKING_RECTANGLE
        return self.encoder.camera_information_encode(
            int(time.monotonic() * 1000) & 0xFFFFFFFF, list(self.cfg.vendor_name.encode()[:32].ljust(32, b"\0")),
            list(self.cfg.model_name.encode()[:32].ljust(32, b"\0")), 1, _NAN, _NAN, _NAN, self.cfg.resolution_h,
            self.cfg.resolution_v, 0, flags, 0, b"", 0, 0)

    def periodic(self, now_s: float) -> None:
        """Publish the status when its interval is due and expire untaken selections (link's I/O thread)."""
        if self._pending:
            self._expire(now_s)
        interval = self._interval_s
        if interval is None or now_s < self._next_status_s:
            return
        self._next_status_s = now_s + interval if now_s - self._next_status_s > interval else self._next_status_s + interval
        self._send(self.status_message())

    def handle_command(self, msg: Any) -> None:
        """Handle a COMMAND_LONG addressed to the camera component and send its COMMAND_ACK."""
        src_sys = msg.get_srcSystem()
        cmd = msg.command
        if src_sys not in self.cfg.gcs_system_ids:
            self.denied_commands += 1
            log.warning("camera tracking: command %d from system %d denied (allowed ground stations: %s)",
                        cmd, src_sys, list(self.cfg.gcs_system_ids))
            self._ack(msg, mav.MAV_RESULT_DENIED)
            return
        result = self._dispatch(msg)
        if result is None:  # a deferred selection: the consumer ACKs it (resolve) or it expires
            return
        if result == mav.MAV_RESULT_ACCEPTED:
            self.accepted_commands += 1
        self._ack(msg, result)
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE and result == mav.MAV_RESULT_ACCEPTED:
            self._send(self.camera_information() if msg.param1 == mav.MAVLINK_MSG_ID_CAMERA_INFORMATION
                       else self.status_message())
        elif cmd == mav.MAV_CMD_REQUEST_CAMERA_INFORMATION and result == mav.MAV_RESULT_ACCEPTED:
            self._send(self.camera_information())

    def _dispatch(self, msg: Any) -> int | None:
        cmd, src = msg.command, (msg.get_srcSystem(), msg.get_srcComponent())
        p1, p2, p3, p4 = msg.param1, msg.param2, msg.param3, msg.param4
        if cmd == mav.MAV_CMD_CAMERA_TRACK_RECTANGLE:
            if not _normalised(p1, p2, p3, p4) or not (p1 < p3 and p2 < p4):
                log.warning("camera tracking: TRACK_RECTANGLE (%s, %s, %s, %s) is not a normalised box", p1, p2, p3, p4)
                return mav.MAV_RESULT_DENIED
            with self._lock:
                self._box, self._point, self._mode = (p1, p2, p3, p4), None, mav.CAMERA_TRACKING_MODE_RECTANGLE
            return self._emit_selection(TrackRectangleRequest(p1, p2, p3, p4, *src, request_id=self._request_id()))
        if cmd == mav.MAV_CMD_CAMERA_TRACK_POINT:
            if not _normalised(p1, p2, p3):
                log.warning("camera tracking: TRACK_POINT (%s, %s, r=%s) is not normalised", p1, p2, p3)
                return mav.MAV_RESULT_DENIED
            with self._lock:
                self._point, self._box, self._mode = (p1, p2, p3), None, mav.CAMERA_TRACKING_MODE_POINT
            return self._emit_selection(TrackPointRequest(p1, p2, p3, *src, request_id=self._request_id()))
        if cmd == mav.MAV_CMD_CAMERA_STOP_TRACKING:
            with self._lock:
                self._box, self._point, self._mode = None, None, mav.CAMERA_TRACKING_MODE_NONE
            return self._emit(StopTrackingRequest(*src))
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not (math.isfinite(p1) and math.isfinite(p2)):
                return mav.MAV_RESULT_DENIED
            if p1 != mav.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS:
                return mav.MAV_RESULT_UNSUPPORTED
            if p2 < 0:
                self._interval_s = None
            elif p2 == 0:
                rate = self.cfg.default_status_rate_hz
                self._interval_s = 1.0 / rate if rate > 0 else None
            else:
                self._interval_s = max(p2 / 1e6, 1.0 / self.cfg.max_status_rate_hz)
            self._next_status_s = 0.0
            return mav.MAV_RESULT_ACCEPTED
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            if not math.isfinite(p1):
                return mav.MAV_RESULT_DENIED
            wanted = p1
            ok = wanted in (mav.MAVLINK_MSG_ID_CAMERA_INFORMATION, mav.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS)
            return mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_UNSUPPORTED
        if cmd == mav.MAV_CMD_REQUEST_CAMERA_INFORMATION:
            return mav.MAV_RESULT_ACCEPTED
        return mav.MAV_RESULT_UNSUPPORTED

    def _request_id(self) -> int:
        with self._lock:
            rid = self._next_request_id
            self._next_request_id += 1
            return rid

    def _emit_selection(self, event: SelectionRequest) -> int | None:
        if not self._defer:
            return self._emit(event)
        with self._lock:
            self._pending[event.request_id] = (event, time.monotonic() + self.selection_ack_timeout_s)
        result = self._emit(event)
        if result != mav.MAV_RESULT_ACCEPTED:
            with self._lock:
                self._pending.pop(event.request_id, None)
            return result
        return None

    def _emit(self, event: TrackingEvent) -> int:
        try:
            self.events.put_nowait(event)
        except queue.Full:
            log.warning("camera tracking: event queue full, %s dropped", type(event).__name__)
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        return mav.MAV_RESULT_ACCEPTED

    def _ack(self, msg: Any, result: int) -> None:
        self._send(self.encoder.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                   msg.get_srcComponent()))
