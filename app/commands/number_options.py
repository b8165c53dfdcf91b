"""Checks of the numeric command-line options shared by several commands (not a subcommand).

argparse's ``type=float`` accepts ``nan``, ``inf`` and ``1e308``; these checks turn such values into one
:class:`UserError` line naming the option and the value, before a command does any work.
"""
from __future__ import annotations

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
