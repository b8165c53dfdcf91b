"""One follow session (loop + flight recorder with a typed header + annotated video) and its one shutdown order,
as ``run``, the closed-loop flights and the benchmark replay through the link use it; and the loopback mock +
link start-up they share. Real parts: synthetic frames, OpenCV MIL, a real video file, the mocked autopilot and
the app's link over 127.0.0.1 UDP."""
from __future__ import annotations

import socket
import threading

import cv2
import pytest

from app.flight_record import RecordHeader, read_record
from app.follow_session import FollowSession
from app.frame_sources import Frame
from app.mavlink.errors import DiscoveryTimeout
from control.config import ControlConfig
from control.config_io import config_to_dict
from sim_replay.flights.closed_loop import replay_link_config
from sim_replay.flights.loopback import free_port, loopback_vehicle
from sim_replay.mock_autopilot import MockConfig
from sim_replay.synthetic.open_loop import render_sequence
from sim_replay.synthetic.scenario import load_scenario
from tracker.factory import build_tracker
from tracker.spec import TrackerSpec


@pytest.fixture(scope="module")
def clip():
    return render_sequence(load_scenario("default"), num_frames=6)


@pytest.fixture(scope="module")
def vehicle():
    """A mocked ArduPilot flying in GUIDED and the app's link to it, over loopback UDP."""
    mock_config = MockConfig(personality="ardupilot", speedup=4.0, start_armed_in_air_alt_m=20.0, start_mode="GUIDED")
    with loopback_vehicle(mock_config, lambda url: replay_link_config(url, ControlConfig())) as (mock, link):
        yield mock, link


def _header(clip, control: ControlConfig, **kw) -> RecordHeader:
    h, w = clip.frames[0].shape[:2]
    return RecordHeader(image_size=(w, h), tracker="mil", source="test clip", control=control, **kw)


def _fly(session: FollowSession, clip, fps: float = 15.0) -> None:
    first = Frame(0, 0.0, clip.frames[0])
    assert session.loop.select_target(first, tuple(clip.gt_boxes[0]))
    for i in range(1, len(clip.frames)):
        session.loop.process(Frame(i, i / fps, clip.frames[i]))


def test_the_header_is_typed_and_the_record_and_video_are_complete(tmp_path, clip, vehicle):
    control = ControlConfig()
    header = _header(clip, control, scenario="default", personality="px4")
    session = FollowSession(build_tracker(TrackerSpec(name="mil")), header, vehicle[1], record_path=tmp_path / "r.jsonl",
                            video_path=tmp_path / "v.avi", video_fps=15.0)
    _fly(session, clip)
    session.end(0.4, "end of clip", "test over", dropped_frames=lambda: 3)
    record = read_record(tmp_path / "r.jsonl")
    h, w = clip.frames[0].shape[:2]
    assert {k: record.header[k] for k in ("image_size", "tracker", "source", "scenario", "personality", "connect")} \
        == {"image_size": [w, h], "tracker": "mil", "source": "test clip", "scenario": "default",
            "personality": "px4", "connect": None}
    assert record.header["control_config"] == config_to_dict(control)
    assert record.footer == {"type": "footer", "frames": len(clip.frames) - 1, "dropped_frames": 3,
                             "ended": "end of clip"}
    video = cv2.VideoCapture(str(tmp_path / "v.avi"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == len(clip.frames) - 1
    video.release()
    assert session.loop.follower.state.value == "idle"


def test_end_runs_in_order_and_a_failing_step_loses_nothing(tmp_path, clip, vehicle):
    session = FollowSession(build_tracker(TrackerSpec(name="mil")), _header(clip, ControlConfig()), vehicle[1],
                            record_path=tmp_path / "r.jsonl", video_path=tmp_path / "v.avi", video_fps=15.0)
    _fly(session, clip)
    seen = {}

    def then() -> None:
        # After the loop's shutdown (follow stopped), before the footer.
        seen["state"] = session.loop.follower.state.value
        seen["footer"] = read_record(tmp_path / "r.jsonl").footer
        raise RuntimeError("camera close failed")

    with pytest.raises(RuntimeError, match="camera close failed"):
        session.end(0.4, "end of clip", "test over", then=then)
    assert seen == {"state": "idle", "footer": None}
    assert read_record(tmp_path / "r.jsonl").footer["ended"] == "end of clip"
    video = cv2.VideoCapture(str(tmp_path / "v.avi"))
    assert video.isOpened() and int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == len(clip.frames) - 1
    video.release()


def test_a_video_that_cannot_open_closes_the_record_it_started(tmp_path, clip, vehicle):
    (tmp_path / "v.avi").mkdir()  # a folder where the video should go
    with pytest.raises(Exception):
        FollowSession(build_tracker(TrackerSpec(name="mil")), _header(clip, ControlConfig()), vehicle[1],
                      record_path=tmp_path / "r.jsonl", video_path=tmp_path / "v.avi")
    assert read_record(tmp_path / "r.jsonl").footer["ended"] == "set-up failed"


def _link_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "mavlink-link" and t.is_alive()]


def test_a_session_over_the_loopback_vehicle_and_both_closed_after_it(tmp_path, clip):
    control = ControlConfig()
    mock_config = MockConfig(personality="ardupilot", speedup=4.0, start_armed_in_air_alt_m=20.0, start_mode="GUIDED")
    before = len(_link_threads())
    with loopback_vehicle(mock_config, lambda url: replay_link_config(url, control)) as (mock, link):
        assert link.autopilot is not None and link.cfg.url.startswith("udpout:127.0.0.1:")
        assert len(_link_threads()) == before + 1
        port = int(link.cfg.url.rsplit(":", 1)[1])
        session = FollowSession(build_tracker(TrackerSpec(name="mil")), _header(clip, control), link,
                                record_path=tmp_path / "r.jsonl")
        _fly(session, clip)
        session.end(0.4, "end of clip", "test over", then=lambda: mock.run_until(None))
    assert len(_link_threads()) == before  # the link's I/O thread stopped
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))  # the mock's socket is closed
    record = read_record(tmp_path / "r.jsonl")
    assert record.footer["ended"] == "end of clip" and len(record.frames) == len(clip.frames) - 1


def test_loopback_vehicle_stops_the_mock_when_the_link_cannot_connect():
    control = ControlConfig()
    started = []

    def wrong_system(url: str):
        started.append(url)
        return replay_link_config(url, control, target_system=42, discovery_timeout_s=1.0)

    with pytest.raises(DiscoveryTimeout):
        with loopback_vehicle(MockConfig(personality="ardupilot"), wrong_system):
            pass
    port = int(started[0].rsplit(":", 1)[1])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))  # the mock's socket is closed again


@pytest.mark.parametrize("kind, sock_type", [("udp", socket.SOCK_DGRAM), ("tcp", socket.SOCK_STREAM)])
def test_free_port_is_free_on_loopback(kind, sock_type):
    port = free_port(kind)
    assert 0 < port < 65536
    with socket.socket(socket.AF_INET, sock_type) as s:
        s.bind(("127.0.0.1", port))
