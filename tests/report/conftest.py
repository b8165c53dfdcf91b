"""Fixtures of the report tests (the record builders live in ``report_records.py`` beside this file)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

import pytest

from report_records import write_record


@pytest.fixture
def record_path(tmp_path: Path) -> Callable[..., Path]:
    """``record_path(frames, **kw)`` writes a record under ``tmp_path`` and returns its path."""
    counter = iter(range(1000))

    def build(frames: Sequence[dict], **kw: Any) -> Path:
        return write_record(tmp_path / f"flight{next(counter)}.jsonl", frames, **kw)

    return build
