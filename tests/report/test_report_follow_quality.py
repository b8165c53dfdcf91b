"""Follow-quality metrics of issue 16 (steady jerk, gimbal-rate noise, re-acquisition after occlusion,
engagement transient), measured on small synthetic records written by the app's recorder, and the matrix goals
and table of ``sglafollow fly-matrix`` built from them."""
from __future__ import annotations

import math

import pytest

from common.errors import UserError
from app.flight_record import read_record
from report_records import make_frame, make_truth, write_record
from sim_replay.flights.matrix import FlightOutcome, abort_of, markdown_table, rows_of
from sim_replay.report.metrics import compute_metrics
from sim_replay.report.verdict import MATRIX_GOALS, Mark, flight_verdict

DT = 1.0 / 15.0


def _flight(n: int = 150, *, vx=None, gimbal=None, target_speed: float = 2.0, occluded=(), lost=(),
            engage_at: int = 5, distance=None) -> list[dict]:
    """Acquiring until ``engage_at``, then following a target driving north at ``target_speed`` 10 m ahead."""
    frames = []
    for i in range(n):
        t = i * DT
        state = "acquiring" if i < engage_at else ("lost" if i in lost else "following")
        transitions = [("acquiring", "following")] if i == engage_at else []
        target_n = 10.0 + target_speed * t
        vehicle_n = target_speed * t
        hidden = i in occluded
        command = {"vx_body_m_s": vx(i) if vx else target_speed,
                   "gimbal_pitch_rate_rad_s": gimbal(i) if gimbal else 0.0}
        frames.append(make_frame(i, t, state=state, transitions=transitions, command=command,
                                 box=None if hidden else (310, 230, 20, 20),
                                 truth=make_truth(visible=0.0 if hidden else 1.0,
                                                  distance_m=distance(i) if distance else 10.0,
                                                  target_ne_m=(target_n, 0.0), vehicle_ne_m=(vehicle_n, 0.0))))
    return frames


def _quality(tmp_path, frames, name="r.jsonl"):
    m = compute_metrics(read_record(write_record(tmp_path / name, frames)))
    return m, m.follow_quality


def test_smooth_quiet_flight_passes_and_noise_is_measured(tmp_path) -> None:
    m, q = _quality(tmp_path, _flight())
    assert q.steady_frames > 90 and q.velocity_jerk_rms_steady_m_s3 == pytest.approx(0.0, abs=1e-9)
    assert q.gimbal_rate_noise_rms_deg_s == pytest.approx(0.0, abs=1e-9)
    assert q.engagements == 1 and q.engage_against_frames == 0
    # alternating +-0.1 rad/s on the gimbal and +-0.05 m/s on the speed: chatter, measured as such
    chatter = _flight(gimbal=lambda i: 0.1 * (-1) ** i, vx=lambda i: 2.0 + 0.05 * (-1) ** i)
    _, q2 = _quality(tmp_path, chatter, "chatter.jsonl")
    assert q2.gimbal_rate_noise_rms_deg_s == pytest.approx(math.degrees(0.1), rel=0.1)
    assert q2.velocity_jerk_rms_steady_m_s3 == pytest.approx(4 * 0.05 / DT ** 2, rel=0.05)
    marks = {c.goal.key: c.mark for c in flight_verdict(compute_metrics(read_record(tmp_path / "chatter.jsonl")),
                                                        MATRIX_GOALS)}
    assert marks["velocity_jerk_steady"] is Mark.FAIL and marks["gimbal_rate_noise"] is Mark.FAIL
    assert marks["reacquired"] is Mark.NOT_MEASURED  # no occlusion in this flight


def test_accelerating_target_is_not_steady(tmp_path) -> None:
    frames = _flight()
    for i, f in enumerate(frames):  # the target accelerates at 1 m/s^2 after frame 60
        t = i * DT
        extra = 0.5 * max(0.0, t - 4.0) ** 2
        f["truth"]["target_ne_m"][0] += extra
    _, q = _quality(tmp_path, frames)
    _, steady = _quality(tmp_path, _flight(), "steady.jsonl")
    assert q.steady_frames < steady.steady_frames - 50


def test_engagement_against_the_needed_motion_is_counted(tmp_path) -> None:
    backing = _flight(vx=lambda i: -1.0 if 5 <= i < 20 else 2.0)  # backs off while the target drives away
    _, q = _quality(tmp_path, backing)
    assert q.engage_against_frames == 15 and q.engage_worst_against_m_s == pytest.approx(1.0)


