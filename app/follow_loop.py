"""The real-time follow loop: camera frame -> tracker -> box filter -> state machine -> controllers -> MAVLink.

One call of :meth:`FollowLoop.process` handles one frame. The loop

* takes target selections from the ground station (MAVLink camera-tracking TRACK_RECTANGLE / TRACK_POINT,
  STOP_TRACKING) or from :meth:`FollowLoop.select_target` (``--init-box``);
* runs the tracker, with the Kalman prediction as ``prior_box`` while coasting or when the target moves fast;
* engages following when a target is tracked and the pilot has put the vehicle in the follow mode
  (GUIDED / OFFBOARD); a pilot mode change or a link loss aborts it (the control state machine's ``aborted``)
  and only a new entry into the follow mode or a new ground-station selection re-engages it (never the link
  coming back by itself);
* answers a ground station's selection with the tracker's real outcome (ACCEPTED, or DENIED plus a reason);
* sends a velocity + yaw-rate setpoint (and gimbal command) only when the controller produced one this frame;
  when the follow logic says "send nothing" it tells the link to brake once and go silent;
* reports state transitions as STATUSTEXT and the tracking state as CAMERA_TRACKING_IMAGE_STATUS;
* measures per-stage latency and writes the flight record and the optional annotated video.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Optional


from app.flight_record import FlightRecorder
from app.frame_sources import Frame
from app.mavlink.camera_tracking import StopTrackingRequest, TrackingStatus, TrackPointRequest, TrackRectangleRequest
from app.telemetry_adapter import vehicle_telemetry
from control.command import CommandMode, FollowCommand
from control.follow import Follower, FollowStep
from control.state_machine import FollowState
from control.telemetry import VehicleTelemetry
from tracker.errors import TrackerInputError
from tracker.interface import Tracker, TrackResult

log = logging.getLogger(__name__)

PRIOR_POLICIES = ("never", "coasting", "coasting_or_fast", "always")


@dataclass
class LoopConfig:
    """Options of the follow loop.

    Attributes:
        prior_policy: when the filter's prediction re-centres the tracker's search (``never``, ``coasting``,
            ``coasting_or_fast`` (default), ``always``).
        fast_motion_px_s: image speed of the filtered box centre (pixels/s) above which the motion counts
            as fast for ``coasting_or_fast``.
        point_box_size_px: side of the box (pixels) made from a ground station's TRACK_POINT without radius.
        camera_timeout_s: no new frame for this long (seconds) = camera failure (follow aborts, vehicle brakes).
        offer_offboard: PX4: stream zero setpoints while tracking outside OFFBOARD so the pilot can switch.

    The camera mount (gimbal or fixed, and the fixed pitch) is the control configuration's ``camera`` table; a
    vehicle that reports no gimbal is flown with the fixed mount.
    """

    prior_policy: str = "coasting_or_fast"
    fast_motion_px_s: float = 150.0
    point_box_size_px: float = 64.0
    camera_timeout_s: float = 1.0
    offer_offboard: bool = True

    def __post_init__(self) -> None:
        if self.prior_policy not in PRIOR_POLICIES:
            raise ValueError(f"loop.prior_policy must be one of {', '.join(PRIOR_POLICIES)}, got {self.prior_policy!r}")
        for name in ("fast_motion_px_s", "point_box_size_px", "camera_timeout_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"loop.{name} must be a positive number, got {v!r}")


@dataclass(frozen=True)
class LoopStep:
    """What one frame produced: the tracker result (or None), the follow step, what was sent, latencies (ms)."""

    frame_index: int
    t_s: float
    track: Optional[TrackResult]
    follow: FollowStep
    sent_setpoint: bool
    sent_gimbal: bool
    latency_ms: dict[str, float]


#: ``(camera_ok, capture_monotonic_s)`` -> the control snapshot; ``capture_monotonic_s`` is the frame's capture time
#: (``time.monotonic()`` seconds; None without a frame or a capture time): the pose is taken as it was then.
TelemetryProvider = Callable[[bool, Optional[float]], VehicleTelemetry]


class FollowLoop:
    """Ties tracker, follower and (optionally) the autopilot link together, frame by frame."""

    def __init__(self, tracker: Tracker, follower: Follower, link: Any = None,
                 telemetry: Optional[TelemetryProvider] = None, config: Optional[LoopConfig] = None,
                 recorder: Optional[FlightRecorder] = None, video: Any = None) -> None:
        if link is None and telemetry is None:
            raise ValueError("FollowLoop needs a link or a telemetry provider")
        self.tracker = tracker
        self.follower = follower
        self.link = link
        self.config = config or LoopConfig()
        self.recorder = recorder
        self.video = video
        self._telemetry = telemetry or self._link_telemetry
        self.tracking = False
        self._mode_ok_prev = False
        self._last_track: Optional[TrackResult] = None
        self.frames = 0
        self.setpoints_sent = 0
        self.gimbal_errors = 0
        self._gimbal_warned = False
        self._image_size: Optional[tuple[int, int]] = None  # (width, height) px of the last frame
        self.last_select_error: Optional[str] = None
        if link is not None and not getattr(link.gimbal, "present", True) and not follower.fixed_camera:
            log.warning("the vehicle reports no gimbal: following with a camera fixed at %.0f deg to the body "
                        "(camera.fixed_pitch_deg)", follower.config.camera.fixed_pitch_deg)
            follower.use_fixed_camera()
        if link is not None and link.cfg.camera_tracking.enabled:
            # ground-station selections are ACKed with the tracker's real outcome (see _gcs_events)
            link.camera_tracking.defer_selection_acks(self.config.camera_timeout_s + 0.5)

    # ------------------------------------------------------------------ inputs
    def _link_telemetry(self, camera_ok: bool, capture_monotonic_s: Optional[float] = None) -> VehicleTelemetry:
        """The link's telemetry, with the vehicle's and the camera's pose as reported when the frame was captured
        (``capture_monotonic_s``; None: the latest): the box the tracker found is where the target was in *that*
        image, and a camera fixed to the body may have pitched by degrees while the tracker ran."""
        camera = self.follower.config.camera
        snapshot = (self.link.telemetry if capture_monotonic_s is None
                    else self.link.telemetry_at(capture_monotonic_s))
        return vehicle_telemetry(snapshot, self.link.follow_mode, self.link.heartbeat_overdue_s, camera_ok,
                                 camera.fixed_pitch_rad, fixed_camera=self.follower.fixed_camera)

    def select_target(self, frame: Frame, box_xywh: tuple[float, float, float, float], source: str = "command line") -> bool:
        """Start tracking ``box_xywh`` (pixels) in ``frame``. Returns False (and reports ERROR) if rejected;
        :attr:`last_select_error` then says why. A rejected box leaves the previous target (if any) tracked."""
        error = self._start_tracking(frame, box_xywh, source)
        self.last_select_error = error
        return error is None

    def _start_tracking(self, frame: Frame, box_xywh: tuple[float, float, float, float], source: str) -> Optional[str]:
        try:
            self.tracker.initialize(frame.image, box_xywh)
        except TrackerInputError as exc:
            error = str(exc)
        except Exception as exc:  # a tracker that cannot start on a box is a rejected request, never a crash
            log.exception("tracker %s failed to start on %s", getattr(self.tracker, "name", "?"), box_xywh)
            error = f"tracker failed to start: {type(exc).__name__}: {exc}"
        else:
            error = None
        if error is not None:
            log.warning("target selection from %s rejected: %s", source, error)
            if not self.tracking:
                self._set_tracking_status("ERROR", None, frame)
            if self.recorder:
                self.recorder.event(frame.timestamp_s, "select_rejected", error, box_xywh=list(box_xywh))
            return error
        if self.follower.state in (FollowState.ACQUIRING, FollowState.FOLLOWING, FollowState.COASTING, FollowState.LOST):
            self.follower.stop(frame.timestamp_s, "new target selected")
        self.tracking = True
        self._last_track = None
        self._mode_ok_prev = False  # engage on the next frame if the vehicle is already in the follow mode
        if self.recorder:
            self.recorder.event(frame.timestamp_s, "select", f"from {source}", box_xywh=list(box_xywh))
        self._statustext(f"tracking target from {source}")
        return None

    def stop_target(self, t_s: float, reason: str) -> None:
        """Stop tracking and following (the link brakes once and goes silent)."""
        self.tracking = False
        self.follower.stop(t_s, reason)
        if self.link is not None:
            self.link.stop_commanding(reason)
        if self.recorder:
            self.recorder.event(t_s, "stop", reason)
        self._set_tracking_status("IDLE", None, None)

    def _gcs_events(self, frame: Frame) -> None:
        if self.link is None or not self.link.cfg.camera_tracking.enabled:
            return
        server = self.link.camera_tracking
        q = server.events
        while not q.empty():
            ev = q.get_nowait()
            h, w = frame.image.shape[:2]
            src = f"ground station {ev.source_system}"
            if isinstance(ev, (TrackRectangleRequest, TrackPointRequest)):
                if not server.take(ev):
                    continue  # not taken in time: the ground station got TEMPORARILY_REJECTED already
                if isinstance(ev, TrackRectangleRequest):
                    box = (ev.top_left_x * w, ev.top_left_y * h, (ev.bottom_right_x - ev.top_left_x) * w,
                           (ev.bottom_right_y - ev.top_left_y) * h)
                else:
                    side = 2 * ev.radius * w if ev.radius > 0 else self.config.point_box_size_px
                    box = (ev.x * w - side / 2, ev.y * h - side / 2, side, side)
                accepted = self.select_target(frame, box, src)
                server.resolve(ev, accepted, self.last_select_error or "")
            elif isinstance(ev, StopTrackingRequest):
                self.stop_target(frame.timestamp_s, f"stop requested by {src}")

    def _prior(self, t_s: float) -> Optional[tuple[float, float, float, float]]:
        policy = self.config.prior_policy
        if policy == "never" or not self.follower.filter.initialized:
            return None
        state = self.follower.state
        use = policy == "always" or state in (FollowState.COASTING,)
        if policy == "coasting_or_fast" and not use:
            vx, vy = self.follower.filter.velocity_px_s
            use = math.hypot(vx, vy) > self.config.fast_motion_px_s
        return self.follower.prior_box(t_s) if use else None

    # ------------------------------------------------------------------ one frame
    def process(self, frame: Optional[Frame], t_s: Optional[float] = None) -> LoopStep:
        """Handle one frame (``None``: the camera delivered nothing in time; ``t_s`` then gives the time)."""
        t0 = time.monotonic()
        camera_ok = frame is not None
        t = frame.timestamp_s if frame is not None else float(t_s if t_s is not None else 0.0)
        capture_to_tracker = 0.0
        if frame is not None and frame.capture_monotonic_s is not None:
            capture_to_tracker = max(0.0, (t0 - frame.capture_monotonic_s) * 1e3)
        if frame is not None:
            self._gcs_events(frame)
        result: Optional[TrackResult] = None
        if frame is not None and self.tracking:
            prior = self._prior(t)
            try:
                result = self.tracker.track(frame.image, prior_box=prior)
            except TrackerInputError:
                result = self.tracker.track(frame.image) if prior is not None else None
            self._last_track = result
        t1 = time.monotonic()
        telemetry = self._telemetry(camera_ok, frame.capture_monotonic_s if frame is not None else None)
        if telemetry.link_ok:
            # Engage on an *entry* into the follow mode (or a new target selection, which clears
            # _mode_ok_prev). While the link is down the last mode seen is kept: coming back in the same
            # mode after a link loss is not an entry, so following never re-engages by itself.
            mode_ok = telemetry.pilot_mode_ok
            if (self.tracking and mode_ok and not self._mode_ok_prev
                    and self.follower.state in (FollowState.IDLE, FollowState.ABORTED)):
                if self.link is not None:
                    self.link.start_following()
                self.follower.start(t)
                if self.recorder:
                    self.recorder.event(t, "engage", "follow engaged: target tracked and vehicle in the follow mode")
            self._mode_ok_prev = mode_ok
        box = result.box_xywh if result is not None else None
        score = result.score if result is not None else 0.0
        image_size = (frame.image.shape[1], frame.image.shape[0]) if frame is not None else self._image_size
        if frame is not None:
            self._image_size = image_size
        step = self.follower.step(t, box, score, telemetry, image_size=image_size)
        t2 = time.monotonic()
        sent_sp, sent_gimbal = self._send(step, t)
        for tr in step.transitions:
            self._on_transition(tr)
        self._publish_tracking(step, frame)
        t3 = time.monotonic()
        filter_ms = min(self.follower.last_filter_ms, (t2 - t1) * 1e3)
        latency = {"capture_to_tracker": capture_to_tracker, "tracker": (t1 - t0) * 1e3,
                   "filter_controller": (t2 - t1) * 1e3, "filter": filter_ms,
                   "controller": (t2 - t1) * 1e3 - filter_ms, "send": (t3 - t2) * 1e3}
        latency["total"] = capture_to_tracker + (t3 - t0) * 1e3
        out = LoopStep(frame.index if frame is not None else -1, t, result, step, sent_sp, sent_gimbal, latency)
        self.frames += 1
        if self.recorder is not None:
            self.recorder.frame(self._record(out, frame, telemetry))
        if self.video is not None and frame is not None:
            self._annotate(frame, out)
        return out

    def _send(self, step: FollowStep, t_s: float) -> tuple[bool, bool]:
        cmd = step.command
        link = self.link
        if link is None:
            return False, False
        if cmd.mode is CommandMode.NONE:
            if link.following:
                link.stop_commanding(cmd.reason or "follow logic stopped commanding")
            elif self.tracking and self.config.offer_offboard:
                link.offer_offboard()
            return False, False
        sent = link.send_velocity_body(cmd.vx_body_m_s, cmd.vy_body_m_s, cmd.vz_body_m_s, cmd.yaw_rate_rad_s)
        if sent:
            self.setpoints_sent += 1
        gimbal = False
        if sent and cmd.gimbal_mode in ("rate", "angle") and getattr(link.gimbal, "present", True):  # fixed camera: none
            try:
                if cmd.gimbal_mode == "rate":
                    link.gimbal.set_rates(cmd.gimbal_pitch_rate_rad_s, cmd.gimbal_yaw_rate_rad_s, time_s=t_s)
                else:
                    link.gimbal.set_angles(cmd.gimbal_pitch_rad, cmd.gimbal_yaw_rad)
                gimbal = True
            except Exception as exc:  # no gimbal discovered / protocol refused: follow without it
                self.gimbal_errors += 1
                if not self._gimbal_warned:
                    self._gimbal_warned = True
                    log.warning("gimbal command not sent: %s", exc)
        return sent, gimbal

    def _on_transition(self, tr: Any) -> None:
        log.info("follow: %s", tr)
        if self.link is not None:
            self.link.report_transition(tr.from_state.value, tr.to_state.value, tr.reason)

    def _statustext(self, text: str) -> None:
        if self.link is not None:
            self.link.send_statustext(text)

    def _set_tracking_status(self, status: str, box: Optional[tuple[float, float, float, float]],
                             frame: Optional[Frame]) -> None:
        if self.link is None or not self.link.cfg.camera_tracking.enabled:
            return
        norm = None
        if box is not None and frame is not None:
            h, w = frame.image.shape[:2]
            x, y, bw, bh = box
            norm = (min(max(x / w, 0.0), 1.0), min(max(y / h, 0.0), 1.0), min(max((x + bw) / w, 0.0), 1.0),
                    min(max((y + bh) / h, 0.0), 1.0))
        self.link.camera_tracking.set_status(TrackingStatus[status], norm)

    def _publish_tracking(self, step: FollowStep, frame: Optional[Frame]) -> None:
        if not self.tracking:
            return
        state = step.state
        box = step.box_xywh or (self._last_track.box_xywh if self._last_track else None)
        if state is FollowState.COASTING:
            self._set_tracking_status("COASTING", box, frame)
        elif state is FollowState.LOST:
            self._set_tracking_status("ERROR", None, frame)
        else:
            self._set_tracking_status("ACTIVE", box, frame)

    # ------------------------------------------------------------------ outputs
    def _record(self, out: LoopStep, frame: Optional[Frame], telemetry: VehicleTelemetry) -> dict[str, Any]:
        st = out.follow
        r = out.track
        rec: dict[str, Any] = {
            "frame": out.frame_index, "t_s": out.t_s, "latency_ms": out.latency_ms,
            "tracker": {"active": self.tracking, "box_xywh": list(r.box_xywh) if r else None,
                        "score": r.score if r else None, "selected_block": r.selected_block if r else None,
                        "prior_used": r.prior_used if r else False},
            "follow": follow_step_to_dict(st),
            "command": command_to_dict(st.command),
            "sent": {"setpoint": out.sent_setpoint, "gimbal": out.sent_gimbal},
            "telemetry": dataclasses.asdict(telemetry),
        }
        if frame is not None and frame.truth is not None:
            rec["truth"] = frame.truth
        return rec

    def _annotate(self, frame: Frame, out: LoopStep) -> None:
        st = out.follow
        box = out.track.box_xywh if out.track else (0.0, 0.0, 0.0, 0.0)
        cmd = st.command
        text = (f"t {out.t_s:6.1f}s {st.state.value:<9} score {out.track.score if out.track else 0:.2f} "
                f"vx {cmd.vx_body_m_s:+.1f} yaw {math.degrees(cmd.yaw_rate_rad_s):+.0f}deg/s")
        gt = frame.truth.get("box_xywh") if frame.truth else None
        self.video.write(frame.image, box, text, tuple(gt) if gt else None)

    def shutdown(self, t_s: float, reason: str) -> None:
        """Stop following, brake once, release the gimbal (the caller closes record and video)."""
        self.follower.stop(t_s, reason)
        if self.link is not None:
            self.link.stop_commanding(reason)
            try:
                self.link.gimbal.release()
            except Exception as exc:  # no gimbal in control: nothing to release
                log.debug("gimbal release: %s", exc)
            self._set_tracking_status("IDLE", None, None)


def follow_step_to_dict(step: FollowStep) -> dict[str, Any]:
    """The flight record's ``follow`` block of one step: state, filtered box (px), coasting, transitions."""
    upd = step.filter_update
    return {"state": step.state.value, "box_xywh": list(step.box_xywh) if step.box_xywh else None,
            "coast_time_s": step.coast_time_s, "position_std_px": step.position_std_px,
            "filter_accepted": upd.accepted if upd is not None else None,
            "transitions": [{"from": tr.from_state.value, "to": tr.to_state.value, "reason": tr.reason,
                             "t_s": tr.t_s} for tr in step.transitions]}


def command_to_dict(cmd: FollowCommand) -> dict[str, Any]:
    """The command's fields as plain JSON-able values (``mode`` as its string value)."""
    d = dataclasses.asdict(cmd)
    d["mode"] = cmd.mode.value
    return d
