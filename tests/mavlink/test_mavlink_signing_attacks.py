"""MAVLink 2 signing under attack, over real UDP on 127.0.0.1.

The attack (issue 15, defect 1): a frame that carries a victim's signing stream id (link id, system,
component) and a huge timestamp but no valid signature. pymavlink 2.4.50 stores the stream timestamp
before it checks the signature, so every later genuine frame of that stream looked "old" and was dropped.
The app's link and the mock verify first (:func:`app.mavlink.signing.check_signature_verify_first`).
"""
from __future__ import annotations

import os
import socket
import time

import pytest

from app.mavlink.dialect import mav
from app.mavlink.config import CameraTrackingConfig, LinkConfig, SigningConfig
from app.mavlink.link import AutopilotLink
from app.mavlink.signing import check_signature_verify_first, signing_timestamp_now

from sim_replay.flights.loopback import free_port
from mavlink_helpers import recv_type, wait_until

KEY = bytes(range(32))
HUGE_TIMESTAMP = 2 ** 48 - 10


def _signed_encoder(src: tuple[int, int], key: bytes, link_id: int, timestamp: int) -> mav.MAVLink:
    enc = mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    enc.signing.secret_key = key
    enc.signing.sign_outgoing = True
    enc.signing.link_id = link_id
    enc.signing.timestamp = timestamp
    return enc


def forged_frames(src: tuple[int, int], link_id: int) -> list[bytes]:
    """Frames with the victim's stream id and a huge timestamp, signed with a key the attacker made up."""
    enc = _signed_encoder(src, os.urandom(32), link_id, HUGE_TIMESTAMP)
    return [bytes(enc.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0, 3).pack(enc)),
            bytes(enc.command_long_encode(1, 100, mav.MAV_CMD_CAMERA_STOP_TRACKING, 0, 0, 0, 0, 0, 0, 0, 0).pack(enc)),
            bytes(enc.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3).pack(enc))]


