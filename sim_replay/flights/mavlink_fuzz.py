"""Fuzzing the MAVLink endpoints with *well-formed* frames that carry hostile values.

Broken framing is covered elsewhere; here every frame has a valid header, CRC and length, and its fields are
drawn from hostile pools: NaN, +-infinity, +-3e38, -0.0, negative, huge and out-of-enum integers, random
strings. Two endpoints, both over real UDP on 127.0.0.1:

* :func:`fuzz_mock` - the mocked autopilot (every message and command it handles), flying in GUIDED;
* :func:`fuzz_follow_loop` - the app's link inside a running follow loop (MIL tracker on synthetic frames,
  following the mock): frames forged as the autopilot (all telemetry the link reads, COMMAND_ACK,
  STATUSTEXT), as an allowed ground station (camera-tracking and other commands) and as strangers.

Each returns a :class:`FuzzReport`; ``problems`` lists every broken invariant (an endpoint died or raised,
a setpoint was non-finite or beyond the limits, the mock's state or parameters became invalid).
``python -m sim_replay.flights.mavlink_fuzz --frames 50000`` runs both and prints the reports as JSON.
"""
from __future__ import annotations

import argparse
import json
import math
import random
import socket
import string
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Optional, Sequence

import numpy as np

from app.mavlink.dialect import mav
from sim_replay.flights.loopback import free_port

_INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
               "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
               "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1)}
_FLOAT_EDGES = [math.nan, math.inf, -math.inf, 3.0e38, -3.0e38, 1e30, -1e30, -0.0, 0.0, -1.0, 1.0, 1e-40]
_DOUBLE_EDGES = _FLOAT_EDGES + [1e308, -1e308]

#: Messages the mock autopilot handles (as a ground station sends them).
MOCK_MESSAGES = ("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "SET_POSITION_TARGET_LOCAL_NED",
                 "GIMBAL_MANAGER_SET_PITCHYAW", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "HEARTBEAT")
#: Messages the app's link reads from the autopilot.
AUTOPILOT_MESSAGES = ("HEARTBEAT", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                      "HOME_POSITION", "EXTENDED_SYS_STATE", "SYS_STATUS", "GPS_RAW_INT",
                      "GIMBAL_DEVICE_ATTITUDE_STATUS", "GIMBAL_MANAGER_INFORMATION", "GIMBAL_MANAGER_STATUS",
                      "MOUNT_STATUS", "AUTOPILOT_VERSION", "COMMAND_ACK", "STATUSTEXT")
#: Commands the app's camera component answers.
CAMERA_COMMANDS = (mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, mav.MAV_CMD_CAMERA_TRACK_POINT, mav.MAV_CMD_CAMERA_STOP_TRACKING,
                   mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_CMD_REQUEST_MESSAGE,
                   mav.MAV_CMD_REQUEST_CAMERA_INFORMATION)


