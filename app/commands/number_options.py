"""Checks of the numeric command-line options shared by several commands (not a subcommand), and the shared
``--target-system`` option.

argparse's ``type=float`` accepts ``nan``, ``inf`` and ``1e308``; these checks turn such values into one
:class:`UserError` line naming the option and the value, before a command does any work.
"""
from __future__ import annotations

import argparse
import math
from typing import Optional

from common.errors import UserError

#: Largest frame rate accepted for image sequences and output videos (frames per second).
MAX_FPS = 1000.0


def check_positive(value: Optional[float], option: str, unit: str = "", maximum: float = math.inf) -> None:
    """``value`` (None: not given, accepted) must be a finite number > 0 and <= ``maximum``."""
    if value is None:
        return
    in_unit = f" ({unit})" if unit else ""
    if not math.isfinite(value) or value <= 0:
        raise UserError(f"{option} must be a finite number > 0{in_unit}, got {value!r}")
    if value > maximum:
        raise UserError(f"{option} must be at most {maximum:g}{in_unit}, got {value!r}")


def check_frame_rate(fps: Optional[float], option: str = "--fps") -> None:
    """A frame rate in frames per second: finite, > 0, at most :data:`MAX_FPS`."""
    check_positive(fps, option, "frames per second", MAX_FPS)


def add_target_system_option(parser: argparse.ArgumentParser) -> None:
    """``--target-system ID``: the vehicle's MAVLink system id (1..255; PX4 SITL instance N has N + 1)."""
    parser.add_argument("--target-system", type=int, default=1, metavar="ID",
                        help="MAVLink system id of the vehicle (default 1; PX4 SITL instance N has N + 1)")


def check_target_system(value: int) -> int:
    """``value`` if it is a MAVLink system id (1..255); else :class:`UserError` naming ``--target-system``."""
    if not 1 <= value <= 255:
        raise UserError(f"--target-system {value}: a MAVLink system id is 1..255")
    return value
