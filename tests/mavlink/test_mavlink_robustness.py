"""Fuzzing the app's receiving socket, and MAVLink 2 signing between the link and the mock."""
from __future__ import annotations

import random
import socket
import time

import pytest

from app.mavlink.dialect import mav
from app.mavlink.config import CameraTrackingConfig, LinkConfig, SigningConfig
from app.mavlink.errors import LinkConfigError
from app.mavlink.link import AutopilotLink

from sim_replay.flights.loopback import free_port
from mavlink_helpers import recv_type, wait_until


def _frames(rng: random.Random, n: int) -> list[bytes]:
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    good = [bytes(enc.heartbeat_encode(2, 3, 0, 5, 3, 3).pack(enc)),
            bytes(enc.attitude_encode(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(enc)),
            bytes(enc.command_long_encode(1, 100, 2005, 0, 0.1, 0.1, 0.2, 0.2, 0, 0, 0).pack(enc))]
    out = []
    for i in range(n):
        kind = i % 4
        if kind == 0:
            out.append(rng.randbytes(rng.randint(1, 300)))
        elif kind == 1:
            g = rng.choice(good)
            out.append(g[: rng.randint(1, len(g) - 1)])
        elif kind == 2:
            g = bytearray(rng.choice(good))
            g[rng.randrange(1, len(g))] ^= 1 << rng.randrange(8)
            out.append(bytes(g))
        else:
            out.append(b"\xfd" + rng.randbytes(rng.randint(5, 60)))
    return out


def test_fuzz_receiving_socket_never_crashes(harness):
    port = free_port()
    link = AutopilotLink(LinkConfig(url=f"udpin:127.0.0.1:{port}", camera_tracking=CameraTrackingConfig(
        gcs_system_ids=(1,))))
    link.start()
    try:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rng = random.Random(1234)
        frames = _frames(rng, 20000)
        for i in range(0, len(frames), 500):  # paced so the socket buffer does not overflow
            for f in frames[i:i + 500]:
                tx.sendto(f, ("127.0.0.1", port))
            wait_until(lambda: link.stats.bad_data + link.stats.messages_received > 0, 10)
            time.sleep(0.02)
        wait_until(lambda: link.stats.bad_data > 5000, 60, "bad frames counted")
        enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        for _ in range(20):
            tx.sendto(bytes(enc.heartbeat_encode(2, 3, 1, 4, 4, 3).pack(enc)), ("127.0.0.1", port))
            time.sleep(0.02)
        wait_until(lambda: link.telemetry.mode == "GUIDED", 30, "a valid HEARTBEAT after the fuzz")
        assert link._thread is not None and link._thread.is_alive()
        assert link.stats.messages_received > 0
        tx.close()
    finally:
        link.close()


def test_signing_accepts_signed_and_rejects_unsigned_or_wrong(harness, tmp_path):
    key = bytes(range(32))
    key_file = tmp_path / "mavlink.key"
    key_file.write_text(key.hex())
    mock, ports = harness.mock("ardupilot", n_ports=2, signing_key=key)
    link = harness.link(ports[0], signing=SigningConfig(key_file=str(key_file)))
    assert link.telemetry.autopilot is not None  # signed traffic both ways works
    # an unsigned and a wrongly signed GCS command to the camera are rejected by the app
    unsigned = harness.gcs(ports[1])
    wrong = harness.gcs(ports[1], sysid=255, compid=191 + 1)
    wrong.setup_signing(bytes(32), sign_outgoing=True)
    before = link.camera_tracking.accepted_commands
    for conn in (unsigned, wrong):
        for _ in range(3):
            conn.mav.command_long_send(1, 100, mav.MAV_CMD_CAMERA_STOP_TRACKING, 0, 0, 0, 0, 0, 0, 0, 0)
            time.sleep(0.05)
    time.sleep(0.5)
    assert link.camera_tracking.events.empty()
    assert link.camera_tracking.accepted_commands == before
    # the mock itself also refuses them (it forwards raw bytes only for messages it accepted)
    good = harness.gcs(ports[1], sysid=255, compid=190)
    good.setup_signing(key, sign_outgoing=True)
    good.mav.command_long_send(1, 100, mav.MAV_CMD_CAMERA_STOP_TRACKING, 0, 0, 0, 0, 0, 0, 0, 0)
    assert link.camera_tracking.events.get(timeout=5.0) is not None
    ack = recv_type(good, "COMMAND_ACK", 5.0, lambda m: m.command == mav.MAV_CMD_CAMERA_STOP_TRACKING)
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED


def test_signing_rejects_at_app_level(harness, tmp_path):
    key_file = tmp_path / "k.key"
    key_file.write_text(bytes(range(32)).hex())
    port = free_port()
    link = AutopilotLink(LinkConfig(url=f"udpin:127.0.0.1:{port}", signing=SigningConfig(key_file=str(key_file))))
    link.start()
    try:
        enc = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(10):
            tx.sendto(bytes(enc.command_long_encode(1, 100, 2010, 0, 0, 0, 0, 0, 0, 0, 0).pack(enc)),
                      ("127.0.0.1", port))
        wait_until(lambda: link.stats.signature_rejected >= 5, 10, "unsigned commands rejected")
        assert link.camera_tracking.events.empty()
        tx.close()
    finally:
        link.close()


def test_bad_key_file_is_a_clear_user_error(tmp_path):
    bad = tmp_path / "short.key"
    bad.write_text("abcd")
    with pytest.raises(LinkConfigError, match="short.key.*64 hex"):
        AutopilotLink(LinkConfig(url="udpin:127.0.0.1:0", signing=SigningConfig(key_file=str(bad))))
    with pytest.raises(LinkConfigError, match="file not found"):
        AutopilotLink(LinkConfig(url="udpin:127.0.0.1:0", signing=SigningConfig(key_file=str(tmp_path / "no"))))
