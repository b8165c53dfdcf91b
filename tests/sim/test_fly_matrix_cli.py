"""`sglafollow fly-matrix`: real closed-loop flights (mocked autopilots over loopback UDP, synthetic camera, the
app's follow loop) scored into the goal table."""
from __future__ import annotations

import pytest

import json

from app.cli import main
from sim_replay.report.verdict import MATRIX_GOALS


@pytest.mark.slow
def test_fly_matrix_flies_every_cell_and_writes_the_table(tmp_path, capsys):
    out = tmp_path / "matrix"
    argv = ["fly-matrix", "--scenarios", "straight_road,default", "--seeds", "101,", "--personality", "both",
            "--tracker", "mil", "--duration", "4", "--workers", "2", "--out", str(out)]
    assert main(argv) == 0
    data = json.loads((out / "matrix.json").read_text())
    assert [(r["scenario"], r["personality"]) for r in data["rows"]] == [
        ("straight_road", "ardupilot"), ("straight_road", "px4"), ("default", "ardupilot"), ("default", "px4")]
    assert len(data["flights"]) == 4 and all(f["error"] is None and f["held_out"] for f in data["flights"])
    for row in data["rows"]:
        assert row["cells"]["target_in_frame"]["seeds_measured"] == 1
        assert set(row["cells"]) == {g.key for g in MATRIX_GOALS}
        # MIL may take a while to lock on a busy machine: engaged or not, the cell says which
        assert row["cells"]["engage_transient"]["mark"] in ("pass", "fail", "not measured")
    for scenario in ("straight_road", "default"):
        for personality in ("ardupilot", "px4"):
            flight = out / scenario / personality / "seed101"
            assert (flight / "record.jsonl").is_file()
            assert "follow_quality" in json.loads((flight / "metrics.json").read_text())
    table = (out / "matrix.md").read_text()
    printed = capsys.readouterr().out
    assert "| **goal** |" in table and table.splitlines()[0] in printed
    assert "goal met on" in printed
