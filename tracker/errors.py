"""Errors raised by the tracker package, each with a message naming the offending file/field/value."""
from __future__ import annotations


class TrackerError(Exception):
    """Base class for tracker errors that are the caller's or user's to fix."""


class TrackerInputError(TrackerError, ValueError):
    """A frame or box given to a tracker is invalid (dtype, shape, NaN, outside the image, ...)."""


class CheckpointError(TrackerError):
    """A checkpoint file is missing, unreadable or does not match the model (names keys and variant)."""
