"""One base for every user mistake: each error class of the project is a :class:`common.errors.UserError` unless
it is listed below as a runtime failure that is not the user's to fix; the command line catches that one base
(exit 2, one line, no traceback) whichever package raised it. (That ``common`` imports nothing of the project and
``tracker`` and ``control`` only ``common`` is checked over the whole import graph in test_import_graph.py.)"""
from __future__ import annotations

import importlib
import inspect
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from common.errors import UserError

PACKAGES = ("common", "tracker", "control", "app", "sim_replay")

#: Error classes that are not user mistakes, with the reason; every other error class must be a UserError.
RUNTIME_ERRORS = {
    "app.mavlink.errors.LinkError": "the link failed at run time (no vehicle, link lost)",
    "app.mavlink.errors.DiscoveryTimeout": "a LinkError",
    "app.mavlink.errors.CommandRejected": "a LinkError",
    "app.mavlink.errors.CommandTimeout": "a LinkError",
    "sim_replay.flights.sitl_process.SitlUnavailable": "no SITL build on this machine (the sitl tests skip on it)",
    "sim_replay.flights.sitl_process.SitlStartError": "a SITL process failed to start",
    "sim_replay.tuning.ray_backend.TrialFailure": "a trial's worker failed; the study records it and goes on",
}


def _project_error_classes() -> dict[str, type]:
    found: dict[str, type] = {}
    root = Path(__file__).resolve().parents[2]
    for pkg in PACKAGES:
        # every module file of the package in the checkout (not the import system's view of the package, which
        # could be a namespace package made of same-named test folders)
        names = sorted(".".join(f.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
                       for f in (root / pkg).rglob("*.py"))
        for module in (importlib.import_module(n) for n in names):
            for obj in vars(module).values():
                if (inspect.isclass(obj) and issubclass(obj, BaseException)
                        and obj.__module__.split(".")[0] in PACKAGES):
                    found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return found


def test_every_error_class_is_a_user_error_or_a_listed_runtime_failure():
    classes = _project_error_classes()
    assert len(classes) >= 15, sorted(classes)
    for name in RUNTIME_ERRORS:
        assert name in classes, f"{name} is listed but no longer exists"
        assert not issubclass(classes[name], UserError), f"{name} is listed as a runtime failure but is a UserError"
    for name, cls in classes.items():
        if name not in RUNTIME_ERRORS:
            assert issubclass(cls, UserError), f"{name} is neither a UserError nor a listed runtime failure"


def test_the_package_error_bases_derive_from_the_one_base():
    from app.mavlink.errors import LinkConfigError
    from control.errors import ConfigError, ControlError
    from sim_replay.datasets.errors import DatasetError
    from sim_replay.evaluation.results_io import ResultsError
    from sim_replay.synthetic.scenario import ScenarioError
    from sim_replay.tuning.objective import ObjectiveError
    from sim_replay.tuning.space import SpaceError
    from sim_replay.tuning.study import TuningError
    from tracker.errors import CheckpointError, TrackerError, TrackerInputError

    for cls in (TrackerError, TrackerInputError, CheckpointError, ControlError, ConfigError, LinkConfigError,
                DatasetError, ResultsError, ScenarioError, SpaceError, ObjectiveError, TuningError):
        assert issubclass(cls, UserError), cls
    # The ValueError bases callers already catch stay.
    assert issubclass(ConfigError, ValueError) and issubclass(ScenarioError, ValueError)


@pytest.mark.parametrize("argv, file_text, expected", [
    # control (ConfigError), once translated in the command
    (["config", "--check", "FILE"], "[follow]\nmax_sped_m_s = 2\n",
     "FILE: follow.max_sped_m_s: unknown key (did you mean 'follow.max_speed_m_s'?)"),
    # sim_replay (ScenarioError), once translated in the command
    (["replay", "--scenario", "FILE", "--no-video"], "duration_s = -1\n", "scenario FILE: "),
    # sim_replay (SpaceError), once translated in the command
    (["tune", "--scenarios", "default", "--space", "FILE", "--trials", "1", "--out", "OUT"], "[yaw.pid.kpp]\nlow = 0\nhigh = 1\n",
     "FILE: yaw.pid.kpp: unknown key (did you mean 'yaw.pid.kp'?)"),
    # tracker (CheckpointError), never translated
    (["track", "--input", "FRAMES", "--init-box", "1,1,4,4", "--checkpoint", "OUT/missing.pth.tar"], "",
     "checkpoint not found"),
], ids=["control", "scenario", "space", "tracker"])
def test_the_command_line_reports_every_package_s_user_error_as_one_line_and_exit_2(
        tmp_path, capsys, argv, file_text, expected):
    path = tmp_path / "input.toml"
    path.write_text(file_text)
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "0001.png"), np.full((32, 32, 3), 128, np.uint8))
    out = tmp_path / "out"
    argv = [a.replace("FILE", str(path)).replace("OUT", str(out)).replace("FRAMES", str(frames)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sglafollow: error: "), err
    assert expected.replace("FILE", str(path)) in lines[0], err
