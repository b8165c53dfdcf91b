"""Errors raised by the control package, each with a message naming the file, key and value at fault."""
from __future__ import annotations

from common.errors import UserError


class ControlError(UserError):
    """Base class for control errors that are the caller's or user's to fix (the command line's exit 2)."""


class ConfigError(ControlError, ValueError):
    """A configuration file or value is invalid.

    The message names the file (when there is one), the dotted key and the offending value, e.g.
    ``follow.toml: follow.max_speed_m_s: -1 is out of range (must be > 0)``. Several problems found in
    one file are reported together, one per line.
    """
