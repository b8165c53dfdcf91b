"""Helpers of the follow-loop tests over MAVLink: synthetic camera frames and a GCS that collects replies."""
from __future__ import annotations

import time
from typing import Any, Iterator, Optional

import numpy as np

from app.follow_loop import FollowLoop, LoopConfig
from app.mavlink.dialect import mav
from app.mavlink.config import CameraTrackingConfig
from app.frame_sources import Frame
from control.config import ControlConfig
from control.follow import Follower
from tracker.factory import create_tracker

WIDTH, HEIGHT = 320, 240


def scene_frames(seed: int = 0) -> Iterator[Frame]:
    """Endless frames (320 x 240 RGB): a fixed random background with a bright textured square drifting
    slowly around the centre; timestamps follow the real clock (seconds since the first frame)."""
    rng = np.random.default_rng(seed)
    background = rng.integers(0, 120, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    patch = rng.integers(150, 255, (40, 40, 3), dtype=np.uint8)
    t0 = time.monotonic()
    i = 0
    while True:
        img = background.copy()
        x = int(140 + 20 * np.sin(i / 20.0))
        y = int(100 + 10 * np.cos(i / 25.0))
        img[y:y + 40, x:x + 40] = patch
        now = time.monotonic()
        yield Frame(i, now - t0, img, capture_monotonic_s=now)
        i += 1


def mil_loop(link: Any, control: Optional[ControlConfig] = None, config: Optional[LoopConfig] = None) -> FollowLoop:
    """A follow loop with the real MIL tracker on ``link``."""
    return FollowLoop(create_tracker("mil"), Follower(control or ControlConfig()), link=link, config=config)


class Replies:
    """COMMAND_ACKs and (chunk-reassembled) STATUSTEXTs a ground-station connection received."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self.acks: list[Any] = []
        self.texts: list[tuple[int, str]] = []  # (source component, text)
        self._chunks: dict[tuple[int, int], list[str]] = {}

    def poll(self) -> None:
        while True:
            msg = self.conn.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=False)
            if msg is None:
                return
            if msg.get_type() == "COMMAND_ACK":
                self.acks.append(msg)
                continue
            key = (msg.get_srcComponent(), msg.id)
            if msg.id == 0:
                self.texts.append((msg.get_srcComponent(), msg.text))
                continue
            parts = self._chunks.setdefault(key, [])
            parts.append(msg.text)
            if len(msg.text) < 50:
                self.texts.append((msg.get_srcComponent(), "".join(parts)))
                del self._chunks[key]

    def ack_for(self, command: int) -> Any:
        found = [a for a in self.acks if a.command == command]
        return found[-1] if found else None


def run_until(loop: FollowLoop, frames: Iterator[Frame], replies: Optional[Replies], predicate: Any,
              timeout_s: float, period_s: float = 1 / 30) -> bool:
    """Process frames (about 30 per second) until ``predicate()`` holds or ``timeout_s`` passed."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        loop.process(next(frames))
        if replies is not None:
            replies.poll()
        if predicate():
            return True
        time.sleep(period_s)
    return False


def gcs_setup(harness: Any) -> tuple[Any, Any, Any]:
    """A mocked ArduPilot flying in GUIDED with a second port, the app's link accepting ground station 255, and
    that ground station connected to the second port and heard by the app's camera component."""
    from mavlink_helpers import recv_type

    mock, link = harness.flying("ardupilot", mock_kw={"n_ports": 2},
                                link_kw={"camera_tracking": CameraTrackingConfig(gcs_system_ids=(255,))})
    gcs = harness.gcs(mock.links[1].conn.port.getsockname()[1], sysid=255)
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    assert recv_type(gcs, "HEARTBEAT", 5.0, lambda m: m.get_srcComponent() == 100) is not None
    return mock, link, gcs