@dataclass
class FuzzReport:
    """Outcome of one fuzz run: frames sent (by message), messages the endpoint received during the run
    (``handled``; for the loop this includes the mock's own telemetry), hostile inputs refused, setpoints
    checked, and every invariant that broke (``problems``)."""

    endpoint: str
    frames_sent: int
    by_message: dict[str, int]
    seconds: float
    handled: int = 0
    rejected: int = 0
    setpoints_checked: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no invariant broke."""
        return not self.problems


class HostileFrames:
    """Well-formed MAVLink 2 frames with hostile field values (deterministic for a seed)."""

    def __init__(self, seed: int, param_names: Sequence[str] = ()) -> None:
        self.rng = random.Random(seed)
        self.param_names = list(param_names)
        self._encoders: dict[tuple[int, int], Any] = {}

    def _encoder(self, src: tuple[int, int]) -> Any:
        if src not in self._encoders:
            self._encoders[src] = mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        return self._encoders[src]

    def number(self, ftype: str) -> float | int:
        """A hostile value of a MAVLink field type."""
        r = self.rng
        if ftype in ("float", "double"):
            edges = _DOUBLE_EDGES if ftype == "double" else _FLOAT_EDGES
            pick = r.random()
            if pick < 0.5:
                return r.choice(edges)
            if pick < 0.75:
                return r.uniform(-10.0, 10.0)
            return r.uniform(-1e7, 1e7)
        low, high = _INT_RANGES[ftype]
        return r.choice([low, high, 0, 1, r.randint(low, high), r.randint(max(low, -10), min(high, 300))])

    def text(self, length: int) -> str:
        r = self.rng
        if self.param_names and r.random() < 0.5:
            return r.choice(self.param_names)
        return "".join(r.choice(string.printable[:94]) for _ in range(r.randint(0, length)))

    def message(self, name: str, overrides: Optional[dict[str, Any]] = None) -> Any:
        """A message of type ``name`` with every field hostile unless given in ``overrides``."""
        cls = mav.mavlink_map[getattr(mav, f"MAVLINK_MSG_ID_{name}")]
        values = []
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # array_lengths is in wire order
        for fname, ftype in zip(cls.fieldnames, cls.fieldtypes):
            n = lengths[fname]
            if overrides and fname in overrides:
                values.append(overrides[fname])
            elif ftype == "char":
                values.append(self.text(n or 1).encode()[: n or 1])
            elif n:
                values.append([self.number(ftype) for _ in range(n)])
            else:
                values.append(self.number(ftype))
        return cls(*values)

    def pack(self, msg: Any, src: tuple[int, int]) -> bytes:
        """The frame bytes of ``msg`` sent from ``src`` (system, component)."""
        enc = self._encoder(src)
        buf = bytes(msg.pack(enc))
        enc.seq = (enc.seq + 1) % 256
        return buf


class _Sender:
    """A UDP socket that sends frames to ``127.0.0.1:port`` (and can read what comes back)."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send_paced(self, frames: list[bytes], batch: int = 100, pause_s: float = 0.01) -> None:
        """Send in batches so the receiver's socket buffer does not overflow (a fuzz of values, not load)."""
        for i in range(0, len(frames), batch):
            for f in frames[i:i + batch]:
                self.sock.sendto(f, ("127.0.0.1", self.port))
            time.sleep(pause_s)

    def close(self) -> None:
        self.sock.close()


# ----------------------------------------------------------------------------------------------- the mock
def mock_frames(gen: HostileFrames, n: int, commands: Sequence[int]) -> tuple[list[bytes], dict[str, int]]:
    """``n`` hostile frames for the mock: mostly commands (those it handles, sometimes any number)."""
    r = gen.rng
    frames, counts = [], {}
    for _ in range(n):
        name = r.choices(MOCK_MESSAGES, weights=(8, 4, 1, 4, 2, 0.2, 1, 2, 0.5))[0]
        over: dict[str, Any] = {}
        if name in ("COMMAND_LONG", "COMMAND_INT"):
            over["command"] = r.choice(commands) if r.random() < 0.9 else r.randint(0, 65535)
        if "target_system" in mav.mavlink_map[getattr(mav, f"MAVLINK_MSG_ID_{name}")].fieldnames and r.random() < 0.9:
            over["target_system"], over["target_component"] = 1, r.choice([1, 1, 1, 0])
        if name == "PARAM_REQUEST_READ" and r.random() < 0.5:
            over["param_index"] = -1
        src = (r.choice([255, 255, 245, 1, 77]), r.choice([190, 0, 191, 1]))
        if src == (1, 1):
            src = (255, 190)
        frames.append(gen.pack(gen.message(name, over), src))
        counts[name] = counts.get(name, 0) + 1
    return frames, counts


