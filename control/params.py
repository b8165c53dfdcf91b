"""Declarative configuration parameters: a dataclass field plus its unit, allowed range and meaning.

Every configuration key is declared with :func:`param`, so the loader (:mod:`control.config_io`) and the
documentation table (:func:`control.config_io.markdown_key_table`) read the same metadata and cannot drift.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ParamSpec:
    """Metadata of one configuration key.

    Attributes:
        unit: physical unit as written in the docs (``"m/s"``, ``"deg"``, ``"px"``, ``"-"`` for none).
        doc: one-sentence meaning of the key.
        gt, ge, lt, le: exclusive/inclusive numeric bounds (``None`` = unbounded on that side).
        choices: the allowed values of a string key.
    """

    unit: str
    doc: str
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple[str, ...] | None = None

    def range_text(self) -> str:
        """The allowed range as text, e.g. ``"> 0"``, ``">= 0 and <= 1"``, ``"one of: hold, abort"``."""
        if self.choices is not None:
            return "one of: " + ", ".join(self.choices)
        parts = []
        if self.gt is not None:
            parts.append(f"> {_num(self.gt)}")
        if self.ge is not None:
            parts.append(f">= {_num(self.ge)}")
        if self.lt is not None:
            parts.append(f"< {_num(self.lt)}")
        if self.le is not None:
            parts.append(f"<= {_num(self.le)}")
        return " and ".join(parts) if parts else "any"

    def violates(self, value: float | str) -> bool:
        """True when ``value`` lies outside the allowed range or choices."""
        if self.choices is not None:
            return value not in self.choices
        assert isinstance(value, (int, float))
        if value != value or value in (float("inf"), float("-inf")):  # NaN / inf are never allowed
            return True
        return (
            (self.gt is not None and not value > self.gt)
            or (self.ge is not None and not value >= self.ge)
            or (self.lt is not None and not value < self.lt)
            or (self.le is not None and not value <= self.le)
        )


def _num(x: float) -> str:
    return f"{x:g}"


def param(
    default: Any,
    unit: str,
    doc: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[str, ...] | None = None,
) -> Any:
    """A dataclass field with a default and a :class:`ParamSpec` in its metadata under ``"param"``."""
    spec = ParamSpec(unit=unit, doc=doc, gt=gt, ge=ge, lt=lt, le=le, choices=choices)
    return dataclasses.field(default=default, metadata={"param": spec})


def section(factory: Any, doc: str, **units: str) -> Any:
    """A nested configuration table (a dataclass) with a docstring; ``units`` fill unit templates.

    A generic sub-table such as :class:`control.config.PidGains` writes its units as templates
    (``"{out}/{err}"``); the parent field says what ``out`` and ``err`` are for this use.
    """
    return dataclasses.field(default_factory=factory, metadata={"section": doc, "units": units})
