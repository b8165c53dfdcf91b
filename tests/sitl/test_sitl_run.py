"""``sglafollow run`` (the onboard loop, as a separate process) against ArduPilot Copter SITL and PX4 SITL (SIH)
with a separate ground-station client (issue 14, item 3).

The set-up is a real one: the app talks to the autopilot on its second serial port through a TCP relay the test
can cut (the relay also decodes what the app sends, so the test sees every setpoint), and a pymavlink ground
station on the first port flies the vehicle (GUIDED, arm, take-off: the app never does) and selects the target
with MAV_CMD_CAMERA_TRACK_RECTANGLE, routed by the autopilot to the app's camera component. Checked: follow
engages only once the target is selected in GUIDED; a pilot mode change ends following (no setpoint after it);
on a link cut ArduPilot stops by itself after GUID_TIMEOUT and the app goes silent, and stays silent when the
link returns until the pilot re-enters GUIDED and the ground station selects again.
"""
from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from app.demo_video import generate_demo_clip
from app.mavlink.dialect import mav, mavutil
from app.mavlink.modes import AutopilotKind, custom_mode_for, px4_split_custom_mode
from sim_replay.flights.loopback import free_port
from sim_replay.flights.sitl_process import SitlProcess

pytestmark = [pytest.mark.slow, pytest.mark.sitl]

ROOT = Path(__file__).resolve().parents[2]
GUIDED = custom_mode_for(AutopilotKind.ARDUPILOT, "GUIDED")
LOITER = custom_mode_for(AutopilotKind.ARDUPILOT, "LOITER")


class Relay:
    """A relay app <-> autopilot on 127.0.0.1 that can be cut (bytes dropped both ways) and that decodes the app's
    stream, recording (time, message type) of everything the app sends."""

    def __init__(self) -> None:
        self.cut = False
        self.sent: list[tuple[float, str]] = []
        self.last_setpoint = None  # the last SET_POSITION_TARGET_LOCAL_NED the app sent
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True
        self._stop = False

    def _record(self, data: bytes) -> None:
        """Decode bytes the app sent (the relay passes them on unless cut)."""
        for msg in self._parser.parse_buffer(data) or []:
            self.sent.append((time.monotonic(), msg.get_type()))
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and not self.cut:
                self.last_setpoint = msg
                if any(abs(v) > 1e-6 for v in (msg.vx, msg.vy, msg.vz, msg.yaw_rate)):
                    self.sent.append((time.monotonic(), "MOVING_SETPOINT"))

    def setpoints_since(self, t: float) -> int:
        return sum(1 for ts, kind in self.sent if ts >= t and kind == "SET_POSITION_TARGET_LOCAL_NED")

    def moving_setpoints_since(self, t: float) -> int:
        """Setpoints with any non-zero component (PX4: the app also streams zero 'offers' outside OFFBOARD)."""
        return sum(1 for ts, kind in self.sent if ts >= t and kind == "MOVING_SETPOINT")

    def close(self) -> None:
        self._stop = True


class TcpRelay(Relay):
    """The relay for a TCP serial port of ArduPilot SITL: the app connects to :attr:`port`."""

    def __init__(self, upstream_port: int) -> None:
        super().__init__()
        self.upstream_port = upstream_port
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        app, _ = self.server.accept()
        up = socket.create_connection(("127.0.0.1", self.upstream_port))
        threading.Thread(target=self._pump, args=(up, app, False), daemon=True).start()
        self._pump(app, up, True)

    def _pump(self, src: socket.socket, dst: socket.socket, from_app: bool) -> None:
        while not self._stop:
            try:
                data = src.recv(65536)
            except OSError:
                return
            if not data:
                return
            if from_app:
                self._record(data)
            if self.cut:
                continue
            try:
                dst.sendall(data)
            except OSError:
                return

    def close(self) -> None:
        super().close()
        self.server.close()


