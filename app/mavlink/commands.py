"""COMMAND_LONG with COMMAND_ACK handling: retries (confirmation counter), timeouts, clear rejections."""
from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from app.mavlink.dialect import mav
from app.mavlink.errors import CommandRejected, CommandTimeout

log = logging.getLogger(__name__)


def command_name(command: int) -> str:
    """``MAV_CMD_*`` name of a command id (or ``MAV_CMD(<id>)``)."""
    entry = mav.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD({command})"


def result_name(result: int) -> str:
    """``MAV_RESULT_*`` name of a result code."""
    entry = mav.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT({result})"


@dataclass(frozen=True)
class CommandAck:
    """The final COMMAND_ACK of a command and how many transmissions it took."""

    command: int
    result: int
    attempts: int
    progress: int = 0


class _Pending:
    def __init__(self) -> None:
        self.event = threading.Event()
        self.ack: Any = None


class CommandSender:
    """Sends COMMAND_LONG and waits for the matching COMMAND_ACK from the target.

    ``send`` is a callable that transmits a pymavlink message. :meth:`on_ack` must be fed every
    COMMAND_ACK addressed to us (the link's receive thread does this).
    """

    def __init__(self, send: Callable[[Any], None], encoder: Any, timeout_s: float, retries: int) -> None:
        self._send = send
        self._encoder = encoder
        self.timeout_s = timeout_s
        self.retries = retries
        self._pending: dict[tuple[int, int, int], _Pending] = {}
        self._lock = threading.Lock()
        self._serial: dict[tuple[int, int, int], threading.Lock] = {}
        self.unmatched_acks = 0

    def on_ack(self, msg: Any) -> None:
        """Deliver a COMMAND_ACK (from the receive thread)."""
        key = (msg.get_srcSystem(), msg.get_srcComponent(), msg.command)
        with self._lock:
            pending = self._pending.get(key)
        if pending is None:
            self.unmatched_acks += 1
            return
        pending.ack = msg
        pending.event.set()

    def send_no_wait(self, target_system: int, target_component: int, command: int,
                     params: Sequence[float] = ()) -> None:
        """Send a COMMAND_LONG once without waiting for its ACK (for streamed commands)."""
        p = list(params) + [0.0] * (7 - len(params))
        self._send(self._encoder.command_long_encode(target_system, target_component, command, 0, *p[:7]))

    def command(self, target_system: int, target_component: int, command: int, params: Sequence[float] = (),
                timeout_s: float | None = None, retries: int | None = None) -> CommandAck:
        """Send a command and wait for ACCEPTED.

        Retries ``retries`` times (incrementing ``confirmation``) when no ACK arrives within ``timeout_s``;
        an IN_PROGRESS ACK restarts the wait. Raises :class:`CommandRejected` for any other result and
        :class:`CommandTimeout` when every attempt went unanswered.
        """
        if len(params) > 7:
            raise ValueError(f"{command_name(command)}: at most 7 parameters, got {len(params)}")
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        timeout = self.timeout_s if timeout_s is None else timeout_s
        tries = 1 + (self.retries if retries is None else retries)
        key = (target_system, target_component, command)
        with self._lock:
            serial = self._serial.setdefault(key, threading.Lock())
        name = command_name(command)
        with serial:
            pending = _Pending()
            with self._lock:
                self._pending[key] = pending
            try:
                for attempt in range(tries):
                    pending.event.clear()
                    self._send(self._encoder.command_long_encode(target_system, target_component, command,
                                                                 min(attempt, 255), *p))
                    deadline = time.monotonic() + timeout
                    while True:
                        if not pending.event.wait(max(0.0, deadline - time.monotonic())):
                            break
                        ack = pending.ack
                        if ack.result == mav.MAV_RESULT_IN_PROGRESS:
                            pending.event.clear()
                            deadline = time.monotonic() + timeout
                            continue
                        if ack.result == mav.MAV_RESULT_ACCEPTED:
                            return CommandAck(command, ack.result, attempt + 1, ack.progress)
                        raise CommandRejected(name, ack.result, result_name(ack.result))
                    log.debug("%s: no COMMAND_ACK within %.2f s (attempt %d/%d)", name, timeout, attempt + 1, tries)
            finally:
                with self._lock:
                    self._pending.pop(key, None)
        raise CommandTimeout(f"{name}: no COMMAND_ACK from system {target_system} component {target_component} "
                             f"after {tries} attempt(s) of {timeout:.2f} s")
