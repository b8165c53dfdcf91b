"""User-facing errors.

A :class:`UserError` is a mistake the user can fix (bad path, bad value, missing file). The command
line prints its message on one line and exits with status 2, without a traceback.
"""
from __future__ import annotations


class UserError(Exception):
    """A problem caused by user input (file, argument, configuration) with a message naming it."""
