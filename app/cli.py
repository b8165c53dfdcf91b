"""The ``sglafollow`` command line.

Subcommands live in :mod:`app.commands` (one module each). An unknown subcommand or a bad argument
prints a usage message and exits with status 2 (argparse's convention). The user errors of every layer
share a base: :class:`app.errors.UserError` (app and sim_replay; ``LinkConfigError``, ``DatasetError``,
``ResultsError``, ``SpaceError``, ``ObjectiveError`` derive from it), :class:`tracker.errors.TrackerError`
(bad box, frame or checkpoint) and :class:`control.errors.ConfigError` (bad control configuration), since
``tracker`` and ``control`` import nothing from ``app``. A command that raises one of them prints it as one
line ``sglafollow: error: ...`` and exits with status 2, without a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from app.errors import UserError
from control.errors import ConfigError
from tracker.errors import TrackerError

#: The error bases of user mistakes (see the module doc).
USER_ERRORS: tuple[type[Exception], ...] = (UserError, TrackerError, ConfigError)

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
    except USER_ERRORS as exc:
        # One line per problem (a configuration file with several bad keys lists each on its own line).
        print(f"sglafollow: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sglafollow: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