class UdpRelay(Relay):
    """The relay for PX4's UDP onboard link: PX4 sends from ``px4_port`` to ``listen_port`` (the relay), the relay
    passes it on to the app listening on ``app_port`` and the app's answers back to PX4."""

    def __init__(self, listen_port: int, px4_port: int, app_port: int) -> None:
        super().__init__()
        self.px4 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.px4.bind(("127.0.0.1", listen_port))
        self.app = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.app.bind(("127.0.0.1", 0))
        self.px4_addr, self.app_addr = ("127.0.0.1", px4_port), ("127.0.0.1", app_port)
        for src, dst, addr, from_app in ((self.px4, self.app, self.app_addr, False),
                                         (self.app, self.px4, self.px4_addr, True)):
            threading.Thread(target=self._pump_udp, args=(src, dst, addr, from_app), daemon=True).start()

    def _pump_udp(self, src: socket.socket, dst: socket.socket, addr: tuple[str, int], from_app: bool) -> None:
        src.settimeout(0.2)
        while not self._stop:
            try:
                data, _ = src.recvfrom(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            if from_app:
                self._record(data)
            if not self.cut:
                dst.sendto(data, addr)

    def close(self) -> None:
        super().close()
        self.px4.close()
        self.app.close()


class GroundStation:
    """A pymavlink ground station (system 255) on the autopilot's first port."""

    def __init__(self, url: str, system_id: int = 1) -> None:
        self.system_id = system_id
        self.conn = mavutil.mavlink_connection(url, source_system=255, source_component=190, autoreconnect=True)
        self._next_heartbeat = 0.0
        deadline = time.monotonic() + 30
        while self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0) is None:
            self._heartbeat()
            assert time.monotonic() < deadline, f"no HEARTBEAT from {url} within 30 s"
        self.acks: list = []
        self.texts: list[str] = []
        self.position = None
        self.mode = None
        self.yaw_rate_rad_s = math.nan
        for msg_id in (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav.MAVLINK_MSG_ID_ATTITUDE):
            self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100_000)

    def _heartbeat(self) -> None:
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self.conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)

    def poll(self, duration_s: float = 0.0) -> None:
        end = time.monotonic() + duration_s
        while True:
            self._heartbeat()
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                if time.monotonic() >= end:
                    return
                time.sleep(0.01)
                continue
            kind = msg.get_type()
            if kind == "COMMAND_ACK":
                self.acks.append((msg.get_srcSystem(), msg.get_srcComponent(), msg.command, msg.result))
            elif kind == "STATUSTEXT":
                self.texts.append(msg.text)
            elif kind == "LOCAL_POSITION_NED":
                self.position = msg
            elif kind == "ATTITUDE":
                self.yaw_rate_rad_s = msg.yawspeed
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.get_srcSystem() == self.system_id:
                self.mode = msg.custom_mode

    def command(self, command: int, *params: float, component: int = 1, timeout_s: float = 5.0) -> int | None:
        """COMMAND_LONG to (the vehicle's system, component); the ACK's result (None without one)."""
        p = list(params) + [0.0] * (7 - len(params))
        for _ in range(3):
            self.acks.clear()
            self.conn.mav.command_long_send(self.system_id, component, command, 0, *p)
            end = time.monotonic() + timeout_s / 3
            while time.monotonic() < end:
                self.poll(0.05)
                for sys_id, comp, cmd, result in self.acks:
                    if sys_id == self.system_id and comp == component and cmd == command:
                        return result
        return None

    def wait(self, predicate, timeout_s: float, what: str) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.poll(0.05)
            if predicate():
                return
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")

    def speed_m_s(self) -> float:
        p = self.position
        return math.hypot(p.vx, p.vy) if p is not None else math.nan


def reengage(gcs: GroundStation, relay: Relay, x: float, what: str) -> None:
    """The pilot selects GUIDED and the ground station a point at ``x`` (normalised, mid-height): the app's
    selection ACK is ACCEPTED and its setpoints flow again."""
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED) == mav.MAV_RESULT_ACCEPTED
    result = gcs.command(mav.MAV_CMD_CAMERA_TRACK_POINT, x, 0.5, 0.1, component=mav.MAV_COMP_ID_CAMERA, timeout_s=6.0)
    assert result == mav.MAV_RESULT_ACCEPTED
    t = time.monotonic()
    gcs.wait(lambda: relay.setpoints_since(t) > 10, 20, what)


def select_clip_target(gcs: GroundStation, clip, log: Path) -> None:
    """The ground station's TRACK_RECTANGLE around the clip's target (normalised; the app's video runs from its
    start and the clip's box drifts slowly, hence the margin): the app ACKs ACCEPTED."""
    x, y, w, h = clip.init_box
    W, H = 640.0, 360.0
    result = gcs.command(mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, (x - 20) / W, (y - 20) / H, (x + w + 20) / W,
                         (y + h + 20) / H, component=mav.MAV_COMP_ID_CAMERA, timeout_s=6.0)
    assert result == mav.MAV_RESULT_ACCEPTED, (result, log.read_text()[-2000:])


def stop_app(app: subprocess.Popen, relay: Relay, log: Path) -> None:
    """SIGTERM the app (it brakes and closes its record), close the relay, show the app's log tail."""
    app.terminate()
    try:
        app.wait(15)
    except subprocess.TimeoutExpired:
        app.kill()
    relay.close()
    print(log.read_text()[-3000:])


