"""Tracking-benchmark dataset readers behind one :class:`Sequence` interface.

``load_dataset(format, root)`` reads any format of :data:`FORMATS`. Adding a format is one entry in
:data:`FORMATS`: a callable ``reader(root: Path | None) -> list[SequenceEntry]`` that lists the sequences, each
with a ``build()`` returning a :class:`Sequence` (``ImageFileSequence`` for image files, ``InMemorySequence``
for generated frames) and raising :class:`DatasetError` when that sequence is malformed.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Collection, Optional

from sim_replay.datasets.errors import DatasetError
from sim_replay.datasets.folder_layouts import read_dtb70, read_got10k, read_lasot, read_otb
from sim_replay.datasets.paired_layouts import read_uavdt, read_uavtrack112, read_visdrone
from sim_replay.datasets.registry_types import DatasetReader, SequenceEntry
from sim_replay.datasets.sequence import Dataset, ImageFileSequence, InMemorySequence, Sequence, sanitize_boxes
from sim_replay.datasets.uav123 import read_uav123, read_uav123_10fps

#: Format name -> reader. Every command's ``--dataset`` choices come from here.
FORMATS: dict[str, DatasetReader] = {
    "uav123": read_uav123,
    "uav123_10fps": read_uav123_10fps,
    "dtb70": read_dtb70,
    "uavdt": read_uavdt,
    "uavtrack112": read_uavtrack112,
    "uavtrack112_l": read_uavtrack112,
    "visdrone": read_visdrone,
    "got10k": read_got10k,
    "lasot": read_lasot,
    "otb": read_otb,
}

__all__ = ["FORMATS", "Dataset", "DatasetError", "DatasetReader", "ImageFileSequence", "InMemorySequence",
           "Sequence", "SequenceEntry", "load_dataset", "sanitize_boxes"]


def load_dataset(format: str, root: Optional[str | Path], sequences: Optional[Collection[str]] = None,
                 skip_bad: bool = False, on_skip: Optional[Callable[[str, str], None]] = None) -> Dataset:
    """Read dataset ``format`` from ``root``.

    Args:
        format: a key of :data:`FORMATS`.
        root: the dataset folder (see each reader for the layout).
        sequences: names to keep (in the dataset's order); an unknown name is an error listing a few known ones.
        skip_bad: leave out malformed sequences (recorded in ``Dataset.skipped`` and passed to ``on_skip``)
            instead of raising :class:`DatasetError`.
        on_skip: called with ``(sequence name, reason)`` for each skipped sequence.
    """
    reader = FORMATS.get(format)
    if reader is None:
        raise DatasetError(f"unknown dataset format {format!r}; choose one of: {', '.join(FORMATS)}")
    root_path = Path(root).expanduser() if root is not None else None
    entries = reader(root_path)
    if sequences is not None:
        wanted = list(dict.fromkeys(sequences))
        known = {e.name for e in entries}
        unknown = [n for n in wanted if n not in known]
        if unknown:
            sample = ", ".join(sorted(known)[:8]) + (" ..." if len(known) > 8 else "")
            raise DatasetError(f"{format} dataset in {root_path}: unknown sequence(s) {', '.join(unknown)} "
                               f"(known: {sample})")
        entries = [e for e in entries if e.name in set(wanted)]
    dataset = Dataset(format=format, root=root_path, sequences=[])
    for entry in entries:
        try:
            dataset.sequences.append(entry.build())
        except DatasetError as exc:
            if not skip_bad:
                raise
            dataset.skipped.append((entry.name, str(exc)))
            if on_skip is not None:
                on_skip(entry.name, str(exc))
    if not dataset.sequences:
        raise DatasetError(f"{format} dataset in {root_path}: no usable sequences"
                           + (f" ({len(dataset.skipped)} skipped as malformed)" if dataset.skipped else ""))
    return dataset