def _mock_problems(mock: Any) -> list[str]:
    from sim_replay.mock_autopilot.validation import PARAM_RANGES

    out = []
    if mock.tick_errors:
        out.append(f"mock: {mock.tick_errors} errors in its simulation loop")
    if mock._thread is None or not mock._thread.is_alive():
        out.append("mock: simulation thread died")
    _, _, st = mock.snapshot()
    values = (*st.position_ned_m, *st.velocity_ned_m_s, st.yaw_rad, st.yaw_rate_rad_s, st.roll_rad, st.pitch_rad)
    if not all(math.isfinite(v) for v in values):
        out.append(f"mock: non-finite vehicle state {values}")
    gp, gy = mock.gimbal_attitude()
    if not (math.isfinite(gp) and math.isfinite(gy)):
        out.append(f"mock: non-finite gimbal attitude {(gp, gy)}")
    for name, (value, is_int) in mock._params.items():
        low, high = PARAM_RANGES.get(name, (-math.inf, math.inf))
        if not (math.isfinite(value) and low <= value <= high) or (is_int and value != int(value)):
            out.append(f"mock: parameter {name} = {value!r} out of range")
    for name, interval in mock._intervals.items():
        if interval is not None and not (math.isfinite(interval) and interval > 0):
            out.append(f"mock: message interval of {name} = {interval!r}")
    bad = [s for s in mock.setpoint_log if s.applied and not all(math.isfinite(v) for v in (*s.velocity_ned_m_s,
                                                                                             s.yaw_rate_rad_s))]
    if bad:
        out.append(f"mock: {len(bad)} non-finite setpoints applied, e.g. {bad[0]}")
    return out


def fuzz_mock(n_frames: int, seed: int = 0, personality: str = "ardupilot") -> FuzzReport:
    """Send ``n_frames`` hostile frames to a mock flying in the follow mode; check it survives intact."""
    from sim_replay.mock_autopilot import MockAutopilot, MockConfig

    port = free_port()
    mock = MockAutopilot(MockConfig(personality=personality, listen=(f"udpin:127.0.0.1:{port}",), speedup=4.0,
                                    start_armed_in_air_alt_m=10.0,
                                    start_mode="GUIDED" if personality == "ardupilot" else "HOLD")).start()
    send = _Sender(port)
    t0 = time.monotonic()
    try:
        gen = HostileFrames(seed, list(mock._params))
        frames, counts = mock_frames(gen, n_frames, list(mock._COMMANDS))
        send.send_paced(frames)
        deadline = time.monotonic() + 10.0
        while mock.links[0].received < 0.9 * n_frames and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3)
        report = FuzzReport(f"mock autopilot ({personality})", n_frames, counts, 0.0, handled=mock.links[0].received,
                            rejected=mock.rejected_inputs, setpoints_checked=len(mock.setpoint_log))
        report.problems += _mock_problems(mock)
        if report.handled < 0.9 * n_frames:
            report.problems.append(f"mock: only {report.handled} of {n_frames} frames were received")
        # it still talks: a HEARTBEAT reaches the fuzzer's socket (the mock's udpin answers its clients)
        send.sock.settimeout(0.2)
        parser = mav.MAVLink(None)
        parser.robust_parsing = True
        heard = False
        end = time.monotonic() + 5.0
        while not heard and time.monotonic() < end:
            try:
                data = send.sock.recv(65536)
            except OSError:
                continue
            for m in parser.parse_buffer(data) or []:
                heard = heard or (m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1)
        if not heard:
            report.problems.append("mock: no HEARTBEAT after the fuzz")
        report.seconds = time.monotonic() - t0
        return report
    finally:
        send.close()
        mock.stop()


