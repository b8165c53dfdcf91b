"""Start-up cost of the command line: building the parser, ``--help``, ``config --defaults``, ``evaluate`` and
``report`` must not import the heavy inference stacks (torch, timm, OpenVINO, ONNX Runtime); commands import
what they need when they run. Checked through ``sys.modules`` in a fresh interpreter, not by timing."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "report"))
from report_records import make_frame, write_record  # noqa: E402  (the report tests' record builders)

REPO = Path(__file__).resolve().parents[2]
HEAVY = ("torch", "timm", "openvino", "onnxruntime", "optuna", "ray")

_PROBE = """
import contextlib, io, json, sys
from app.cli import main
argv = json.loads(sys.argv[1])
out = io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code
heavy = sorted(m for m in json.loads(sys.argv[2]) if m in sys.modules)
print(json.dumps({"rc": rc, "heavy": heavy, "output": out.getvalue()[-2000:]}))
"""


def _probe(argv: list[str]) -> dict:
    r = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(argv), json.dumps(HEAVY)], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("argv", [["--help"], ["replay", "--help"], ["run", "--help"], ["track", "--help"],
                                  ["benchmark", "--help"], ["tune", "--help"], ["config", "--defaults"]],
                         ids=lambda a: " ".join(a))
def test_help_and_config_do_not_import_the_inference_stack(argv):
    res = _probe(argv)
    assert res["rc"] == 0, res["output"]
    assert res["heavy"] == [], f"{' '.join(argv)} imported {res['heavy']}"


def test_evaluate_does_not_import_the_inference_stack(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    res = _probe(["evaluate", "--dataset", "otb", "--root", str(tmp_path / "no-such-dataset"),
                  "--results", str(results)])
    assert res["rc"] == 2, res["output"]  # the dataset folder is missing: a user error, after the imports
    assert res["heavy"] == [], f"evaluate imported {res['heavy']}"


def test_report_does_not_import_the_inference_stack(tmp_path):
    record = write_record(tmp_path / "record.jsonl", [make_frame(i, i / 30) for i in range(30)])
    res = _probe(["report", "--record", str(record), "--out", str(tmp_path / "report")])
    assert res["rc"] == 0, res["output"]
    assert (tmp_path / "report" / "index.html").is_file()
    assert res["heavy"] == [], f"report imported {res['heavy']}"


def test_tracker_names_match_the_implementations():
    """The parser's choices come from :mod:`tracker.names`; the implementations must offer exactly them."""
    from tracker.classical import CLASSICAL_TRACKERS
    from tracker.inference import BACKEND_NAMES
    from tracker.models import INFERENCE_MODES
    from tracker.names import TRACKER_NAMES
    import tracker.names as names

    assert CLASSICAL_TRACKERS is names.CLASSICAL_TRACKERS
    assert TRACKER_NAMES == ("sglatrack", "nano", *CLASSICAL_TRACKERS)
    assert BACKEND_NAMES is names.BACKEND_NAMES and INFERENCE_MODES is names.INFERENCE_MODES
