"""The ``sglafollow`` command line.

Subcommands live in :mod:`app.commands` (one module each). An unknown subcommand or a bad argument
prints a usage message and exits with status 2 (argparse's convention). The user errors of every package
derive from one base, :class:`common.errors.UserError` (``tracker.errors.TrackerError``,
``control.errors.ControlError``, ``LinkConfigError``, and the dataset, result, scenario, space, objective and
study errors of ``sim_replay``): a command that raises one prints it as ``sglafollow: error: ...`` (one line
per problem) and exits with status 2, without a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from common.errors import UserError

#: Subcommand modules, imported lazily so ``sglafollow --help`` stays fast.
COMMAND_MODULES: tuple[str, ...] = (
    "app.commands.mock_autopilot",
    "app.commands.replay",
    "app.commands.run",
    "app.commands.config",
    "app.commands.track",
    "app.commands.model_info",
    "app.commands.train",
    "app.commands.evaluate",
    "app.commands.benchmark",
    "app.commands.report",
    "app.commands.tune",
    "app.commands.fly_matrix",
    "app.commands.calibrate_mock",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sglafollow",
        description="Onboard visual follow-me for PX4/ArduPilot drones built on the SGLATrack tracker.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        # One line per problem (a configuration file with several bad keys lists each on its own line).
        print(f"sglafollow: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sglafollow: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
