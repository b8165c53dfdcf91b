"""``sglafollow benchmark --through-link``: the follow loop on benchmark sequences, setpoints over real MAVLink
(loopback UDP) to a mocked autopilot, controller statistics per sequence; and ``--dataset synthetic`` scoring."""
from __future__ import annotations

import json

import pytest

from app.cli import main
from sim_replay.benchmarking.benchmark import link_files
from sim_replay.evaluation.results_io import read_result_boxes

SCENARIO = """
description = "test: a car on a straight road"
duration_s = {duration}
seed = {seed}

[camera]
width_px = 192
height_px = 108
fps = 10.0

[vehicle]
height_m = 20.0
follow_distance_m = 20.0

[[targets]]
kind = "car"
color_rgb = [220, 30, 30]
waypoints = [[0, 0], [300, 0]]
speeds = [[0, 0.0], [0.5, {speed}]]
"""


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    root = tmp_path_factory.mktemp("link_scenarios")
    (root / "slow.toml").write_text(SCENARIO.format(duration=3.0, seed=1, speed=4.0))
    (root / "fast.toml").write_text(SCENARIO.format(duration=2.5, seed=2, speed=9.0))
    return root


@pytest.fixture(scope="module")
def linked_run(scenarios, tmp_path_factory):
    out = tmp_path_factory.mktemp("link_out")
    return out, _run(scenarios, out)


def _run(root, out):
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        # The product's tracker (the shipped weights) gives a meaningful confidence on these small frames;
        # MIL's colour-histogram confidence is too noisy on a 10 px car to keep the state machine engaged.
        rc = main(["benchmark", "--dataset", "synthetic", "--root", str(root), "--tracker", "sglatrack",
                   "--out", str(out), "--through-link", "--json"])
    assert rc == 0
    return json.loads(buf.getvalue())


@pytest.mark.slow
def test_sequences_are_scored(linked_run):
    out, data = linked_run
    overall = data["trackers"][0]["overall"]
    assert 0.0 <= overall["auc"] <= 1.0 and overall["auc"] > 0.2  # MIL follows a lone car on a plain road
    per_seq = data["trackers"][0]["per_sequence"]
    assert set(per_seq) == {"slow", "fast"}
    assert len(read_result_boxes(out / "slow.txt")) == 30 and len(read_result_boxes(out / "fast.txt")) == 25
    assert {r["sequence"]: r["status"] for r in data["runs"]} == {"slow": "done", "fast": "done"}


@pytest.mark.slow
def test_controller_statistics_and_the_mock_received_setpoints(linked_run):
    out, data = linked_run
    link = data["through_link"]
    assert set(link) == {"slow", "fast"}
    for name, n in (("slow", 30), ("fast", 25)):
        c = link[name]
        assert c["frames"] == n - 1  # frame 0 initialises the tracker
        assert c["setpoints_sent"] > 0
        # What the mock parsed from the UDP bytes: every sent setpoint (plus the final brake) arrived ...
        assert c["setpoints_received"] >= c["setpoints_sent"]
        # ... and the mock, airborne in GUIDED, applied them.
        assert c["setpoints_applied"] >= c["setpoints_sent"]
        for axis in ("vx_m_s", "vy_m_s", "vz_m_s", "yaw_rate_rad_s"):
            a = c[axis]
            assert a["mean_abs"] is not None and 0.0 <= a["mean_abs"] <= a["max_abs"]
        assert c["vx_m_s"]["max_abs"] <= 10.0 + 1e-9  # clamped to the configured limit
        assert c["saturation_time_s"] is not None and c["saturation_time_s"] >= 0.0
        assert sum(c["time_in_state_s"].values()) == pytest.approx((n - 2) / 10.0)
        assert c["coasting"]["count"] >= 0 and c["lost"]["count"] >= 0
        assert c["latency_total_ms_p50"] > 0 and c["latency_total_ms_p99"] >= c["latency_total_ms_p50"]
        record, stats = link_files(out, name)
        assert record.is_file() and stats.is_file() and c["record"] == str(record)
        lines = [json.loads(x) for x in record.read_text().splitlines()]
        assert lines[0]["type"] == "header" and lines[-1]["type"] == "footer"
        assert any(ln.get("kind") == "engage" for ln in lines if ln["type"] == "event")
    # The follow logic engaged and followed (not only held position) on both sequences.
    assert all(link[n]["time_in_state_s"]["following"] > 0.5 for n in ("slow", "fast"))


@pytest.mark.slow
def test_resumed_run_keeps_the_statistics_and_table_output(linked_run, scenarios, capsys):
    out, data = linked_run
    again = _run(scenarios, out)
    assert {r["status"] for r in again["runs"]} == {"resumed"}
    assert again["through_link"] == data["through_link"]
    assert main(["benchmark", "--dataset", "synthetic", "--root", str(scenarios), "--tracker", "mil", "--out",
                 str(out), "--through-link"]) == 0
    text = capsys.readouterr().out
    assert "Controller through the link" in text and "slow" in text and "fast" in text
    # Another seed into the same folder is refused instead of resuming other frames' results.
    assert main(["benchmark", "--dataset", "synthetic", "--root", str(scenarios), "--seed", "7", "--tracker", "mil",
                 "--out", str(out)]) == 2
    assert "holds results of another dataset" in capsys.readouterr().err


def test_config_needs_through_link(scenarios, tmp_path, capsys):
    assert main(["benchmark", "--dataset", "synthetic", "--root", str(scenarios), "--tracker", "mil", "--out",
                 str(tmp_path), "--config", str(tmp_path / "x.toml")]) == 2
    assert "--config is the control configuration of --through-link" in capsys.readouterr().err