def test_reacquisition_after_occlusion(tmp_path) -> None:
    occ = set(range(60, 80))
    _, ok = _quality(tmp_path, _flight(occluded=occ), "ok.jsonl")
    assert (ok.occlusions, ok.occlusions_reacquired) == (1, 1)
    never = _flight(n=150, occluded=occ, lost=set(range(60, 150)))
    _, q = _quality(tmp_path, never, "never.jsonl")
    assert (q.occlusions, q.occlusions_reacquired) == (1, 0)


def _outcome(seed: int, jerk: float, reacquired: float | None, error: str | None = None) -> FlightOutcome:
    goals = {g.key: (1.0, "x", "pass") for g in MATRIX_GOALS}
    goals["target_in_frame"] = (100.0, "100 %", "pass")
    goals["velocity_jerk_steady"] = (jerk, f"{jerk}", "pass" if jerk <= 5 else "fail")
    goals["reacquired"] = (reacquired, "yes", "pass")
    goals["engage_transient"] = (0.0, "0", "pass")
    return FlightOutcome("turns", seed, "px4", 3, goals=goals if error is None else {}, error=error)


def test_matrix_rows_need_every_seed_except_for_the_reacquisition_share() -> None:
    rows = rows_of([_outcome(101, 3.0, 100.0), _outcome(102, 4.0, 100.0)])
    assert rows[0].passed and rows[0].cells["velocity_jerk_steady"].worst == 4.0
    rows = rows_of([_outcome(101, 3.0, 100.0), _outcome(102, 6.0, 100.0)])  # one seed misses the jerk goal
    assert not rows[0].passed and rows[0].cells["velocity_jerk_steady"].mark is Mark.FAIL
    ten = [_outcome(100 + k, 1.0, 0.0 if k == 0 else 100.0) for k in range(10)]  # 9 of 10 seeds re-acquire
    assert rows_of(ten)[0].cells["reacquired"].mark is Mark.PASS
    five = [_outcome(100 + k, 1.0, 0.0 if k == 0 else 100.0) for k in range(5)]  # 4 of 5: 80 %
    assert rows_of(five)[0].cells["reacquired"].mark is Mark.FAIL
    failed = rows_of([_outcome(101, 1.0, 100.0), _outcome(102, 1.0, None, error="UserError: boom")])
    assert not failed[0].passed and failed[0].errors == ["seed 102: UserError: boom"]
    table = markdown_table(failed)
    assert "| **goal** |" in table and "≤ 5 m/s^3 RMS" in table and "FAIL** (flight error)" in table


def test_an_aborted_flight_is_a_matrix_error_not_a_pass() -> None:
    """A flight whose follow loop aborted (here: the link watchdog) has only the frames before the abort to
    score: the matrix must fail it and say why, not show a 0 % distance error as a pass."""
    frames = [{"follow": {"transitions": [{"from": "idle", "to": "acquiring", "reason": "follow requested",
                                           "t_s": 0.0}]}},
              {"follow": {"transitions": []}},
              {"follow": {"transitions": [{"from": "following", "to": "aborted",
                                           "reason": "link to the autopilot lost", "t_s": 0.5333}]}},
              {"follow": {"transitions": []}}]
    assert abort_of(frames) == "follow aborted at 0.53 s: link to the autopilot lost"
    assert abort_of(frames[:2]) is None and abort_of([{}]) is None


@pytest.mark.parametrize("text,seeds", [("3", [101, 102, 103]), ("101,", [101]), ("7,9", [7, 9]),
                                        ("101-103", [101, 102, 103])])
def test_fly_matrix_seed_option(text, seeds) -> None:
    from app.commands.fly_matrix import parse_seeds

    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["0", "101", "x", "5,5", "9-3", "-1,"])
def test_fly_matrix_bad_seed_option_is_one_clear_error(text) -> None:
    from app.commands.fly_matrix import parse_seeds

    with pytest.raises(UserError, match="--seeds"):
        parse_seeds(text)


def test_fly_matrix_unknown_scenario_exits_2(capsys) -> None:
    from app.cli import main

    assert main(["fly-matrix", "--scenarios", "no_such_scenario", "--tracker", "mil"]) == 2
    err = capsys.readouterr().err
    assert "--scenarios" in err and "no_such_scenario" in err and "Traceback" not in err
