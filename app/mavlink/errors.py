"""Errors raised by the autopilot link; every message names the command, value or setting involved."""
from __future__ import annotations

from common.errors import UserError


class LinkError(Exception):
    """A runtime problem on the MAVLink link (no vehicle, link lost, command failed)."""


class DiscoveryTimeout(LinkError):
    """No HEARTBEAT from the configured autopilot arrived within the discovery timeout."""


class CommandRejected(LinkError):
    """The autopilot answered a COMMAND_LONG with a result other than MAV_RESULT_ACCEPTED."""

    def __init__(self, command_name: str, result: int, result_name: str, detail: str = "") -> None:
        self.command_name = command_name
        self.result = result
        self.result_name = result_name
        text = f"{command_name} rejected by the autopilot: {result_name} ({result})"
        super().__init__(text + (f": {detail}" if detail else ""))


class CommandTimeout(LinkError):
    """No COMMAND_ACK arrived for a command after all retries."""


class LinkConfigError(UserError):
    """A link configuration value is invalid (names the key and the value)."""
