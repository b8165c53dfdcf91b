"""Errors raised by the tracker package, each with a message naming the offending file/field/value."""
from __future__ import annotations

from common.errors import UserError


class TrackerError(UserError):
    """Base class for tracker errors that are the caller's or user's to fix (the command line's exit 2)."""


class TrackerInputError(TrackerError, ValueError):
    """A frame or box given to a tracker is invalid (dtype, shape, NaN, outside the image, ...)."""


class CheckpointError(TrackerError):
    """A checkpoint file is missing, unreadable or does not match the model (names keys and variant)."""