# ----------------------------------------------------------------------------------------------- the loop
def loop_frames(gen: HostileFrames, n: int) -> tuple[list[bytes], dict[str, int]]:
    """``n`` hostile frames for the app: telemetry as the autopilot, commands as a ground station."""
    r = gen.rng
    frames, counts = [], {}
    for _ in range(n):
        pick = r.random()
        if pick < 0.55:
            name = r.choice(AUTOPILOT_MESSAGES)
            over: dict[str, Any] = {}
            if name == "HEARTBEAT" and r.random() < 0.98:  # mostly "armed in GUIDED": following goes on
                over = {"type": mav.MAV_TYPE_QUADROTOR, "autopilot": mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        "base_mode": mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED,
                        "custom_mode": 4 if r.random() < 0.98 else r.choice([0, 5, 6, 9, 17]),
                        "system_status": mav.MAV_STATE_ACTIVE}
            elif name == "HEARTBEAT" and r.random() < 0.5:
                over["autopilot"] = r.choice([mav.MAV_AUTOPILOT_ARDUPILOTMEGA, mav.MAV_AUTOPILOT_PX4])
            if name == "EXTENDED_SYS_STATE" and r.random() < 0.97:
                over["landed_state"] = mav.MAV_LANDED_STATE_IN_AIR
            if name == "COMMAND_ACK" and r.random() < 0.8:
                over["target_system"], over["target_component"] = 1, 191
            src = (1, 1)
            label = f"autopilot {name}"
        elif pick < 0.9:
            name = "COMMAND_LONG"
            # a valid selection restarts the tracker (and acquisition): rare, so the loop mostly follows
            command = (r.choices(CAMERA_COMMANDS, weights=(4, 3, 0.02, 2, 2, 1))[0] if r.random() < 0.9
                       else r.randint(0, 65535))
            over = {"command": command,
                    "target_system": 1, "target_component": 100 if r.random() < 0.9 else 191}
            if over["command"] in (mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, mav.MAV_CMD_CAMERA_TRACK_POINT) and r.random() < 0.02:
                x, y = r.uniform(0.0, 0.8), r.uniform(0.0, 0.8)
                over.update({"param1": x, "param2": y, "param3": x + r.uniform(-0.1, 0.4),
                             "param4": y + r.uniform(-0.1, 0.4)})
            src = (255, 190)
            label = "gcs " + (mav.enums["MAV_CMD"][over["command"]].name if over["command"] in mav.enums["MAV_CMD"]
                              else "COMMAND_LONG (unknown command)")
        else:
            name = r.choice(AUTOPILOT_MESSAGES + ("COMMAND_LONG",))
            over = {"target_system": 1, "target_component": 100} if name == "COMMAND_LONG" else {}
            src = (r.randint(2, 250), r.randint(0, 255))
            label = f"stranger {name}"
        frames.append(gen.pack(gen.message(name, over), src))
        counts[label] = counts.get(label, 0) + 1
    return frames, counts


def _scene(seed: int, width: int = 320, height: int = 240) -> Callable[[int], np.ndarray]:
    rng = np.random.default_rng(seed)
    background = rng.integers(0, 120, (height, width, 3), dtype=np.uint8)
    patch = rng.integers(150, 255, (40, 40, 3), dtype=np.uint8)

    def frame(i: int) -> np.ndarray:
        img = background.copy()
        x, y = int(140 + 20 * math.sin(i / 20.0)), int(100 + 10 * math.cos(i / 25.0))
        img[y:y + 40, x:x + 40] = patch
        return img

    return frame


def _setpoint_problems(setpoints: Sequence[Any], limits: Any, where: str) -> list[str]:
    out = []
    for s in setpoints:
        sp = s.setpoint
        vals = (sp.vx_m_s, sp.vy_m_s, sp.vz_m_s, sp.yaw_rate_rad_s)
        if not all(math.isfinite(v) for v in vals):
            out.append(f"{where}: non-finite setpoint {vals}")
        elif (math.hypot(sp.vx_m_s, sp.vy_m_s) > limits.max_horizontal_speed_m_s + 1e-6
              or -sp.vz_m_s > limits.max_up_speed_m_s + 1e-6 or sp.vz_m_s > limits.max_down_speed_m_s + 1e-6
              or abs(sp.yaw_rate_rad_s) > limits.max_yaw_rate_rad_s + 1e-6):
            out.append(f"{where}: setpoint {vals} beyond the limits {limits}")
        if len(out) > 5:
            break
    return out


