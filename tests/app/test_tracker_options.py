"""One set of tracker options for every command that selects a tracker, one spec, one default-weights rule."""
from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys

import pytest

from app.cli import build_parser, main
from app.commands.tracker_options import add_tracker_options, tracker_spec
from tracker.errors import TrackerError
from tracker.names import TRACKER_NAMES, VARIANT_NAMES
from tracker.models.variants import VARIANTS
from tracker.sglatrack_config import SGLATrackConfig
from tracker.spec import TrackerSpec, choose_tracker

TRACKER_COMMANDS = ("track", "benchmark", "replay", "run", "tune")
TRACKER_DESTS = {"tracker", "checkpoint", "nano_models", "variant", "mode", "fixed_block", "saturation_threshold",
                 "device", "backend", "threads"}


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _tracker_actions(p: argparse.ArgumentParser) -> dict[str, tuple]:
    return {a.dest: (tuple(a.option_strings), a.default, tuple(a.choices or ()), a.type)
            for a in p._actions if a.dest in TRACKER_DESTS}


def test_every_command_that_selects_a_tracker_has_the_same_options():
    subs = _subparsers()
    reference = _tracker_actions(subs["track"])
    assert set(reference) == TRACKER_DESTS
    for name in TRACKER_COMMANDS:
        assert _tracker_actions(subs[name]) == reference, name
    assert reference["tracker"][2] == TRACKER_NAMES and "nano" in TRACKER_NAMES
    assert reference["variant"][2] == tuple(VARIANTS) == VARIANT_NAMES
    # the defaults are SGLATrackConfig's, not copies of them
    d = SGLATrackConfig()
    assert (reference["mode"][1], reference["saturation_threshold"][1], reference["fixed_block"][1],
            reference["backend"][1], reference["device"][1]) == (d.mode, d.saturation_threshold, d.fixed_block,
                                                                 d.backend, d.device)


def test_registering_the_options_loads_neither_torch_nor_opencv():
    code = ("import argparse, sys\n"
            "from app.commands.tracker_options import add_tracker_options\n"
            "add_tracker_options(argparse.ArgumentParser())\n"
            "print([m for m in ('torch', 'cv2') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _spec(*argv: str) -> TrackerSpec:
    p = argparse.ArgumentParser()
    add_tracker_options(p)
    return tracker_spec(p.parse_args(list(argv)))


def test_options_become_one_spec(tmp_path):
    s = _spec("--tracker", "sglatrack", "--checkpoint", "w.pth", "--mode", "fixed", "--fixed-block", "9",
              "--backend", "eager", "--threads", "2", "--variant", "vit")
    assert s == TrackerSpec("sglatrack", checkpoint="w.pth",
                            sglatrack=SGLATrackConfig(variant="vit", mode="fixed", fixed_block=9, backend="eager",
                                                      threads=2))
    assert s.note == ""
    assert _spec("--nano-models", str(tmp_path)) == TrackerSpec("nano", nano_models=str(tmp_path))
    assert _spec("--tracker", "mil").name == "mil"
    json.dumps(s.describe())  # stored with tuning studies


def test_inconsistent_options_are_errors():
    with pytest.raises(TrackerError, match="does not use one"):
        _spec("--tracker", "mil", "--checkpoint", "w.pth")
    with pytest.raises(TrackerError, match="is for the nano tracker"):
        _spec("--tracker", "sglatrack", "--nano-models", "d")
    with pytest.raises(TrackerError, match="both given"):
        _spec("--checkpoint", "w.pth", "--nano-models", "d")
    with pytest.raises(TrackerError, match="fixed_block"):
        _spec("--checkpoint", "w.pth", "--fixed-block", "3")
    with pytest.raises(TrackerError, match="threads"):
        _spec("--checkpoint", "w.pth", "--threads", "0")


def test_the_one_default_weights_rule(monkeypatch, tmp_path):
    import tracker.weights

    shipped = tmp_path / "shipped.pth.tar"
    monkeypatch.setattr(tracker.weights, "project_weights", lambda: shipped)
    for name in (None, "sglatrack"):
        s = choose_tracker(name)
        assert (s.name, s.checkpoint) == ("sglatrack", str(shipped)) and "project's weights" in s.note
    # the shipped weights are DeiT*: another variant needs its own checkpoint
    vit = choose_tracker(None, sglatrack=SGLATrackConfig(variant="vit"))
    assert vit.name != "sglatrack" or vit.checkpoint is None
    s = choose_tracker("sglatrack", sglatrack=SGLATrackConfig(variant="vit"))
    assert s.checkpoint is None
    assert choose_tracker(None, checkpoint="mine.pth").checkpoint == "mine.pth"
    assert choose_tracker("nano", nano_models="d").checkpoint is None
    monkeypatch.setattr(tracker.weights, "project_weights", lambda: None)
    s = choose_tracker(None)
    assert s.name in ("csrt", "kcf", "mil") and "classical" in s.note
    assert choose_tracker("sglatrack").checkpoint is None


def test_spec_is_frozen_and_compares_without_the_note():
    s = TrackerSpec("mil", note="a")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "kcf"  # type: ignore[misc]
    assert s == TrackerSpec("mil", note="b") and hash(s) == hash(TrackerSpec("mil"))


@pytest.mark.parametrize("command", [
    ["track", "--input", "x.mp4", "--init-box", "1,2,3,4"],
    ["benchmark", "--dataset", "otb", "--root", "r", "--out", "o"],
    ["replay", "--out", "o"],
    ["run", "--connect", "udpout:127.0.0.1:9", "--source", "x.mp4"],
    ["tune", "--scenarios", "turns", "--out", "o"],
])
def test_every_command_names_a_missing_nano_model_folder(command, tmp_path, capsys, monkeypatch):
    from app.demo_video import generate_demo_clip

    monkeypatch.chdir(tmp_path)
    generate_demo_clip(tmp_path / "x.mp4", num_frames=3)
    assert main(command + ["--tracker", "nano", "--nano-models", str(tmp_path / "no_models")]) == 2
    err = capsys.readouterr().err
    assert f"model folder {tmp_path / 'no_models'} does not exist" in err and "Traceback" not in err


def test_a_tuning_study_stores_the_whole_tracker_spec():
    """Two studies that fly SGLATrack with different inference options are different studies (resuming one
    with the other's options is refused by the stored-settings check)."""
    from sim_replay.tuning.flights import ClosedLoopSetup

    def describe(spec: TrackerSpec) -> dict:
        return ClosedLoopSetup((), ("ardupilot",), spec, None, _NoObjective()).describe()  # type: ignore[arg-type]

    a = describe(TrackerSpec("sglatrack", checkpoint="w.pth"))
    b = describe(TrackerSpec("sglatrack", checkpoint="w.pth", sglatrack=SGLATrackConfig(mode="full")))
    assert a["tracker"] == b["tracker"] == "sglatrack" and a["checkpoint"] == "w.pth"
    assert a != b and b["sglatrack"]["mode"] == "full"
    assert describe(TrackerSpec("nano", nano_models="d"))["nano_models"] == "d"


class _NoObjective:
    def to_dict(self) -> dict:
        return {}