def _send(frames: list[bytes], port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        for f in frames:
            tx.sendto(f, ("127.0.0.1", port))


def _app_port(link: AutopilotLink) -> int:
    return link._conn.port.getsockname()[1]


def test_forged_frame_checker_keeps_stream_timestamps():
    """Unit level: a forged frame changes no state; a genuine one afterwards is accepted; replays are not."""
    rx = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    rx.signing.secret_key = KEY
    rx.signing.timestamp = signing_timestamp_now()
    genuine = _signed_encoder((1, 1), KEY, 0, signing_timestamp_now())
    first = bytearray(genuine.heartbeat_encode(2, 3, 0, 0, 0, 3).pack(genuine))
    assert check_signature_verify_first(rx, first, 1, 1)
    forged = bytearray(forged_frames((1, 1), 0)[0])
    before = dict(rx.signing.stream_timestamps), rx.signing.timestamp
    assert not check_signature_verify_first(rx, forged, 1, 1)
    assert (dict(rx.signing.stream_timestamps), rx.signing.timestamp) == before
    second = bytearray(genuine.heartbeat_encode(2, 3, 0, 0, 0, 3).pack(genuine))
    assert check_signature_verify_first(rx, second, 1, 1)
    assert not check_signature_verify_first(rx, second, 1, 1)  # replay
    assert not check_signature_verify_first(rx, first, 1, 1)  # stale


@pytest.mark.slow
def test_forged_autopilot_stream_does_not_stop_following(harness, tmp_path):
    mock, link = harness.flying("ardupilot", mock_kw={"signing_key": KEY},
                                link_kw={"signing": _key_file_config(tmp_path), "link_timeout_s": 1.0})
    victim_link_id = mock.links[0].conn.mav.signing.link_id
    assert link.stats.messages_received > 0
    # the attacker forges the autopilot's stream towards the app, and the app's stream towards the autopilot
    _send(forged_frames((1, 1), victim_link_id), _app_port(link))
    _send(forged_frames((1, 191), link.cfg.signing.link_id), mock.links[0].conn.port.getsockname()[1])
    t_sim = mock.sim_time_s
    t_end = time.monotonic() + 3 * link.cfg.link_timeout_s
    refused = 0
    while time.monotonic() < t_end:
        refused += not link.send_velocity_body(1.0, 0.0, 0.0, 0.0)
        time.sleep(0.05)
    assert refused == 0, link.can_command.reason
    assert not any(e.kind == "aborted" for e in list(link.events.queue))
    assert link.telemetry.heartbeat_age_s < 1.0
    # the mock still takes the app's genuine setpoints
    assert sum(sp.applied for sp in mock.setpoints_since(t_sim)) > 20
    # and the forged frames were counted as rejected signatures, not taken as messages
    assert link.encoder.signing.badsig_count >= 3


def _key_file_config(tmp_path) -> SigningConfig:
    path = tmp_path / "mavlink.key"
    path.write_text(KEY.hex())
    path.chmod(0o600)
    return SigningConfig(key_file=str(path))


def test_forged_ground_station_stream_does_not_silence_gcs_commands(harness, tmp_path):
    mock, ports = harness.mock("ardupilot", n_ports=2, signing_key=KEY)
    link = harness.link(ports[0], signing=_key_file_config(tmp_path),
                        camera_tracking=CameraTrackingConfig(gcs_system_ids=(255,)))
    gcs = harness.gcs(ports[1], sysid=255, compid=190)
    gcs.setup_signing(KEY, sign_outgoing=True, link_id=5)
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def stop_tracking_ack():
        for _ in range(5):
            gcs.mav.command_long_send(1, 100, mav.MAV_CMD_CAMERA_STOP_TRACKING, 0, 0, 0, 0, 0, 0, 0, 0)
            ack = recv_type(gcs, "COMMAND_ACK", 1.0, lambda m: m.command == mav.MAV_CMD_CAMERA_STOP_TRACKING)
            if ack is not None:
                return ack
        return None

    ack = stop_tracking_ack()
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
    link.camera_tracking.events.get(timeout=5.0)
    # the attacker forges the GCS's stream at the autopilot (which routes it) and at the app directly
    forged = forged_frames((255, 190), 5)
    _send(forged, ports[1])
    _send(forged, _app_port(link))
    time.sleep(0.3)
    assert link.camera_tracking.events.empty()  # the forged STOP_TRACKING was not taken
    ack = stop_tracking_ack()
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
    assert link.camera_tracking.events.get(timeout=5.0) is not None


def test_unsigned_v1_wrong_key_stale_and_replayed_frames_are_dropped(tmp_path):
    from pymavlink.dialects.v10 import ardupilotmega as mav1

    key_file = tmp_path / "k.key"
    key_file.write_text(KEY.hex())
    port = free_port()
    link = AutopilotLink(LinkConfig(url=f"udpin:127.0.0.1:{port}", signing=SigningConfig(key_file=str(key_file)),
                                    camera_tracking=CameraTrackingConfig(gcs_system_ids=(255,))))
    link.start()
    try:
        def stop_cmd(enc):
            return bytes(enc.command_long_encode(1, 100, mav.MAV_CMD_CAMERA_STOP_TRACKING, 0, 0, 0, 0, 0, 0, 0, 0)
                         .pack(enc))

        now = signing_timestamp_now()
        genuine = _signed_encoder((255, 190), KEY, 3, now)
        accepted = stop_cmd(genuine)
        _send([accepted], port)
        assert link.camera_tracking.events.get(timeout=5.0) is not None
        v1 = mav1.MAVLink(None, srcSystem=255, srcComponent=190)
        bad = [stop_cmd(mav.MAVLink(None, srcSystem=255, srcComponent=190)),  # unsigned
               bytes(v1.command_long_encode(1, 100, mav.MAV_CMD_CAMERA_STOP_TRACKING, 0, 0, 0, 0, 0, 0, 0, 0)
                     .pack(v1)),  # MAVLink 1
               stop_cmd(_signed_encoder((255, 190), os.urandom(32), 3, now + 10 ** 6)),  # wrong key
               stop_cmd(_signed_encoder((255, 190), KEY, 3, now - 100)),  # stale: older than the stream
               stop_cmd(_signed_encoder((255, 190), KEY, 9, now - 2 * 6000 * 1000 - 10 ** 6)),  # old new stream
               accepted]  # replayed
        rejected0 = link.encoder.signing.reject_count + link.encoder.signing.badsig_count
        _send(bad, port)
        wait_until(lambda: link.encoder.signing.reject_count + link.encoder.signing.badsig_count >= rejected0 + 6, 5,
                   "all six frames rejected")
        time.sleep(0.2)
        assert link.camera_tracking.events.empty()
        # genuine traffic still flows after all that
        _send([stop_cmd(genuine)], port)
        assert link.camera_tracking.events.get(timeout=5.0) is not None
    finally:
        link.close()
