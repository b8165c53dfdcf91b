"""Table of user mistakes over every command's path and number options: each must exit 2 with ONE line
``sglafollow: error: ...`` naming the option or the value, no traceback, and nothing written.

Rows run in-process through :func:`app.cli.main` (fast); the ``run`` start-up errors that used to abort the
interpreter (exit 134) are also checked in subprocesses, ten times in a row.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from app.cli import main
from app.demo_video import generate_demo_clip

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "report"))
from report_records import make_frame, write_record  # noqa: E402  (the report tests' record builders)

#: A folder nothing can be written to, even as root (procfs accepts no new files).
UNWRITABLE = "/proc/sglafollow-no-such-dir"


@pytest.fixture(scope="module")
def paths(tmp_path_factory) -> dict[str, str]:
    """Placeholders of the table: real inputs and bad output locations."""
    d = tmp_path_factory.mktemp("bad_input")
    a_file = d / "a_file.txt"
    a_file.write_text("not a folder\n")
    a_dir = d / "a_dir"
    a_dir.mkdir()
    video = generate_demo_clip(d / "clip.avi", num_frames=3).video_path
    record = write_record(d / "record.jsonl", [make_frame(i, i / 30) for i in range(10)])
    lines = record.read_bytes().splitlines(keepends=True)
    not_utf8 = d / "not_utf8.jsonl"
    not_utf8.write_bytes(lines[0] + b'{"type": "frame", "t_s": 0.1, "x": "\xff\xfe"}\n')
    wrong_type = d / "wrong_type.jsonl"
    wrong_type.write_bytes(lines[0] + lines[1].replace(b'"t_s":0.0', b'"t_s":"soon"') + b"".join(lines[2:]))
    assert b'"soon"' in wrong_type.read_bytes()
    wrong_box = d / "wrong_box.jsonl"
    wrong_box.write_bytes(lines[0] + lines[1] + lines[2].replace(b'"box_xywh":[310', b'"box_xywh":["310"', 1)
                          + b"".join(lines[3:]))
    assert wrong_box.read_bytes() != record.read_bytes()
    return {"FILE": str(a_file), "DIR": str(a_dir), "UNDER_FILE": str(a_file / "sub" / "out"),
            "RO": UNWRITABLE, "VIDEO": str(video), "RECORD": str(record), "NOT_UTF8": str(not_utf8),
            "WRONG_TYPE": str(wrong_type), "WRONG_BOX": str(wrong_box), "OUT": str(d / "fresh_out")}


TRACK = ["track", "--input", "VIDEO", "--init-box", "10,10,20,20", "--tracker", "mil", "--quiet"]
RUN = ["run", "--connect", "udpin:127.0.0.1:1", "--source", "VIDEO", "--tracker", "mil"]
REPLAY = ["replay", "--tracker", "mil", "--no-video", "--quiet"]
BENCH = ["benchmark", "--dataset", "synthetic", "--tracker", "mil", "--max-frames", "3"]
MOCK = ["mock-autopilot", "--personality", "px4"]

ROWS = [
    # track: result file, video, frame rate
    (TRACK + ["--output", "DIR"], "--output", "is a folder"),
    (TRACK + ["--output", "UNDER_FILE/r.txt"], "--output", "is a file, not a folder"),
    (TRACK + ["--output", "RO/r.txt"], "--output", "does not accept new files"),
    (TRACK + ["--output", "OUT/r.txt", "--video", "DIR"], "--video", "is a folder"),
    (TRACK + ["--output", "OUT/r.txt", "--video", "OUT/v.txt"], "--video", "file name for the video"),
    (TRACK + ["--output", "OUT/r.txt", "--video", "RO/v.mp4"], "--video", "does not accept new files"),
    (TRACK + ["--fps", "nan"], "--fps", "nan"),
    (TRACK + ["--fps", "inf"], "--fps", "inf"),
    (TRACK + ["--fps", "0"], "--fps", "> 0"),
    (TRACK + ["--fps", "1e308"], "--fps", "at most"),
    (TRACK + ["--output", "OUT/r.txt", "--init-box", "5000,10,20,20"], "--init-box", "outside"),
    # run: outputs, frame rate, link settings
    (RUN + ["--fps", "nan"], "--fps", "nan"),
    (RUN + ["--fps", "-30"], "--fps", "> 0"),
    (RUN + ["--record", "DIR"], "--record", "is a folder"),
    (RUN + ["--record", "UNDER_FILE/f.jsonl"], "--record", "is a file, not a folder"),
    (RUN + ["--record", "RO/f.jsonl"], "--record", "does not accept new files"),
    (RUN + ["--video", "DIR"], "--video", "is a folder"),
    (RUN + ["--video", "RO/v.mp4"], "--video", "does not accept new files"),
    (RUN + ["--signing-key", "OUT/missing.key"], "signing.key_file", "file not found"),
    (RUN + ["--max-frames", "0"], "--max-frames", ">= 1"),
    (RUN + ["--gcs-sysid", "300"], "gcs_system_ids = 300", "1..255"),
    (["run", "--connect", "udpin:127.0.0.1:99999", "--source", "VIDEO", "--tracker", "mil"], "99999", "port"),
    # replay: flight length, outputs, faults, record re-run inputs
    (REPLAY + ["--duration", "inf"], "--duration", "inf"),
    (REPLAY + ["--duration", "1e308"], "--duration", "at most"),
    (REPLAY + ["--duration", "nan"], "--duration", "nan"),
    (REPLAY + ["--duration", "-2"], "--duration", "> 0"),
    (REPLAY + ["--speedup", "nan"], "--speedup", "nan"),
    (REPLAY + ["--out", "FILE"], "--out", "not a folder"),
    (REPLAY + ["--out", "UNDER_FILE"], "--out", "is a file, not a folder"),
    (REPLAY + ["--out", "RO"], "--out", "does not accept new files"),
    (REPLAY + ["--fault", "meteor@3"], "--fault", "unknown fault 'meteor'"),
    (REPLAY + ["--fault", "link-cut"], "--fault", "KIND@START[:END]"),
    (REPLAY + ["--fault", "link-cut@8:5"], "--fault", "must be after the start"),
    (REPLAY + ["--fault", "link-cut@inf"], "--fault", "finite"),
    (REPLAY + ["--fault", "camera-stall@-1:2"], "--fault", ">= 0"),
    (REPLAY + ["--fault", "mode-change@3:4"], "--fault", "takes no end time"),
    (REPLAY + ["--fault", "mode-change@9999"], "--fault", "after the end"),
    (REPLAY + ["--fault", "mode-change@3", "--fault", "mode-change@4"], "--fault", "given twice"),
    (REPLAY + ["--fault", "link-cut@3", "--connect", "udpin:127.0.0.1:1"], "--fault", "--connect"),
    (["replay", "--record", "RECORD", "--fault", "link-cut@1"], "--fault", "simulated flight only"),
    (REPLAY + ["--target-system", "0"], "--target-system 0", "1..255"),
    (RUN + ["--target-system", "256"], "--target-system 256", "1..255"),
    (["calibrate-mock", "--connect", "tcp:127.0.0.1:1", "--target-system", "-1"], "--target-system -1", "1..255"),
    (["calibrate-mock", "--connect", "tcp:127.0.0.1:1", "--out", "FILE"], "--out", "not a folder"),
    (["replay", "--record", "NOT_UTF8", "--out", "OUT"], "NOT_UTF8, line 2", "not UTF-8"),
    (["replay", "--record", "WRONG_TYPE", "--out", "OUT"], "WRONG_TYPE, line 2", "t_s must be a number"),
    (["replay", "--record", "WRONG_BOX", "--out", "OUT"], "WRONG_BOX, line 3", "tracker.box_xywh"),
    (["replay", "--record", "RECORD", "--out", "FILE"], "--out", "not a folder"),
    # report
    (["report", "--record", "NOT_UTF8", "--out", "OUT"], "NOT_UTF8, line 2", "not UTF-8"),
    (["report", "--record", "WRONG_TYPE", "--out", "OUT"], "WRONG_TYPE, line 2", "t_s"),
    (["report", "--record", "WRONG_BOX", "--out", "OUT"], "WRONG_BOX, line 3", "tracker.box_xywh"),
    (["report", "--record", "RECORD", "--out", "FILE"], "--out", "not a folder"),
    (["report", "--record", "RECORD", "--out", "UNDER_FILE"], "--out", "is a file, not a folder"),
    # tune
    (["tune", "--records", "NOT_UTF8", "--out", "OUT"], "NOT_UTF8, line 2", "not UTF-8"),
    (["tune", "--records", "WRONG_TYPE", "--out", "OUT"], "WRONG_TYPE, line 2", "t_s"),
    (["tune", "--records", "RECORD", "--out", "FILE"], "--out", "not a folder"),
    (["tune", "--records", "RECORD", "--out", "OUT", "--trials", "0"], "--trials", "at least 1"),
    (["tune", "--scenarios", "default", "--out", "OUT", "--duration", "inf"], "--duration", "inf"),
    (["tune", "--scenarios", "default", "--out", "OUT", "--speedup", "nan"], "--speedup", "nan"),
    # mock-autopilot
    (MOCK + ["--listen", "udpin:127.0.0.1:99999"], "--listen", "port '99999'"),
    (MOCK + ["--listen", "tcpin:127.0.0.1:http"], "--listen", "port 'http'"),
    (MOCK + ["--listen", "udpin:127.0.0.1:14599", "--duration", "nan"], "--duration", "nan"),
    (MOCK + ["--listen", "udpin:127.0.0.1:14599", "--duration", "inf"], "--duration", "inf"),
    (MOCK + ["--listen", "udpin:127.0.0.1:14599", "--sysid", "0"], "--sysid", "1..255"),
    # benchmark / evaluate: result and plot folders
    (BENCH + ["--out", "FILE"], "--out", "not a folder"),
    (BENCH + ["--out", "UNDER_FILE"], "--out", "is a file, not a folder"),
    (BENCH + ["--out", "RO"], "--out", "does not accept new files"),
    (BENCH + ["--out", "OUT", "--plots", "FILE"], "--plots", "not a folder"),
    (BENCH + ["--out", "OUT", "--workers", "0"], "--workers", "at least 1"),
    (["benchmark", "--dataset", "synthetic", "--tracker", "mil", "--max-frames", "0", "--out", "OUT"], "max_frames",
     ">= 1"),
    (BENCH + ["--seed", "-5", "--out", "OUT"], "seed", ">= 0"),
    (["tune", "--scenarios", "default", "--out", "OUT", "--workers", "0"], "--workers", "at least 1"),
    (["tune", "--records", "RECORD", "--out", "OUT", "--sampler-seed", "-1"], "--sampler-seed", "0..4294967295"),
    (["evaluate", "--dataset", "otb", "--root", "DIR", "--results", "DIR", "--plots", "FILE"], "--plots",
     "not a folder"),
    (["evaluate", "--dataset", "otb", "--root", "DIR", "--results", "DIR", "--plots", "RO"], "--plots",
     "does not accept new files"),
    # train
    (["train", "--out", "FILE"], "--out", "not a folder"),
    (["train", "--out", "OUT", "--export", "DIR"], "--export", "is a folder"),
]


def _fill(argv: list[str], paths: dict[str, str]) -> list[str]:
    out = []
    for a in argv:
        head, _, tail = a.partition("/")
        out.append(paths[head] + ("/" + tail if tail else "") if head in paths else a)
    return out


@pytest.mark.parametrize("argv, names, says", ROWS, ids=[" ".join(r[0][:1] + r[0][-2:]) for r in ROWS])
def test_user_mistake_is_one_error_line_and_exit_2(argv, names, says, paths, capsys):
    before = set(Path(paths["DIR"]).iterdir()), Path(paths["OUT"]).exists()
    assert main(_fill(argv, paths)) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("INFO ", "WARNING "))]
    assert len(lines) == 1 and lines[0].startswith("sglafollow: error: "), err
    assert "Traceback" not in err
    name, comma, rest = names.partition(",")  # "RECORD, line 2": the input file by its placeholder
    assert paths.get(name, name) + comma + rest in lines[0] and says in lines[0], lines[0]
    assert "use a .mp4 or .avi" not in lines[0] or "file name for the video" in says
    # Nothing was written: the existing folder is unchanged and the fresh output folder was not created.
    assert (set(Path(paths["DIR"]).iterdir()), Path(paths["OUT"]).exists()) == before


@pytest.mark.slow
@pytest.mark.parametrize("extra, times", [(["--connect", "udpin:127.0.0.1:99999"], 10), (["--signing-key", "MISSING"], 4)],
                         ids=["bad connect URL", "missing signing key"])
@pytest.mark.slow
def test_run_start_up_errors_exit_2_every_time(extra, times, paths, tmp_path):
    """The camera reader thread must be stopped before the error exits (it used to abort with exit 134 in 10 of
    14 runs). A bad URL fails after the camera opened; a bad key file is now refused before it opens."""
    argv = [sys.executable, "-m", "app.cli", "run", "--connect", "udpin:127.0.0.1:1", "--source", paths["VIDEO"],
            "--tracker", "mil", *[str(tmp_path / "missing.key") if a == "MISSING" else a for a in extra]]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    codes = []
    for _ in range(times):
        r = subprocess.run(argv, capture_output=True, text=True, timeout=120, env=env)
        codes.append(r.returncode)
        assert "terminate called" not in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert codes == [2] * times
