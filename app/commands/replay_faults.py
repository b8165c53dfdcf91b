"""``sglafollow replay --fault KIND@START[:END]``: faults injected into a simulated flight (not a subcommand).

Kinds (times in scenario seconds from the start of the flight):

* ``link-cut@START[:END]``: the mocked autopilot's link goes silent at START (nothing in either direction)
  and comes back at END (no END: it stays cut to the end of the flight);
* ``mode-change@AT``: the "pilot" switches the mocked vehicle out of the follow mode at AT (LOITER on
  ArduPilot, POSCTL on PX4);
* ``camera-stall@START[:END]``: the camera delivers no frame from START to END (no END: to the end).

Each kind may be given once. ``link-cut`` and ``mode-change`` act on the mocked autopilot, so they do not
combine with ``--connect``. The options map onto :class:`sim_replay.flights.closed_loop.FlightOptions` fields.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Optional

from common.errors import UserError

#: Fault kind -> (takes an END time, FlightOptions field of START, field of END).
FAULT_KINDS: dict[str, tuple[bool, str, Optional[str]]] = {
    "link-cut": (True, "link_cut_at_s", "link_restore_at_s"),
    "mode-change": (False, "pilot_mode_change_at_s", None),
    "camera-stall": (True, "camera_stall_from_s", "camera_stall_to_s"),
}
#: Faults that act on the mocked autopilot (not available with ``--connect``).
MOCK_ONLY = ("link-cut", "mode-change")

_SYNTAX = re.compile(r"^\s*([a-z-]+)\s*@\s*([^:]+?)\s*(?::\s*(.+?)\s*)?$")


@dataclass(frozen=True)
class Fault:
    """One ``--fault``: ``kind`` (a key of :data:`FAULT_KINDS`), ``start_s`` and optional ``end_s`` (s)."""

    kind: str
    start_s: float
    end_s: Optional[float] = None


def _seconds(text: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"--fault {spec!r}: {text!r} is not a time in seconds") from None
    if not math.isfinite(value) or value < 0:
        raise UserError(f"--fault {spec!r}: times must be finite and >= 0 seconds, got {text!r}")
    return value


def parse_fault(spec: str) -> Fault:
    """``KIND@START[:END]`` -> :class:`Fault`; a :class:`UserError` naming the value when it is malformed."""
    m = _SYNTAX.match(spec)
    kinds = ", ".join(FAULT_KINDS)
    if m is None:
        raise UserError(f"--fault {spec!r}: expected KIND@START[:END] in seconds, e.g. link-cut@5:8 (kinds: {kinds})")
    kind, start, end = m.group(1), m.group(2), m.group(3)
    if kind not in FAULT_KINDS:
        raise UserError(f"--fault {spec!r}: unknown fault {kind!r}; choose one of: {kinds}")
    takes_end = FAULT_KINDS[kind][0]
    if end is not None and not takes_end:
        raise UserError(f"--fault {spec!r}: {kind} happens at one time (KIND@AT), it takes no end time")
    fault = Fault(kind, _seconds(start, spec), None if end is None else _seconds(end, spec))
    if fault.end_s is not None and fault.end_s <= fault.start_s:
        raise UserError(f"--fault {spec!r}: the end {fault.end_s:g} s must be after the start {fault.start_s:g} s")
    return fault


def fault_options(specs: Optional[list[str]], duration_s: float, connect: Optional[str]) -> dict[str, float]:
    """The :class:`FlightOptions` fields for the ``--fault`` values of a flight of ``duration_s`` seconds
    (``{}`` without faults). Rejects repeated kinds, faults after the end of the flight, and mock faults with
    ``--connect``."""
    fields: dict[str, float] = {}
    seen: set[str] = set()
    for spec in specs or []:
        fault = parse_fault(spec)
        if fault.kind in seen:
            raise UserError(f"--fault {spec!r}: {fault.kind} is given twice (each kind at most once per flight)")
        seen.add(fault.kind)
        if connect is not None and fault.kind in MOCK_ONLY:
            raise UserError(f"--fault {spec!r}: {fault.kind} acts on the mocked autopilot; it does not combine "
                            f"with --connect (only camera-stall does)")
        if fault.start_s >= duration_s:
            raise UserError(f"--fault {spec!r}: starts at {fault.start_s:g} s, after the end of the "
                            f"{duration_s:g} s flight")
        _, start_field, end_field = FAULT_KINDS[fault.kind]
        fields[start_field] = fault.start_s
        if end_field is not None and fault.end_s is not None:
            fields[end_field] = fault.end_s
    return fields
