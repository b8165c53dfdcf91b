"""Link loss over real UDP (issue 15, defect 10). The rule:

* the link is lost once the autopilot's HEARTBEAT is overdue: later than its expected arrival (measured
  interval) by ``heartbeat_missed_allowed`` intervals plus ``heartbeat_margin_s``, well under
  ``link_timeout_s``; from then on no setpoint goes out (the next control cycle is refused);
* one zero-velocity setpoint is sent at detection (best-effort brake);
* after the link comes back, following re-engages only on a new pilot entry into the follow mode or a new
  ground-station track command, never by itself.
"""
from __future__ import annotations

import pytest

import time

from app.mavlink.dialect import mav

from loop_helpers import Replies, gcs_setup, mil_loop, run_until, scene_frames
from mavlink_helpers import wait_until

CYCLE_S = 0.05


def _nonzero(sp) -> bool:
    s = sp.setpoint
    return any(v != 0.0 for v in (s.vx_m_s, s.vy_m_s, s.vz_m_s, s.yaw_rate_rad_s))


@pytest.mark.slow
def test_setpoints_stop_within_one_cycle_of_an_overdue_heartbeat_and_one_brake(harness):
    mock, link = harness.flying("ardupilot")
    wait_until(lambda: link.heartbeat_interval_s is not None and link.heartbeat_interval_s < 0.2, 5,
               "the 4 Hz (simulated) HEARTBEAT interval to be measured")
    overdue = link.heartbeat_overdue_s
    assert overdue < link.cfg.link_timeout_s / 2
    for _ in range(10):
        assert link.send_velocity_body(1.0, 0.0, 0.0, 0.0)
        time.sleep(CYCLE_S)
    mock.cut_link()
    cut_at = time.monotonic()
    refused_at = None
    while time.monotonic() - cut_at < 2.0:
        t = time.monotonic()
        if not link.send_velocity_body(1.0, 0.0, 0.0, 0.0) and refused_at is None:
            refused_at = t
        time.sleep(CYCLE_S)
    last_hb = link.telemetry.heartbeat_time_s
    assert last_hb is not None and refused_at is not None
    # nothing non-zero left after the HEARTBEAT became overdue, and the first refusal came within one cycle
    after = [s for s in link.sent_setpoints if s.time_s > cut_at]
    assert all(s.time_s <= last_hb + overdue + 0.01 for s in after if _nonzero(s)), (last_hb, overdue, after)
    assert refused_at - (last_hb + overdue) < CYCLE_S + 0.03
    brakes = [s for s in after if s.kind == "brake"]
    assert len(brakes) == 1 and not _nonzero(brakes[0])
    assert abs(brakes[0].time_s - (last_hb + overdue)) < 0.1
    assert sum(_nonzero(s) for s in after) <= overdue / CYCLE_S + 2
    aborted = [e for e in list(link.events.queue) if e.kind == "aborted"]
    assert aborted and "link lost" in aborted[-1].reason


def _setpoints_after(link, t: float) -> int:
    return sum(1 for s in list(link.sent_setpoints) if s.time_s > t and s.kind == "setpoint")


@pytest.mark.slow
def test_following_reengages_only_on_pilot_entry_or_gcs_command(harness):
    mock, link, gcs = gcs_setup(harness)
    loop = mil_loop(link)
    frames = scene_frames()
    assert loop.select_target(next(frames), (140, 100, 40, 40))
    assert run_until(loop, frames, None, lambda: link.following and _setpoints_after(link, 0) > 5, 10.0)

    def cut_and_restore() -> float:
        mock.cut_link()
        assert run_until(loop, frames, None, lambda: not link.following, 5.0), "link loss not noticed"
        # the link's reader thread notices first; the follower aborts on the loop's next frame (CI, loaded 2-core
        # host: the check right after the link's flag once saw 'following')
        assert run_until(loop, frames, None, lambda: loop.follower.state.value == "aborted", 1.0), \
            loop.follower.state.value
        run_until(loop, frames, None, lambda: False, 0.5)
        mock.restore_link()
        assert run_until(loop, frames, None, lambda: link.link_alive, 5.0)
        back = time.monotonic()
        run_until(loop, frames, None, lambda: False, 1.5)  # link back, vehicle still in GUIDED
        return back

    back = cut_and_restore()
    assert not link.following and _setpoints_after(link, back) == 0, "following re-engaged by itself"
    assert loop.follower.state.value == "aborted"
    # the pilot leaves the follow mode and enters it again: that is an explicit entry
    mock.pilot_set_mode("LOITER")
    assert run_until(loop, frames, None, lambda: link.telemetry.mode == "LOITER", 5.0)
    assert _setpoints_after(link, back) == 0
    mock.pilot_set_mode("GUIDED")
    entered = time.monotonic()
    assert run_until(loop, frames, None, lambda: _setpoints_after(link, entered) > 5, 5.0), "pilot entry ignored"
    # another loss; this time a ground-station track command re-engages
    back = cut_and_restore()
    assert _setpoints_after(link, back) == 0
    replies = Replies(gcs)
    gcs.mav.command_long_send(1, 100, mav.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0, 0.42, 0.4, 0.58, 0.6, 0, 0, 0)
    assert run_until(loop, frames, replies, lambda: replies.ack_for(mav.MAV_CMD_CAMERA_TRACK_RECTANGLE), 5.0)
    assert replies.ack_for(mav.MAV_CMD_CAMERA_TRACK_RECTANGLE).result == mav.MAV_RESULT_ACCEPTED
    commanded = time.monotonic()
    assert run_until(loop, frames, None, lambda: _setpoints_after(link, commanded) > 5, 5.0), "GCS command ignored"
