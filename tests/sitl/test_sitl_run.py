"""``sglafollow run`` (the onboard loop, as a separate process) against ArduPilot Copter SITL with a separate
ground-station client (issue 14, item 3).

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
from app.mavlink.modes import AutopilotKind, custom_mode_for
from sim_replay.flights.sitl_process import SitlProcess

pytestmark = [pytest.mark.slow, pytest.mark.sitl]

ROOT = Path(__file__).resolve().parents[2]
GUIDED = custom_mode_for(AutopilotKind.ARDUPILOT, "GUIDED")
LOITER = custom_mode_for(AutopilotKind.ARDUPILOT, "LOITER")


class Relay:
    """A TCP relay app <-> autopilot on 127.0.0.1 that can be cut (bytes dropped both ways) and that decodes
    the app's stream, recording (time, message type) of everything the app sends."""

    def __init__(self, upstream_port: int) -> None:
        self.upstream_port = upstream_port
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        self.cut = False
        self.sent: list[tuple[float, str]] = []
        self.last_setpoint = None  # the last SET_POSITION_TARGET_LOCAL_NED the app sent
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True
        self._stop = False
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
                for msg in self._parser.parse_buffer(data) or []:
                    self.sent.append((time.monotonic(), msg.get_type()))
                    if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and not self.cut:
                        self.last_setpoint = msg
            if self.cut:
                continue
            try:
                dst.sendall(data)
            except OSError:
                return

    def setpoints_since(self, t: float) -> int:
        return sum(1 for ts, kind in self.sent if ts >= t and kind == "SET_POSITION_TARGET_LOCAL_NED")

    def close(self) -> None:
        self._stop = True
        self.server.close()


class GroundStation:
    """A pymavlink ground station (system 255) on the autopilot's first port."""

    def __init__(self, url: str) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=255, source_component=190, autoreconnect=True)
        self.conn.wait_heartbeat(timeout=30)
        self.acks: list = []
        self.texts: list[str] = []
        self.position = None
        self.mode = None
        self.yaw_rate_rad_s = math.nan
        for msg_id in (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav.MAVLINK_MSG_ID_ATTITUDE):
            self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100_000)

    def poll(self, duration_s: float = 0.0) -> None:
        end = time.monotonic() + duration_s
        while True:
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
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.mode = msg.custom_mode

    def command(self, command: int, *params: float, component: int = 1, timeout_s: float = 5.0) -> int | None:
        """COMMAND_LONG to (1, component); the ACK's result (None without one)."""
        p = list(params) + [0.0] * (7 - len(params))
        for _ in range(3):
            self.acks.clear()
            self.conn.mav.command_long_send(1, component, command, 0, *p)
            end = time.monotonic() + timeout_s / 3
            while time.monotonic() < end:
                self.poll(0.05)
                for sys_id, comp, cmd, result in self.acks:
                    if sys_id == 1 and comp == component and cmd == command:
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


def _start_run(relay_port: int, video: Path, record: Path, log: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "app.cli", "run", "--connect", f"tcp:127.0.0.1:{relay_port}", "--source", str(video),
           "--record", str(record), "--tracker", "mil"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=open(log, "wb"), stderr=subprocess.STDOUT)


def test_run_against_ardupilot_sitl_with_a_ground_station(ardupilot_sitl: SitlProcess, tmp_path: Path) -> None:
    clip = generate_demo_clip(tmp_path / "clip.mp4", num_frames=3000, fps=30.0)  # 100 s of video
    serial0 = int(ardupilot_sitl.url.rsplit(":", 1)[1])
    gcs = GroundStation(ardupilot_sitl.url)
    relay = Relay(serial0 + 2)  # SERIAL1 of the SITL: the companion computer's port
    log = tmp_path / "run.log"
    app = _start_run(relay.port, clip.video_path, tmp_path / "record.jsonl", log)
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
        x, y, w, h = clip.init_box
        W, H = 640.0, 360.0
        # the app's video runs from its start: select on what it shows now (the clip's box drifts slowly)
        result = gcs.command(mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, (x - 20) / W, (y - 20) / H, (x + w + 20) / W,
                             (y + h + 20) / H, component=mav.MAV_COMP_ID_CAMERA, timeout_s=6.0)
        assert result == mav.MAV_RESULT_ACCEPTED, (result, log.read_text()[-2000:])
        t_select = time.monotonic()
        gcs.wait(lambda: relay.setpoints_since(t_select) > 10, 20, "the app's setpoints after the selection")

        # The pilot switches to LOITER: the app stops commanding.
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER) == mav.MAV_RESULT_ACCEPTED
        gcs.poll(1.0)  # one brake may still go out while the app learns the mode
        t_loiter = time.monotonic()
        gcs.poll(3.0)
        assert relay.setpoints_since(t_loiter) == 0, "setpoints after the pilot took over"

        # Back to GUIDED and a new selection, a patch left of the centre: following resumes.
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED) == mav.MAV_RESULT_ACCEPTED
        result = gcs.command(mav.MAV_CMD_CAMERA_TRACK_POINT, 0.2, 0.5, 0.1, component=mav.MAV_COMP_ID_CAMERA,
                             timeout_s=6.0)
        assert result == mav.MAV_RESULT_ACCEPTED
        t_resume = time.monotonic()
        gcs.wait(lambda: relay.setpoints_since(t_resume) > 10, 20, "setpoints after re-selection")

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
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED) == mav.MAV_RESULT_ACCEPTED
        result = gcs.command(mav.MAV_CMD_CAMERA_TRACK_POINT, 0.5, 0.5, 0.1, component=mav.MAV_COMP_ID_CAMERA,
                             timeout_s=6.0)
        assert result == mav.MAV_RESULT_ACCEPTED
        t_again = time.monotonic()
        gcs.wait(lambda: relay.setpoints_since(t_again) > 10, 20, "setpoints after the pilot re-engaged")
        print(f"ArduPilot stopped turning {stopped_after:.1f} s after the link cut (last yaw-rate setpoint "
              f"{commanded:.2f} rad/s); app texts: {gcs.texts[-8:]}")
    finally:
        app.terminate()
        try:
            app.wait(15)
        except subprocess.TimeoutExpired:
            app.kill()
        relay.close()
        print(log.read_text()[-3000:])
    assert app.returncode in (0, -15, 130), app.returncode
