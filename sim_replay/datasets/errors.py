"""Errors of the dataset readers.

:class:`DatasetError` is a :class:`common.errors.UserError`: a malformed dataset on disk is the user's to fix, so the
command line prints the message (which names the sequence and the file) and exits with status 2, no traceback.
"""
from __future__ import annotations

from common.errors import UserError


class DatasetError(UserError):
    """A dataset (or one of its sequences) is missing, malformed or unreadable.

    Attributes:
        sequence: name of the offending sequence, or ``None`` when the problem concerns the whole dataset.
    """

    def __init__(self, message: str, sequence: str | None = None) -> None:
        super().__init__(message)
        self.sequence = sequence

    def __reduce__(self):  # keep ``sequence`` when the error crosses a process boundary (benchmark workers)
        return (type(self), (str(self), self.sequence))
