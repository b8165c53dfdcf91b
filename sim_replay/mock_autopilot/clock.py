"""Simulated time of the mocked autopilot: real elapsed time times ``speedup``, optionally paced by a barrier.

Every rate, timeout and fault time of the mock is in these simulated seconds.
"""
from __future__ import annotations

import threading
import time


class SimClock:
    """Simulated time: real elapsed time multiplied by ``speedup``.

    A harness that must not fall behind the simulation (the closed-loop replay) can *pace* it: after
    :meth:`hold_at` the simulated time never passes the given instant; it waits there until the barrier is
    moved on, then continues from it (no jump). Unpaced, the clock free-runs as before.
    """

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self._base_real = time.monotonic()
        self._base_sim = 0.0
        self._barrier_s: float | None = None
        self._lock = threading.Lock()

    def now_s(self) -> float:
        """Simulated seconds since start."""
        with self._lock:
            return self._now_locked()

    def _now_locked(self) -> float:
        t = self._base_sim + (time.monotonic() - self._base_real) * self.speedup
        if self._barrier_s is not None and t >= self._barrier_s:
            # Re-base at the barrier so that time resumes from it when the barrier moves.
            self._base_sim, self._base_real = self._barrier_s, time.monotonic()
            return self._barrier_s
        return t

    def hold_at(self, sim_time_s: float | None) -> None:
        """Let simulated time run up to ``sim_time_s`` and wait there (``None``: free-running again)."""
        with self._lock:
            now = self._now_locked()
            self._base_sim, self._base_real = now, time.monotonic()
            self._barrier_s = None if sim_time_s is None else max(float(sim_time_s), now)