def _start_run(url: str, video: Path, record: Path, log: Path, target_system: int = 1) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "app.cli", "run", "--connect", url, "--source", str(video), "--record", str(record),
           "--tracker", "mil", "--target-system", str(target_system)]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=open(log, "wb"), stderr=subprocess.STDOUT)


def test_run_against_ardupilot_sitl_with_a_ground_station(ardupilot_sitl: SitlProcess, tmp_path: Path) -> None:
    clip = generate_demo_clip(tmp_path / "clip.mp4", num_frames=3000, fps=30.0)  # 100 s of video
    serial0 = int(ardupilot_sitl.url.rsplit(":", 1)[1])
    gcs = GroundStation(ardupilot_sitl.url)
    relay = TcpRelay(serial0 + 2)  # SERIAL1 of the SITL: the companion computer's port
    log = tmp_path / "run.log"
    app = _start_run(f"tcp:127.0.0.1:{relay.port}", clip.video_path, tmp_path / "record.jsonl", log)
    try:
        # The pilot flies: GUIDED, arm (retried until the EKF is ready), take off.
        deadline = time.monotonic() + 90
        while gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED) != mav.MAV_RESULT_ACCEPTED:
            assert time.monotonic() < deadline, "GUIDED refused for 90 s"
            time.sleep(1)
        while gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) != mav.MAV_RESULT_ACCEPTED:
            assert time.monotonic() < deadline, "arming refused for 90 s"
            time.sleep(1)
        assert gcs.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 15.0) == mav.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: gcs.position is not None and -gcs.position.z > 14.0, 60, "the take-off to 15 m")
        assert relay.setpoints_since(0.0) == 0, "the app commanded before a target was selected"

        # The ground station selects the target; the autopilot routes the command to the app's camera component.
        select_clip_target(gcs, clip, log)
        t_select = time.monotonic()
        gcs.wait(lambda: relay.setpoints_since(t_select) > 10, 20, "the app's setpoints after the selection")

        # The pilot switches to LOITER: the app stops commanding.
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER) == mav.MAV_RESULT_ACCEPTED
        gcs.poll(1.0)  # one brake may still go out while the app learns the mode
        t_loiter = time.monotonic()
        gcs.poll(3.0)
        assert relay.setpoints_since(t_loiter) == 0, "setpoints after the pilot took over"

        # Back to GUIDED and a new selection, a patch left of the centre: following resumes.
        reengage(gcs, relay, 0.2, "setpoints after re-selection")

        # The video does not answer the vehicle's yaw, so the yaw loop turns the vehicle steadily towards a
        # target that stays off-centre: cut the link while it turns. ArduPilot keeps flying the last setpoint for
        # GUID_TIMEOUT (3 s), then stops, staying in GUIDED.
        gcs.wait(lambda: relay.last_setpoint is not None and abs(relay.last_setpoint.yaw_rate) > 0.2
                 and abs(gcs.yaw_rate_rad_s) > 0.15, 20, "the vehicle turning on the app's setpoints")
        relay.cut = True
        t_cut = time.monotonic()
        commanded = relay.last_setpoint.yaw_rate
        gcs.poll(1.5)
        assert abs(gcs.yaw_rate_rad_s) > 0.5 * abs(commanded), (gcs.yaw_rate_rad_s, commanded)  # still turning
        gcs.wait(lambda: abs(gcs.yaw_rate_rad_s) < 0.05 and gcs.speed_m_s() < 0.3, 15,
                 "ArduPilot to stop after GUID_TIMEOUT")
        stopped_after = time.monotonic() - t_cut
        assert 2.5 < stopped_after < 6.0, stopped_after
        assert gcs.mode == GUIDED
        gcs.poll(3.0)  # the app sees no heartbeat for > 3 intervals: link lost
        relay.cut = False
        t_restore = time.monotonic()
        gcs.poll(4.0)
        assert relay.setpoints_since(t_restore) == 0, "the app resumed commanding on its own after the link came back"
        # The pilot re-enters GUIDED and the ground station selects again: following resumes.
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER) == mav.MAV_RESULT_ACCEPTED
        gcs.poll(1.0)
        reengage(gcs, relay, 0.5, "setpoints after the pilot re-engaged")
        print(f"ArduPilot stopped turning {stopped_after:.1f} s after the link cut (last yaw-rate setpoint "
              f"{commanded:.2f} rad/s); app texts: {gcs.texts[-8:]}")
    finally:
        stop_app(app, relay, log)
    assert app.returncode in (0, -15, 130), app.returncode  # a clean exit on SIGTERM


