"""The mock's sockets: one pymavlink connection per listen URL, with packet loss, latency and link cuts.

Faults apply in both directions. Latency is given in simulated seconds and converted to real time with
the clock's speedup. Messages that arrive on one link and are not meant only for the autopilot are
forwarded to the other links (as ArduPilot and PX4 route MAVLink between their ports).
"""
from __future__ import annotations

import heapq
import itertools
import logging
import random
import time
from typing import Any, Callable

from app.mavlink.dialect import mavutil
from app.mavlink.signing import install_verify_first_signing
from sim_replay.mock_autopilot.config import FaultConfig

log = logging.getLogger(__name__)


class FaultInjector:
    """Decides, per packet, whether it is lost or delayed, and whether the link is cut (simulated time)."""

    def __init__(self, cfg: FaultConfig, speedup: float) -> None:
        self.cfg = cfg
        self.speedup = speedup
        self._rng = random.Random(cfg.seed)
        self.manual_cut = False
        self.dropped = 0

    def link_up(self, sim_time_s: float) -> bool:
        """False while the link is cut (by schedule or by :meth:`cut`)."""
        if self.manual_cut:
            return False
        cut, restore = self.cfg.link_cut_at_s, self.cfg.link_restore_at_s
        if cut is not None and sim_time_s >= cut and (restore is None or sim_time_s < restore):
            return False
        return True

    def passes(self, sim_time_s: float) -> bool:
        """True when a packet gets through now (link up and not randomly lost)."""
        if not self.link_up(sim_time_s) or (self.cfg.packet_loss > 0 and self._rng.random() < self.cfg.packet_loss):
            self.dropped += 1
            return False
        return True

    @property
    def delay_real_s(self) -> float:
        """One-way latency in real seconds."""
        return self.cfg.latency_s / self.speedup


class MockLink:
    """One listening socket of the mock (pymavlink connection) with fault injection."""

    def __init__(self, url: str, system_id: int, component_id: int, faults: FaultInjector,
                 sim_time: Callable[[], float]) -> None:
        self.url = url
        self.conn: Any = mavutil.mavlink_connection(url, source_system=system_id, source_component=component_id,
                                                    autoreconnect=True)
        self.faults = faults
        self._sim_time = sim_time
        self._out: list[tuple[float, int, bytes]] = []
        self._in: list[tuple[float, int, Any]] = []
        self._seq = itertools.count()
        self.received = 0
        self.bad_data = 0

    def setup_signing(self, key: bytes, accept_unsigned: bool) -> None:
        """Sign everything sent; reject unsigned input unless ``accept_unsigned``."""
        self.conn.setup_signing(key, sign_outgoing=True,
                                allow_unsigned_callback=(lambda _m, _i: True) if accept_unsigned else None)
        install_verify_first_signing(self.conn.mav)  # verify first, then advance the stream timestamp

    def send(self, msg: Any) -> None:
        """Pack ``msg`` with this link's sequence number (and signature) and send it through the faults."""
        mav = self.conn.mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        self.send_raw(bytes(buf))

    def send_raw(self, buf: bytes) -> None:
        """Send already packed bytes (used for routing), subject to the faults."""
        if not self.faults.passes(self._sim_time()):
            return
        delay = self.faults.delay_real_s
        if delay <= 0:
            self._write(buf)
        else:
            heapq.heappush(self._out, (time.monotonic() + delay, next(self._seq), buf))

    def _write(self, buf: bytes) -> None:
        try:
            self.conn.write(buf)
        except OSError as exc:  # peer gone (e.g. ICMP port unreachable on UDP): keep running
            log.debug("mock link %s: write failed: %s", self.url, exc)

    def poll(self, max_messages: int = 200) -> list[Any]:
        """Messages received since the last call (after loss and latency)."""
        now = time.monotonic()
        for _ in range(max_messages):
            try:
                msg = self.conn.recv_msg()
            except (OSError, ValueError) as exc:
                log.debug("mock link %s: receive error %s", self.url, exc)
                break
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                self.bad_data += 1
                continue
            if not self.faults.passes(self._sim_time()):
                continue
            heapq.heappush(self._in, (now + self.faults.delay_real_s, next(self._seq), msg))
        out = []
        while self._in and self._in[0][0] <= now:
            out.append(heapq.heappop(self._in)[2])
        self.received += len(out)
        while self._out and self._out[0][0] <= now:
            self._write(heapq.heappop(self._out)[2])
        return out

    def close(self) -> None:
        """Close the socket."""
        try:
            self.conn.close()
        except OSError:
            pass
