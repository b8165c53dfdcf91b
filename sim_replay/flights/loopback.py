"""A mocked autopilot and the app's link to it over loopback UDP, and free loopback ports.

Every harness that flies the app against the mock (closed-loop flights, the benchmark replay through the link,
the speed benchmark) starts them the same way: the mock listens on a free ``udpin:127.0.0.1:PORT`` and the app's
:class:`app.mavlink.link.AutopilotLink` sends to it with ``udpout:127.0.0.1:PORT``. :func:`loopback_vehicle`
does that and closes both in the right order (the link first, so its last brake reaches the mock, then the
mock). Nothing here leaves 127.0.0.1.
"""
from __future__ import annotations

import dataclasses
import socket
from contextlib import contextmanager
from typing import Callable, Iterator, Literal

from app.mavlink.config import LinkConfig
from app.mavlink.link import AutopilotLink
from sim_replay.mock_autopilot import MockAutopilot, MockConfig


def free_port(kind: Literal["udp", "tcp"] = "udp") -> int:
    """A UDP (or TCP) port on 127.0.0.1 that is free right now (the system picks it)."""
    sock_type = socket.SOCK_DGRAM if kind == "udp" else socket.SOCK_STREAM
    with socket.socket(socket.AF_INET, sock_type) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def loopback_vehicle(mock_config: MockConfig,
                     link_config: Callable[[str], LinkConfig]) -> Iterator[tuple[MockAutopilot, AutopilotLink]]:
    """Start the mock of ``mock_config`` on a free loopback UDP port (its ``listen`` is replaced) and connect the
    app's link with ``link_config(url)``; yields ``(mock, link)``. On exit, even after an error, the link is
    closed, then the mock stopped. A link that cannot connect (:class:`app.mavlink.errors.LinkError`) stops the
    mock and propagates."""
    port = free_port("udp")
    mock = MockAutopilot(dataclasses.replace(mock_config, listen=(f"udpin:127.0.0.1:{port}",))).start()
    try:
        url = f"udpout:127.0.0.1:{port}"
        link = AutopilotLink.connect(url, link_config(url))
        try:
            yield mock, link
        finally:
            link.close()
    finally:
        mock.stop()
