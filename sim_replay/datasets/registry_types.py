"""Types of the format registry: a reader lists a dataset's sequences as :class:`SequenceEntry` objects whose
``build()`` reads and checks one sequence (so one malformed sequence can be reported and skipped)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from sim_replay.datasets.sequence import Sequence


@dataclass(frozen=True)
class SequenceEntry:
    """A sequence found by a reader: its ``name`` and a callable that loads it (raising ``DatasetError``)."""

    name: str
    build: Callable[[], Sequence]


#: A dataset reader: ``reader(root) -> [SequenceEntry, ...]``. It raises ``DatasetError`` when the dataset as a
#: whole is unusable (root missing, wrong layout); per-sequence problems surface from ``SequenceEntry.build``.
DatasetReader = Callable[[Path], list[SequenceEntry]]
