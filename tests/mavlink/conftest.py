"""Fixtures of the MAVLink tests (the helpers live in :mod:`mavlink_helpers`)."""
from __future__ import annotations

from typing import Iterator

import pytest

from mavlink_helpers import Harness


@pytest.fixture
def harness() -> Iterator[Harness]:
    h = Harness()
    try:
        yield h
    finally:
        h.close()
