"""``AutopilotLink``: the app's MAVLink connection to a PX4 or ArduPilot vehicle.

One I/O thread receives and dispatches every message (telemetry, COMMAND_ACK, camera-tracking
commands), sends the 1 Hz HEARTBEATs (onboard controller, component 191, and camera, component 100),
publishes CAMERA_TRACKING_IMAGE_STATUS, watches the link and the safety gate, and sends the single
brake when the app stops producing setpoints. Setpoints and commands are sent from the caller's thread.

Safety rules implemented here:

* setpoints are sent only through :meth:`AutopilotLink.send_velocity_body`, i.e. only when the
  controller produced a fresh one, and only while :attr:`can_command` is true (armed, airborne, in the
  follow mode, link alive);
* no fresh setpoint for ``setpoint_timeout_s`` -> one explicit zero-velocity setpoint (brake), then
  silence: the autopilot's own timeout (GUID_TIMEOUT / COM_OF_LOSS_T) stays the last safety net;
* a mode change by the pilot, disarm, landing or link loss while following ends following at once
  (an ``aborted`` :class:`FollowEvent`); it resumes only after an explicit :meth:`start_following`;
* link loss = the autopilot's HEARTBEAT is overdue (:attr:`AutopilotLink.heartbeat_overdue_s`: expected
  arrival from the measured interval plus a margin, at most ``link_timeout_s``): from then on no setpoint
  is sent (the gate is closed for the next one), and one zero-velocity setpoint is sent at detection as a
  best-effort brake (the uplink may still work when only the downlink failed);
* the link never arms, takes off or changes mode: it has no code path for it (the simulation harnesses
  do it with :class:`sim_replay.flights.simulation_commands.SimulationCommands`).
"""
from __future__ import annotations

import dataclasses
import logging
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from app.mavlink.dialect import mav, mavutil
from app.mavlink.camera_tracking import CameraTrackingServer
from app.mavlink.commands import CommandAck, CommandSender
from app.mavlink.config import LinkConfig
from app.mavlink.errors import CommandRejected, CommandTimeout, DiscoveryTimeout, LinkConfigError, LinkError
from app.mavlink.gimbal import GimbalControl
from app.mavlink.modes import AutopilotKind
from app.mavlink.safety import GateStatus, evaluate_gate, follow_mode_for, is_airborne
from app.mavlink.setpoints import VelocitySetpoint, clamp_setpoint, encode_velocity_setpoint
from app.mavlink.signing import install_verify_first_signing, load_signing_key, signing_timestamp_now
from app.mavlink.telemetry import Telemetry, TelemetryHistory, update_telemetry

log = logging.getLogger(__name__)


@dataclass
class LinkStats:
    """Counters of the link (monotonic, for logs and health checks)."""

    messages_received: int = 0
    bad_data: int = 0
    receive_errors: int = 0
    unexpected_messages: int = 0
    send_errors: int = 0
    heartbeats_sent: int = 0
    setpoints_sent: int = 0
    setpoints_refused: int = 0
    brakes_sent: int = 0
    signature_rejected: int = 0


@dataclass(frozen=True)
class FollowEvent:
    """Something that ended or paused commanding: ``kind`` is ``aborted``, ``stopped`` or ``brake``."""

    kind: str
    reason: str
    time_s: float


@dataclass(frozen=True)
class SentSetpoint:
    """A setpoint the link put on the wire (``kind`` ``setpoint``, ``brake`` or ``offer``); time is
    ``time.monotonic()``."""

    time_s: float
    kind: str
    setpoint: VelocitySetpoint


@dataclass
class _Waiter:
    msg_type: str
    event: threading.Event = field(default_factory=threading.Event)
    msg: Any = None


