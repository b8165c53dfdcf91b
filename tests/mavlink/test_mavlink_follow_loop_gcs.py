"""Ground-station target selection through the mock autopilot into a running follow loop with the real MIL
tracker: the COMMAND_ACK is the tracker's real outcome, a box it cannot start on is DENIED with a STATUSTEXT
reason, and nothing a ground station selects can crash the loop (issue 15, defect 2)."""
from __future__ import annotations

import pytest

import time

from app.mavlink.dialect import mav

from loop_helpers import Replies, gcs_setup, mil_loop, run_until, scene_frames
from mavlink_helpers import recv_type


@pytest.mark.slow
def test_selection_ack_is_the_trackers_real_outcome(harness):
    mock, link, gcs = gcs_setup(harness)
    loop = mil_loop(link)
    frames = scene_frames()
    replies = Replies(gcs)
    loop.process(next(frames))

    def select(command, *params):
        replies.acks.clear()
        replies.texts.clear()
        gcs.mav.command_long_send(1, 100, command, 0, *(list(params) + [0.0] * (7 - len(params))))
        assert run_until(loop, frames, replies, lambda: replies.ack_for(command) is not None, 5.0), "no ACK"
        run_until(loop, frames, replies, lambda: False, 0.2)  # the STATUSTEXT may trail the ACK
        return replies.ack_for(command).result

    # a point at the very corner: the box is clipped to the frame and MIL starts on it
    assert select(mav.MAV_CMD_CAMERA_TRACK_POINT, 0.0, 0.0, 0.0) == mav.MAV_RESULT_ACCEPTED
    assert loop.tracking
    # the whole frame: MIL cannot start (no room for negative samples) -> DENIED with the reason
    assert select(mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0.0, 0.0, 1.0, 1.0) == mav.MAV_RESULT_DENIED
    texts = [t for c, t in replies.texts if c == 100]
    assert any(t.startswith("tracking request denied:") and "cannot start" in t for t in texts), replies.texts
    # a point with a radius of one pixel: too small a box -> DENIED
    assert select(mav.MAV_CMD_CAMERA_TRACK_POINT, 0.5, 0.5, 0.002) == mav.MAV_RESULT_DENIED
    assert any("at least 8x8" in t for c, t in replies.texts if c == 100), replies.texts
    # the loop is alive and still tracks the earlier target; a good box is accepted
    assert loop.tracking
    assert select(mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0.42, 0.4, 0.58, 0.6) == mav.MAV_RESULT_ACCEPTED
    assert run_until(loop, frames, replies, lambda: loop.follower.state.value == "following", 5.0)
    assert link.following


@pytest.mark.slow
def test_selection_not_taken_without_frames_is_temporarily_rejected(harness):
    mock, link, gcs = gcs_setup(harness)
    loop = mil_loop(link)
    frames = scene_frames()
    loop.process(next(frames))
    gcs.mav.command_long_send(1, 100, mav.MAV_CMD_CAMERA_TRACK_POINT, 0, 0.5, 0.5, 0.0, 0, 0, 0, 0)
    ack = recv_type(gcs, "COMMAND_ACK", 5.0, lambda m: m.command == mav.MAV_CMD_CAMERA_TRACK_POINT)
    assert ack is not None and ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    time.sleep(0.1)
    loop.process(next(frames))  # the expired request is skipped, not acted on later
    assert not loop.tracking
