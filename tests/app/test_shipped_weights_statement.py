"""Honest defaults: wherever a user meets the shipped weights, they are told what the weights were trained on
and how they score on real footage (one statement, tracker.weights.SHIPPED_WEIGHTS_SUMMARY)."""
from __future__ import annotations

import argparse

from app.cli import build_parser, main
from app.commands.tracker_options import add_tracker_options, tracker_spec
from tracker.weights import SHIPPED_WEIGHTS_SUMMARY, project_weights


def test_the_statement_names_the_training_data_and_real_footage_scores():
    s = SHIPPED_WEIGHTS_SUMMARY
    assert "synthetic" in s and "real" in s and "AUC" in s and "MIL" in s and "NanoTrack" in s


def test_model_info_run_help_and_the_default_note_carry_it(capsys):
    assert main(["model-info"]) == 0
    assert SHIPPED_WEIGHTS_SUMMARY in capsys.readouterr().out
    help_text = build_parser()._subparsers._group_actions[0].choices["run"].format_help()
    assert "real validation split" in " ".join(help_text.split())
    if project_weights() is not None:
        p = argparse.ArgumentParser()
        add_tracker_options(p)
        spec = tracker_spec(p.parse_args([]))
        assert spec.checkpoint == str(project_weights()) and SHIPPED_WEIGHTS_SUMMARY in spec.note
