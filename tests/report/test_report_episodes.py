"""Follow-state metrics on hand-computed records: lost/coasting episodes, re-acquisitions, time in state,
overview (frames, dropped frames, duration)."""
from __future__ import annotations

import pytest

from app.flight_record import read_record
from report_records import make_frame
from sim_replay.report import compute_metrics

DT = 0.25  # exact in binary: lengths compare exactly


def _states_record(record_path, states, transitions=None, **kw):
    transitions = transitions or {}
    frames = []
    for i, s in enumerate(states):
        if i in transitions:
            changes = transitions[i]
        else:
            changes = [(states[i - 1], s)] if i and states[i - 1] != s else []
        frames.append(make_frame(i, 10.0 + i * DT, state=s, transitions=changes))
    return compute_metrics(read_record(record_path(frames, **kw)))


def test_lost_and_coasting_episodes_and_reacquisitions(record_path):
    states = ["acquiring", "following", "following", "coasting", "coasting", "following", "coasting", "lost",
              "lost", "lost", "acquiring", "following", "coasting", "lost"]
    m = _states_record(record_path, states, dropped_frames=3)
    assert m.coasting_episodes.count == 3
    assert m.coasting_episodes.lengths_s == [0.5, 0.25, 0.25]
    assert m.coasting_episodes.ongoing_at_end is False
    assert m.lost_episodes.count == 2
    assert m.lost_episodes.lengths_s == [0.75, 0.0]  # the last frame adds no time
    assert m.lost_episodes.longest_s == 0.75 and m.lost_episodes.total_s == 0.75
    assert m.lost_episodes.ongoing_at_end is True
    r = m.reacquisitions
    assert (r.coasting_to_following, r.lost_to_acquiring, r.lost_to_following, r.total) == (1, 1, 0, 2)
    o = m.overview
    assert o.frames == 14 and o.dropped_frames == 3 and o.ended == "end of source"
    assert o.duration_s == pytest.approx(13 * DT)
    assert o.time_in_state_s == {"idle": 0.0, "acquiring": 0.5, "following": 1.0, "coasting": 1.0, "lost": 0.75,
                                 "aborted": 0.0}
    assert sum(o.time_in_state_s.values()) == pytest.approx(o.duration_s)


def test_transitions_within_one_step_count(record_path):
    # lost -> acquiring -> following inside one control step: only the recorded transitions show it
    states = ["following", "coasting", "lost", "following"]
    m = _states_record(record_path, states, transitions={3: [("lost", "acquiring"), ("acquiring", "following")]})
    r = m.reacquisitions
    assert (r.lost_to_acquiring, r.lost_to_following, r.coasting_to_following) == (1, 0, 0)


def test_state_change_without_recorded_transition_is_inferred(record_path):
    states = ["following", "coasting", "following", "lost", "following"]
    m = _states_record(record_path, states, transitions={i: [] for i in range(5)})
    r = m.reacquisitions
    assert (r.coasting_to_following, r.lost_to_following, r.total) == (1, 1, 2)


def test_record_without_footer_has_no_dropped_frame_count(record_path):
    m = _states_record(record_path, ["following"] * 3, footer=False)
    assert m.overview.dropped_frames is None and m.overview.ended is None
    assert "footer" in m.unavailable["overview.dropped_frames"]