def fuzz_follow_loop(n_frames: int, seed: int = 0, frames_per_s: float = 30.0) -> FuzzReport:
    """Run the follow loop (MIL tracker, following the mock) and send ``n_frames`` hostile frames to the
    app's link; check the loop and the link survive and every setpoint sent is finite and within limits."""
    from app.follow_loop import FollowLoop
    from app.frame_sources import Frame
    from app.mavlink.config import CameraTrackingConfig, LinkConfig
    from control.config import ControlConfig
    from control.follow import Follower
    from sim_replay.flights.loopback import loopback_vehicle
    from sim_replay.mock_autopilot import MockConfig
    from tracker.factory import create_tracker

    stop = threading.Event()
    errors: list[str] = []
    t0 = time.monotonic()
    mock_config = MockConfig(speedup=4.0, start_armed_in_air_alt_m=10.0, start_mode="GUIDED")

    def link_config(url: str) -> LinkConfig:
        return LinkConfig(url=url, discovery_timeout_s=10.0, camera_tracking=CameraTrackingConfig(gcs_system_ids=(255,)))

    with loopback_vehicle(mock_config, link_config) as (mock, link):
        try:
            loop = FollowLoop(create_tracker("mil"), Follower(ControlConfig()), link=link)
            scene = _scene(seed)
            frames_done = [0]

            def run_loop() -> None:
                start = time.monotonic()
                i = 0
                try:
                    loop.select_target(Frame(0, 0.0, scene(0), capture_monotonic_s=time.monotonic()), (140, 100, 40, 40))
                    while not stop.is_set():
                        now = time.monotonic()
                        loop.process(Frame(i, now - start, scene(i), capture_monotonic_s=now))
                        i += 1
                        frames_done[0] = i
                        time.sleep(max(0.0, start + i / frames_per_s - time.monotonic()))
                except Exception as exc:  # the invariant under test: this must never happen
                    errors.append(f"follow loop raised {type(exc).__name__}: {exc}")

            worker = threading.Thread(target=run_loop, name="fuzz-follow-loop", daemon=True)
            worker.start()
            deadline = time.monotonic() + 10.0
            while not link.following and time.monotonic() < deadline and not errors:
                time.sleep(0.05)
            following_before = link.following
            app_port = link._conn.port.getsockname()[1]
            gen = HostileFrames(seed)
            frames, counts = loop_frames(gen, n_frames)
            received0 = link.stats.messages_received + link.stats.bad_data
            sender = _Sender(app_port)
            sender.send_paced(frames, batch=5)  # about 500 frames/s while the loop runs at 30 frames/s
            sender.close()
            end = time.monotonic() + 10.0
            while link.stats.messages_received + link.stats.bad_data - received0 < 0.9 * n_frames and time.monotonic() < end:
                time.sleep(0.05)
            time.sleep(0.5)
            stop.set()
            worker.join(timeout=10.0)
            report = FuzzReport("app link in a running follow loop", n_frames, counts, 0.0,
                                handled=link.stats.messages_received + link.stats.bad_data - received0,
                                rejected=link.camera_tracking.denied_commands, setpoints_checked=len(link.sent_setpoints))
            report.problems += errors
            if not following_before:
                report.problems.append("the loop was not following before the fuzz (nothing tested)")
            if worker.is_alive():
                report.problems.append("follow loop hung")
            if link._thread is None or not link._thread.is_alive():
                report.problems.append("link I/O thread died")
            if link.stats.receive_errors:
                report.problems.append(f"link: {link.stats.receive_errors} errors while handling messages")
            if report.handled < 0.9 * n_frames:
                report.problems.append(f"link: only {report.handled} of {n_frames} frames were received")
            report.problems += _setpoint_problems(list(link.sent_setpoints), link.cfg.limits, "link")
            applied = [s for s in mock.setpoint_log if s.source == (1, 191)]
            for s in applied:
                if not all(math.isfinite(v) for v in (*s.velocity_ned_m_s, s.yaw_rate_rad_s)):
                    report.problems.append(f"mock received a non-finite setpoint from the app: {s}")
                    break
            report.problems += _mock_problems(mock)
            report.seconds = time.monotonic() - t0
            return report
        finally:
            stop.set()


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m sim_replay.flights.mavlink_fuzz [--frames N] [--seed S]``: both endpoints; exit 1 on a problem."""
    p = argparse.ArgumentParser(prog="python -m sim_replay.flights.mavlink_fuzz", description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=50_000, help="hostile frames per endpoint (default 50000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--endpoint", choices=("mock", "loop", "both"), default="both")
    args = p.parse_args(argv)
    if args.frames < 1:
        p.error(f"--frames must be >= 1, got {args.frames}")
    reports = []
    if args.endpoint in ("mock", "both"):
        reports += [fuzz_mock(args.frames, args.seed, "ardupilot"), fuzz_mock(args.frames, args.seed + 1, "px4")]
    if args.endpoint in ("loop", "both"):
        reports.append(fuzz_follow_loop(args.frames, args.seed))
    for r in reports:
        print(json.dumps({**asdict(r), "ok": r.ok}, indent=1, default=str))
    return 0 if all(r.ok for r in reports) else 1


if __name__ == "__main__":
    sys.exit(main())