def _px4_mode(name: str) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE params of a PX4 mode."""
    main, sub = px4_split_custom_mode(custom_mode_for(AutopilotKind.PX4, name))
    return mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub


def test_run_against_px4_sitl_with_a_ground_station(px4_sitl: SitlProcess, tmp_path: Path) -> None:
    # PX4 SIH: the app on the onboard (API) link 14540+N behind a UDP relay, the ground station on the GCS link
    # 18570+N, PX4 forwarding between them. Follow needs OFFBOARD, which PX4 grants only while setpoints stream:
    # the app streams zero "offers" while it tracks outside OFFBOARD; the pilot switches. On a link cut PX4's
    # offboard-loss failsafe (COM_OF_LOSS_T, 1 s) enters Return (no RC: the position-mode fallback needs one).
    deadline = time.monotonic() + 60
    while "Ready for takeoff" not in px4_sitl.log_tail(500_000):
        assert time.monotonic() < deadline, "PX4 not ready for takeoff within 60 s"
        time.sleep(0.5)
    clip = generate_demo_clip(tmp_path / "clip.mp4", num_frames=3000, fps=30.0)
    n, sysid = px4_sitl.instance, px4_sitl.system_id
    app_port = free_port("udp")
    relay = UdpRelay(14540 + n, 14580 + n, app_port)
    gcs = GroundStation(f"udpout:127.0.0.1:{18570 + n}", system_id=sysid)
    log = tmp_path / "run.log"
    app = _start_run(f"udpin:127.0.0.1:{app_port}", clip.video_path, tmp_path / "record.jsonl", log, sysid)
    offboard, hold, rtl = (custom_mode_for(AutopilotKind.PX4, m) for m in ("OFFBOARD", "HOLD", "RTL"))
    try:
        while gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) != mav.MAV_RESULT_ACCEPTED:
            assert time.monotonic() < deadline + 60, "arming refused for 60 s"
            time.sleep(1)
        # take-off to MIS_TAKEOFF_ALT (2.5 m): PX4 then holds (HOLD)
        assert gcs.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == mav.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: gcs.mode == hold and gcs.position is not None and -gcs.position.z > 2.0, 60,
                 "the take-off and HOLD")
        assert relay.moving_setpoints_since(0.0) == 0, "the app commanded before a target was selected"

        select_clip_target(gcs, clip, log)
        gcs.poll(1.5)  # the app streams offers now, so PX4 accepts OFFBOARD
        assert relay.setpoints_since(time.monotonic() - 1.0) > 5, "no offboard offers while tracking"
        assert relay.moving_setpoints_since(0.0) == 0, "offers must be zero setpoints"
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, *_px4_mode("OFFBOARD")) == mav.MAV_RESULT_ACCEPTED
        t_engage = time.monotonic()
        gcs.wait(lambda: relay.moving_setpoints_since(t_engage) > 10, 20, "following in OFFBOARD")

        # the pilot takes over (HOLD): no more follow setpoints
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, *_px4_mode("HOLD")) == mav.MAV_RESULT_ACCEPTED
        gcs.poll(1.0)
        t_hold = time.monotonic()
        gcs.poll(3.0)
        assert relay.moving_setpoints_since(t_hold) == 0, "follow setpoints after the pilot took over"

        # re-selection, OFFBOARD again, then a link cut: PX4 fails safe into Return by itself
        result = gcs.command(mav.MAV_CMD_CAMERA_TRACK_POINT, 0.2, 0.5, 0.1, component=mav.MAV_COMP_ID_CAMERA,
                             timeout_s=6.0)
        assert result == mav.MAV_RESULT_ACCEPTED
        gcs.poll(1.5)
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, *_px4_mode("OFFBOARD")) == mav.MAV_RESULT_ACCEPTED
        t_resume = time.monotonic()
        gcs.wait(lambda: relay.moving_setpoints_since(t_resume) > 10, 20, "following again")
        relay.cut = True
        t_cut = time.monotonic()
        gcs.wait(lambda: gcs.mode == rtl, 10, "PX4's offboard-loss failsafe (Return)")
        failsafe_after = time.monotonic() - t_cut
        assert failsafe_after >= 0.9, failsafe_after  # COM_OF_LOSS_T = 1 s
        gcs.poll(2.0)
        relay.cut = False
        t_restore = time.monotonic()
        gcs.poll(4.0)
        assert relay.moving_setpoints_since(t_restore) == 0, "the app commanded again on its own after the cut"
        print(f"PX4 entered RTL {failsafe_after:.1f} s after the link cut; app texts: {gcs.texts[-6:]}")
    finally:
        stop_app(app, relay, log)
    assert app.returncode in (0, -15, 130), app.returncode  # a clean exit on SIGTERM
