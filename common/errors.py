"""The base of every error a user can fix.

A :class:`UserError` is a mistake in the user's input (a missing file, a bad value, an unknown key, a setting
that cannot work): its message names the file, option, key or value at fault. The command line
(:func:`app.cli.main`) catches this one base and prints the message as ``sglafollow: error: ...`` (one line per
problem) with exit status 2 and no traceback. Every package's user-facing error classes derive from it
(``tracker.errors.TrackerError``, ``control.errors.ControlError``, ``app.mavlink.errors.LinkConfigError``,
the dataset, result, scenario, search-space, objective and study errors of ``sim_replay``); runtime failures
that are not the user's to fix (a link that drops, a command the autopilot rejects) do not.
"""
from __future__ import annotations


class UserError(Exception):
    """A problem caused by user input (file, argument, configuration) with a message naming it."""
