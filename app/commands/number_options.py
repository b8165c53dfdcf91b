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


#: Largest fixed ``--mock-latency`` accepted, milliseconds (the flight loop caps a measured one at 500 ms too).
MAX_MOCK_LATENCY_MS = 500.0


def add_mock_latency_option(parser: argparse.ArgumentParser) -> None:
    """``--mock-latency real|MS``: when the paced mock applies a frame's setpoint (see :func:`mock_latency_s`)."""
    parser.add_argument("--mock-latency", default="0", metavar="real|MS",
                        help="mocked autopilot only: the frame-to-setpoint latency the mock flies with. 0 (default): "
                             "none, the mock's clock waits for the loop; 'real': the loop's own measured rendering and "
                             "processing time, dropping the frames that come while it is busy, as a real-time SITL "
                             "flight does; or a fixed latency in milliseconds")


def mock_latency_s(text: str) -> Optional[float]:
    """``--mock-latency``'s value as :class:`sim_replay.flights.closed_loop.FlightOptions` ``mock_latency_s``: ``real``
    -> None (measured), else milliseconds (0..:data:`MAX_MOCK_LATENCY_MS`) -> seconds. Raises :class:`UserError`."""
    if text.strip().lower() == "real":
        return None
    try:
        ms = float(text)
    except ValueError:
        raise UserError(f"--mock-latency {text!r}: give 'real' or a latency in milliseconds") from None
    if not math.isfinite(ms) or not 0.0 <= ms <= MAX_MOCK_LATENCY_MS:
        raise UserError(f"--mock-latency {text!r}: milliseconds must be 0..{MAX_MOCK_LATENCY_MS:g}")
    return ms / 1e3