class AutopilotLink:
    """MAVLink 2 link to one autopilot. Build it with :meth:`connect`; close it with :meth:`close`."""

    def __init__(self, cfg: LinkConfig) -> None:
        self.cfg = cfg
        key = load_signing_key(cfg.signing.key_file) if cfg.signing.key_file else None
        try:
            self._conn: Any = mavutil.mavlink_connection(cfg.url, baud=cfg.baud, source_system=cfg.system_id,
                                                         source_component=cfg.component_id, autoreconnect=True)
        except Exception as exc:  # pymavlink raises many types for a bad URL / busy port / missing device
            raise LinkConfigError(f"mavlink config: url = {cfg.url!r}: cannot open the connection: {exc}") from None
        self.encoder: Any = self._conn.mav
        self._camera_encoder: Any = mav.MAVLink(self._conn, srcSystem=cfg.system_id,
                                                srcComponent=cfg.camera_tracking.camera_component)
        self.signing_enabled = key is not None
        if key is not None:
            accept = cfg.signing.accept_unsigned
            for i, enc in enumerate((self.encoder, self._camera_encoder)):
                enc.signing.secret_key = key
                enc.signing.sign_outgoing = True
                enc.signing.allow_unsigned_callback = lambda _mav, _msg_id: accept
                enc.signing.link_id = (cfg.signing.link_id + i) % 256
                enc.signing.timestamp = signing_timestamp_now()
            install_verify_first_signing(self.encoder)  # the parser: verify, then advance stream timestamps
        self.stats = LinkStats()
        self._send_lock = threading.Lock()
        self._state_lock = threading.RLock()
        self._telemetry = Telemetry()
        self._history = TelemetryHistory()
        self._start_s = time.monotonic()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._discovered = threading.Event()
        self._waiters: list[_Waiter] = []
        self._next_heartbeat_s = 0.0
        self._engaged = False
        self._latched_reason: str | None = None
        self._last_fresh_s: float | None = None
        self._braked = True
        self._last_bad_log_s = 0.0
        self._heartbeat_arrivals: deque[float] = deque(maxlen=9)  # time.monotonic() of autopilot HEARTBEATs
        self.events: "queue.Queue[FollowEvent]" = queue.Queue(maxsize=1000)
        self.sent_setpoints: deque[SentSetpoint] = deque(maxlen=10000)
        self.stream_results: dict[str, str] = {}
        #: The autopilot's STATUSTEXT messages: (``time.monotonic()`` s, MAV_SEVERITY, text), the last 200; also
        #: logged (WARNING and worse as warnings), since they carry the reasons of failsafes and refusals.
        self.statustexts: deque[tuple[float, int, str]] = deque(maxlen=200)
        self.commands = CommandSender(self.send_message, self.encoder, cfg.command_timeout_s, cfg.command_retries)
        self.gimbal = GimbalControl(self, cfg.gimbal)
        self.camera_tracking = CameraTrackingServer(cfg.camera_tracking, cfg.system_id, self._send_as_camera,
                                                    self._camera_encoder)

    # ------------------------------------------------------------------ construction
    @classmethod
    def connect(cls, url: str | None = None, config: LinkConfig | None = None, *, request_streams: bool = True,
                discover_gimbal: bool = True) -> "AutopilotLink":
        """Open the connection, wait for the autopilot's HEARTBEAT, request streams and discover the gimbal.

        ``url`` overrides ``config.url``. Raises :class:`DiscoveryTimeout` when no autopilot answers.
        """
        cfg = config or LinkConfig()
        if url is not None:
            cfg = dataclasses.replace(cfg, url=url)
        link = cls(cfg)
        try:
            link.start()
            link.wait_for_autopilot()
            if request_streams:
                link.request_streams()
            if discover_gimbal:
                try:
                    link.gimbal.discover()
                except (LinkError, CommandRejected) as exc:
                    log.warning("gimbal discovery failed: %s", exc)
        except BaseException:
            link.close()
            raise
        return link

    def start(self) -> None:
        """Start the I/O thread (``connect`` does this)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._io_loop, name="mavlink-link", daemon=True)
            self._thread.start()

    def close(self) -> None:
        """Stop the I/O thread and close the connection."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        try:
            self._conn.close()
        except OSError:
            pass

    def __enter__(self) -> "AutopilotLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_for_autopilot(self, timeout_s: float | None = None) -> Telemetry:
        """Block until the autopilot's HEARTBEAT (configured sysid/compid) arrived."""
        timeout = self.cfg.discovery_timeout_s if timeout_s is None else timeout_s
        if not self._discovered.wait(timeout):
            raise DiscoveryTimeout(f"no HEARTBEAT from autopilot system {self.cfg.target_system} component "
                                   f"{self.cfg.target_component} on {self.cfg.url} within {timeout} s")
        t = self.telemetry
        log.info("autopilot found: %s, mode %s, %s", t.autopilot.value if t.autopilot else "?", t.mode,
                 "armed" if t.armed else "disarmed")
        return t

    # ------------------------------------------------------------------ state
    @property
    def telemetry(self) -> Telemetry:
        """The latest telemetry snapshot (immutable; ``snapshot_time_s`` is now)."""
        with self._state_lock:
            return dataclasses.replace(self._telemetry, snapshot_time_s=time.monotonic())

    def telemetry_at(self, time_s: float) -> Telemetry:
        """The latest telemetry snapshot with the vehicle's and the gimbal's pose (attitude, position, velocity,
        gimbal angles) as last reported at ``time_s`` (``time.monotonic()`` seconds, e.g. a frame's capture time;
        the last 2 s are kept); mode, arming and heartbeat are the latest. ``snapshot_time_s`` is now."""
        with self._state_lock:
            return dataclasses.replace(self._history.at(time_s, self._telemetry), snapshot_time_s=time.monotonic())

    @property
    def autopilot(self) -> AutopilotKind | None:
        """ArduPilot / PX4 / other, once discovered."""
        return self._telemetry.autopilot

    @property
    def follow_mode(self) -> str | None:
        """The mode in which the app may command (configured, or GUIDED / OFFBOARD)."""
        return follow_mode_for(self._telemetry, self.cfg.follow_mode)

    @property
    def heartbeat_interval_s(self) -> float | None:
        """Measured interval of the autopilot's HEARTBEATs (median of the last 8, real seconds), or None
        before three have arrived."""
        with self._state_lock:
            times = list(self._heartbeat_arrivals)
        if len(times) < 3:
            return None
        gaps = sorted(b - a for a, b in zip(times, times[1:]))
        return gaps[len(gaps) // 2]

    @property
    def heartbeat_overdue_s(self) -> float:
        """HEARTBEAT age (seconds) from which the link counts as lost: the measured interval times
        ``1 + heartbeat_missed_allowed`` plus ``heartbeat_margin_s``, at most ``link_timeout_s``."""
        interval = self.heartbeat_interval_s
        if interval is None:
            return self.cfg.link_timeout_s
        return min(self.cfg.link_timeout_s, interval * (1 + self.cfg.heartbeat_missed_allowed)
                   + self.cfg.heartbeat_margin_s)

    @property
    def link_alive(self) -> bool:
        """True while the autopilot's HEARTBEAT is not overdue (:attr:`heartbeat_overdue_s`)."""
        return self.telemetry.heartbeat_age_s <= self.heartbeat_overdue_s

    def _conditions(self) -> GateStatus:
        return evaluate_gate(self.telemetry, self.cfg.follow_mode, self.heartbeat_overdue_s,
                             self.cfg.airborne_min_relative_alt_m)

    @property
    def can_command(self) -> GateStatus:
        """The safety gate (truthy when setpoints may be sent), with the reason when not."""
        with self._state_lock:
            if self._latched_reason is not None:
                return GateStatus(False, f"{self._latched_reason}; call start_following() to resume")
        return self._conditions()

    @property
    def following(self) -> bool:
        """True after a setpoint was sent and until following ended (abort / stop)."""
        return self._engaged

    def start_following(self) -> GateStatus:
        """Clear an earlier abort/stop so setpoints are accepted again (if the gate conditions hold)."""
        status = self._conditions()
        if status.ok:
            with self._state_lock:
                self._latched_reason = None
        return status

    # ------------------------------------------------------------------ sending
    def send_message(self, msg: Any) -> None:
        """Send a message as the onboard controller (component ``component_id``)."""
        self._send_with(self.encoder, msg)

    def _send_as_camera(self, msg: Any) -> None:
        self._send_with(self._camera_encoder, msg)

    def _send_with(self, encoder: Any, msg: Any) -> None:
        with self._send_lock:
            try:
                encoder.send(msg)
            except OSError as exc:
                self.stats.send_errors += 1
                log.debug("send failed: %s", exc)

    def command(self, command: int, params: list[float] | tuple[float, ...] = (), *,
                target_component: int | None = None, timeout_s: float | None = None,
                retries: int | None = None) -> CommandAck:
        """COMMAND_LONG to the autopilot, waiting for ACCEPTED (see :class:`CommandSender`)."""
        tc = self.cfg.target_component if target_component is None else target_component
        return self.commands.command(self.cfg.target_system, tc, command, params, timeout_s, retries)

    def command_no_wait(self, command: int, params: list[float] | tuple[float, ...] = ()) -> None:
        """COMMAND_LONG sent once; its ACK is not waited for (streamed commands such as mount control)."""
        self.commands.send_no_wait(self.cfg.target_system, self.cfg.target_component, command, params)

    def set_message_interval(self, message_name: str, rate_hz: float) -> CommandAck:
        """MAV_CMD_SET_MESSAGE_INTERVAL for a message by name; ``rate_hz`` 0 disables the stream."""
        msg_id = getattr(mav, f"MAVLINK_MSG_ID_{message_name}", None)
        if msg_id is None:
            raise ValueError(f"unknown MAVLink message name {message_name!r}")
        interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        return self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, [msg_id, interval_us])

    def request_streams(self) -> dict[str, str]:
        """Ask for every stream in ``stream_rates_hz``; returns name -> ``ok`` or the error (also logged)."""
        for name, rate in self.cfg.stream_rates_hz.items():
            if rate <= 0:
                continue
            try:
                self.set_message_interval(name, rate)
                self.stream_results[name] = "ok"
            except (CommandRejected, CommandTimeout) as exc:
                self.stream_results[name] = str(exc)
                log.warning("stream %s at %.1f Hz not set: %s", name, rate, exc)
        return dict(self.stream_results)

    def request_message(self, message_name: str, timeout_s: float = 2.0) -> Any | None:
        """MAV_CMD_REQUEST_MESSAGE to the autopilot; the message, or ``None`` if refused or not answered."""
        msg_id = getattr(mav, f"MAVLINK_MSG_ID_{message_name}")
        waiter = _Waiter(message_name)
        with self._state_lock:
            self._waiters.append(waiter)
        deadline = time.monotonic() + timeout_s
        try:
            try:
                self.command(mav.MAV_CMD_REQUEST_MESSAGE, [msg_id], timeout_s=min(timeout_s, self.cfg.command_timeout_s),
                             retries=1)
            except (CommandRejected, CommandTimeout) as exc:
                log.info("request for %s: %s", message_name, exc)
                return waiter.msg
            waiter.event.wait(max(0.0, deadline - time.monotonic()))
            return waiter.msg
        finally:
            with self._state_lock:
                self._waiters.remove(waiter)

    def send_statustext(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT (at most 50 characters are sent) from the onboard controller component."""
        self.send_message(self.encoder.statustext_encode(severity, text.encode("utf-8")[:50], 0, 0))

    def report_transition(self, old_state: str, new_state: str, detail: str = "") -> None:
        """STATUSTEXT for a follow state-machine transition, e.g. ``follow: tracking -> lost``."""
        text = f"follow: {old_state} -> {new_state}" + (f" ({detail})" if detail else "")
        severity = mav.MAV_SEVERITY_WARNING if new_state in ("aborted", "lost", "error") else mav.MAV_SEVERITY_INFO
        self.send_statustext(text, severity)

    # ------------------------------------------------------------------ setpoints
    def _boot_ms(self) -> int:
        return int((time.monotonic() - self._start_s) * 1000)

    def _put_setpoint(self, sp: VelocitySetpoint, kind: str) -> None:
        msg = encode_velocity_setpoint(self.encoder, self._telemetry.autopilot, self._boot_ms(),
                                       self.cfg.target_system, self.cfg.target_component, sp)
        self.send_message(msg)
        self.sent_setpoints.append(SentSetpoint(time.monotonic(), kind, sp))
        if kind == "brake":
            self.stats.brakes_sent += 1
        elif kind == "setpoint":
            self.stats.setpoints_sent += 1

    def send_velocity_body(self, vx_m_s: float, vy_m_s: float, vz_m_s: float, yaw_rate_rad_s: float) -> bool:
        """Send one fresh body-frame (FRD) velocity setpoint: forward, right, down m/s; yaw rate rad/s (cw +).

        Values are clamped to ``limits``. Returns False (and sends nothing) when the safety gate is closed;
        :attr:`can_command` says why. Raises ``ValueError`` for NaN / infinite values.
        """
        sp = clamp_setpoint(VelocitySetpoint(vx_m_s, vy_m_s, vz_m_s, yaw_rate_rad_s), self.cfg.limits)
        with self._state_lock:
            gate = self.can_command
            if not gate.ok:
                self.stats.setpoints_refused += 1
                if self._engaged and not self._abort_if_link_lost():  # detected here first: end following now
                    self._check_abort()
                return False
            self._engaged = True
            self._braked = False
            self._last_fresh_s = time.monotonic()
            self._put_setpoint(sp, "setpoint")
        return True

    def offer_offboard(self) -> bool:
        """PX4 only: send a zero-velocity setpoint while *not* in OFFBOARD, so the pilot can switch to it.

        PX4 refuses OFFBOARD unless setpoints already stream (>2 Hz for about 1 s) and ignores them in
        other modes, so this is harmless: call it every cycle while ready to follow. Sent only when the
        link is alive and the vehicle is armed and airborne. Returns whether a setpoint was sent.
        """
        t = self.telemetry
        if t.autopilot is not AutopilotKind.PX4 or t.mode == "OFFBOARD" or not t.armed:
            return False
        if t.heartbeat_age_s > self.heartbeat_overdue_s or not is_airborne(t, self.cfg.airborne_min_relative_alt_m):
            return False
        self._put_setpoint(VelocitySetpoint(0.0, 0.0, 0.0, 0.0), "offer")
        return True

    def brake(self) -> bool:
        """Send one zero-velocity, zero-yaw-rate setpoint now (if the gate is open). Returns whether sent."""
        with self._state_lock:
            if not self.can_command.ok:
                return False
            self._put_setpoint(VelocitySetpoint(0.0, 0.0, 0.0, 0.0), "brake")
            self._braked = True
            self._last_fresh_s = None
        return True

    def stop_commanding(self, reason: str) -> None:
        """End following: brake once (if still allowed), then send nothing until :meth:`start_following`."""
        with self._state_lock:
            if self._engaged and not self._braked:
                self.brake()
            self._end_following("stopped", reason)

    def _end_following(self, kind: str, reason: str) -> None:
        with self._state_lock:
            self._engaged = False
            self._last_fresh_s = None
            self._braked = True
            self._latched_reason = f"following {kind}: {reason}"
        log.warning("following %s: %s", kind, reason)
        self._emit(FollowEvent(kind, reason, time.monotonic()))

    def _emit(self, event: FollowEvent) -> None:
        try:
            self.events.put_nowait(event)
        except queue.Full:
            log.warning("follow event queue full; dropped %s", event)

    # ------------------------------------------------------------------ I/O thread
    def _io_loop(self) -> None:
        conn = self._conn
        while not self._stop.is_set():
            try:
                msg = conn.recv_msg()
            except Exception as exc:  # malformed input must never kill the link
                self.stats.receive_errors += 1
                self._log_bad(f"receive error: {exc!r}")
                msg = None
            if msg is not None:
                try:
                    self._dispatch(msg)
                except Exception:
                    self.stats.receive_errors += 1
                    log.exception("error handling %s", msg.get_type())
            else:
                try:
                    conn.select(0.01)
                except Exception:
                    time.sleep(0.01)
            try:
                self._periodic(time.monotonic())
            except Exception:
                log.exception("error in link periodic tasks")

    def _log_bad(self, text: str) -> None:
        now = time.monotonic()
        if now - self._last_bad_log_s > 5.0:
            self._last_bad_log_s = now
            log.warning("%s (bad frames so far: %d, receive errors: %d)", text, self.stats.bad_data,
                        self.stats.receive_errors)

    def _dispatch(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.stats.bad_data += 1
            if self.signing_enabled:
                s = self.encoder.signing
                self.stats.signature_rejected = s.reject_count + (s.badsig_count if not self.cfg.signing.accept_unsigned
                                                                  else 0)
            self._log_bad(f"malformed MAVLink data: {getattr(msg, 'reason', '')}")
            return
        self.stats.messages_received += 1
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        cfg = self.cfg
        tsys = getattr(msg, "target_system", None)
        tcomp = getattr(msg, "target_component", None)
        if mtype == "COMMAND_LONG" and tsys == cfg.system_id:
            if cfg.camera_tracking.enabled and tcomp == cfg.camera_tracking.camera_component:
                self.camera_tracking.handle_command(msg)
                return
            if tcomp == cfg.component_id:
                self.stats.unexpected_messages += 1
                self.send_message(self.encoder.command_ack_encode(msg.command, mav.MAV_RESULT_UNSUPPORTED, 0, 0,
                                                                  src[0], src[1]))
                return
        if mtype == "COMMAND_ACK":
            if tsys in (cfg.system_id, 0) and tcomp in (cfg.component_id, 0):
                if msg.command == mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:  # streamed, not waited for
                    self.gimbal.on_pitchyaw_ack(msg.result)
                self.commands.on_ack(msg)
            return
        if src != (cfg.target_system, cfg.target_component):
            if mtype != "HEARTBEAT":
                self.stats.unexpected_messages += 1
            return
        if mtype == "HEARTBEAT" and msg.autopilot == mav.MAV_AUTOPILOT_INVALID:
            return
        if mtype == "GIMBAL_MANAGER_STATUS":
            self.gimbal.on_manager_status(msg)
        elif mtype == "STATUSTEXT":
            self._on_statustext(msg)
        with self._state_lock:
            received_s = time.monotonic()
            new = update_telemetry(self._telemetry, msg, received_s)
            if new is not None:
                self._telemetry = new
                self._history.add(received_s, new)
            for w in self._waiters:
                if w.msg_type == mtype and not w.event.is_set():
                    w.msg = msg
                    w.event.set()
        if mtype == "HEARTBEAT":
            with self._state_lock:
                self._heartbeat_arrivals.append(time.monotonic())
            self._discovered.set()
        if mtype in ("HEARTBEAT", "EXTENDED_SYS_STATE"):
            self._check_abort()

    def _on_statustext(self, msg: Any) -> None:
        text = msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else str(msg.text)
        text = text.rstrip("\x00").strip()
        self.statustexts.append((time.monotonic(), int(msg.severity), text))
        level = logging.WARNING if msg.severity <= mav.MAV_SEVERITY_WARNING else logging.INFO
        log.log(level, "autopilot: %s", text)

    def _abort_if_link_lost(self) -> bool:
        """While following: if the HEARTBEAT is overdue, brake once (best effort: the uplink may still work
        when only the downlink failed) and end following. Returns whether the link is lost."""
        with self._state_lock:
            age, overdue = self.telemetry.heartbeat_age_s, self.heartbeat_overdue_s
            if not self._engaged or age <= overdue:
                return False
            self._put_setpoint(VelocitySetpoint(0.0, 0.0, 0.0, 0.0), "brake")
            self._braked = True
            self._end_following("aborted", f"link lost: no HEARTBEAT for {age:.2f} s (overdue after {overdue:.2f} s)")
            return True

    def _check_abort(self) -> None:
        with self._state_lock:
            if not self._engaged:
                return
            status = self._conditions()
            if not status.ok:
                self._end_following("aborted", status.reason)

    def _periodic(self, now: float) -> None:
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + 1.0 / self.cfg.heartbeat_rate_hz
            self.send_message(self.encoder.heartbeat_encode(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID,
                                                            0, 0, mav.MAV_STATE_ACTIVE, 3))
            if self.cfg.camera_tracking.enabled:
                self._send_as_camera(self._camera_encoder.heartbeat_encode(mav.MAV_TYPE_CAMERA,
                                                                           mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                                           mav.MAV_STATE_ACTIVE, 3))
            self.stats.heartbeats_sent += 1
        with self._state_lock:
            if self._engaged and not self._abort_if_link_lost():
                if (not self._braked and self._last_fresh_s is not None
                        and now - self._last_fresh_s > self.cfg.setpoint_timeout_s):
                    age = now - self._last_fresh_s
                    if self.brake():
                        self._emit(FollowEvent("brake", f"no fresh setpoint for {age:.2f} s", now))
                    else:
                        self._check_abort()
        if self.cfg.camera_tracking.enabled:
            self.camera_tracking.periodic(now)

