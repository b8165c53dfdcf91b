"""Tracking-benchmark dataset readers behind one :class:`Sequence` interface.

``load_dataset(format, root)`` reads any format of :data:`FORMATS`. Adding a format is one entry in
:data:`FORMATS`: a callable ``reader(root: Path | None) -> list[SequenceEntry]`` that lists the sequences, each
with a ``build()`` returning a :class:`Sequence` (``ImageFileSequence`` for image files, ``InMemorySequence``
for generated frames) and raising :class:`DatasetError` when that sequence is malformed. A format with options
(``synthetic``: ``seed``, ``max_frames``) lists them in :data:`FORMAT_OPTIONS`; they reach its reader as keyword
arguments.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Collection, Mapping, Optional

from sim_replay.datasets.errors import DatasetError
from sim_replay.datasets.folder_layouts import read_dtb70, read_got10k, read_lasot, read_otb
from sim_replay.datasets.paired_layouts import read_uavdt, read_uavtrack112, read_visdrone
from sim_replay.datasets.registry_types import DatasetReader, SequenceEntry
from sim_replay.datasets.sequence import Dataset, ImageFileSequence, InMemorySequence, Sequence, sanitize_boxes
from sim_replay.datasets.synthetic import read_synthetic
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
    "synthetic": read_synthetic,
}

#: Format name -> the options its reader takes (keyword arguments); formats not listed take none.
FORMAT_OPTIONS: dict[str, tuple[str, ...]] = {
    "synthetic": ("seed", "max_frames"),
}

__all__ = ["FORMATS", "FORMAT_OPTIONS", "Dataset", "DatasetError", "DatasetReader", "ImageFileSequence", "InMemorySequence",
           "Sequence", "SequenceEntry", "load_dataset", "sanitize_boxes"]


def load_dataset(format: str, root: Optional[str | Path], sequences: Optional[Collection[str]] = None,
                 skip_bad: bool = False, on_skip: Optional[Callable[[str, str], None]] = None,
                 options: Optional[Mapping[str, Any]] = None) -> Dataset:
    """Read dataset ``format`` from ``root``.

    Args:
        format: a key of :data:`FORMATS`.
        root: the dataset folder (see each reader for the layout).
        sequences: names to keep (in the dataset's order); an unknown name is an error listing a few known ones.
        skip_bad: leave out malformed sequences (recorded in ``Dataset.skipped`` and passed to ``on_skip``)
            instead of raising :class:`DatasetError`.
        on_skip: called with ``(sequence name, reason)`` for each skipped sequence.
        options: reader options (see :data:`FORMAT_OPTIONS`); one the format does not take is an error.
    """
    reader = FORMATS.get(format)
    if reader is None:
        raise DatasetError(f"unknown dataset format {format!r}; choose one of: {', '.join(FORMATS)}")
    options = dict(options or {})
    unknown_options = [k for k in options if k not in FORMAT_OPTIONS.get(format, ())]
    if unknown_options:
        takes = ", ".join(FORMAT_OPTIONS.get(format, ())) or "none"
        raise DatasetError(f"dataset format {format}: unknown option(s) {', '.join(unknown_options)} "
                           f"(options of {format}: {takes})")
    root_path = Path(root).expanduser() if root is not None else None
    entries = reader(root_path, **options)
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
