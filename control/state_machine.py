"""Follow state machine: idle, acquiring, following, coasting, lost, aborted.

Every transition carries a reason string (for the ground station). Times are seconds (the caller's
timestamps), thresholds come from :class:`control.config.StateMachineConfig`:

- idle -> acquiring: :meth:`FollowStateMachine.start` (operator asked to follow; tracker started).
- acquiring -> following: ``acquire_frames`` consecutive frames seen with score >= ``acquire_min_score``.
- acquiring -> lost: no lock within ``acquire_timeout_s``.
- following -> coasting: a frame without an accepted box (none, score < ``track_min_score``, or gated; a weak box,
  scored from ``weak_min_score`` up to ``track_min_score``, is accepted only within the filter's weak gate and
  ``weak_max_s`` of the last box scored ``track_min_score`` or more: see :class:`control.follow.Follower`).
- coasting -> following: the target is seen again within ``coast_timeout_s``.
- coasting -> lost: not seen for ``coast_timeout_s``.
- lost -> acquiring: a frame seen with score >= ``acquire_min_score``.
- any active state -> aborted: :meth:`abort` (pilot took over, link or camera failure, limit breach);
  aborted is left only by an explicit :meth:`start`.
- any -> idle: :meth:`stop`.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from control.config import StateMachineConfig


class FollowState(str, enum.Enum):
    """States of the follow logic."""

    IDLE = "idle"
    ACQUIRING = "acquiring"
    FOLLOWING = "following"
    COASTING = "coasting"
    LOST = "lost"
    ABORTED = "aborted"


#: States in which the follow logic is engaged (a pilot-mode/link/camera failure aborts them).
ACTIVE_STATES = frozenset({FollowState.ACQUIRING, FollowState.FOLLOWING, FollowState.COASTING, FollowState.LOST})


@dataclass(frozen=True)
class Transition:
    """A state change at ``t_s`` (s) with the reason to report."""

    t_s: float
    from_state: FollowState
    to_state: FollowState
    reason: str

    def __str__(self) -> str:
        return f"{self.from_state.value} -> {self.to_state.value}: {self.reason}"


class FollowStateMachine:
    """Pure state logic; the :class:`control.follow.Follower` feeds it one observation per frame."""

    def __init__(self, config: StateMachineConfig | None = None) -> None:
        self.config = config or StateMachineConfig()
        self.state = FollowState.IDLE
        self.entered_s = 0.0
        self.confident_frames = 0
        self.last_seen_s: float | None = None

    def time_in_state_s(self, t_s: float) -> float:
        """Seconds spent in the current state at ``t_s``."""
        return max(0.0, t_s - self.entered_s)

    def _go(self, t_s: float, state: FollowState, reason: str) -> Transition:
        transition = Transition(t_s, self.state, state, reason)
        self.state = state
        self.entered_s = t_s
        return transition

    def start(self, t_s: float, reason: str = "follow requested: acquiring target") -> Transition:
        """Engage: go to acquiring from any state (counts restart)."""
        self.confident_frames = 0
        return self._go(t_s, FollowState.ACQUIRING, reason)

    def stop(self, t_s: float, reason: str = "follow stopped by operator") -> Transition | None:
        """Disengage to idle (``None`` when already idle)."""
        if self.state is FollowState.IDLE:
            return None
        return self._go(t_s, FollowState.IDLE, reason)

    def abort(self, t_s: float, reason: str) -> Transition | None:
        """Abort from an active state (``None`` when idle or already aborted)."""
        if self.state not in ACTIVE_STATES:
            return None
        return self._go(t_s, FollowState.ABORTED, reason)

    def update(self, t_s: float, seen: bool, score: float, miss_reason: str = "target not seen") -> Transition | None:
        """Advance with one frame at ``t_s``: ``seen`` = the filter accepted a box (scored ``track_min_score`` or
        more, or a weak box within the weak gate); ``miss_reason`` says why not when ``seen`` is false."""
        cfg = self.config
        if seen:
            self.last_seen_s = t_s
        confident = seen and score >= cfg.acquire_min_score
        state = self.state
        if state is FollowState.ACQUIRING:
            self.confident_frames = self.confident_frames + 1 if confident else 0
            if self.confident_frames >= cfg.acquire_frames:
                return self._go(t_s, FollowState.FOLLOWING,
                                f"target acquired: {self.confident_frames} frames with score >= {cfg.acquire_min_score:g}")
            if self.time_in_state_s(t_s) >= cfg.acquire_timeout_s:
                return self._go(t_s, FollowState.LOST, f"no confident lock within {cfg.acquire_timeout_s:g} s")
        elif state is FollowState.FOLLOWING:
            if not seen:
                return self._go(t_s, FollowState.COASTING, f"coasting: {miss_reason}")
        elif state is FollowState.COASTING:
            if seen:
                return self._go(t_s, FollowState.FOLLOWING,
                                f"target re-acquired after {self.time_in_state_s(t_s):.2f} s coasting")
            if self.time_in_state_s(t_s) >= cfg.coast_timeout_s:
                return self._go(t_s, FollowState.LOST,
                                f"target lost: not seen for {cfg.coast_timeout_s:g} s; holding position")
        elif state is FollowState.LOST:
            if confident:
                self.confident_frames = 1
                return self._go(t_s, FollowState.ACQUIRING, f"target seen again (score {score:.2f}): re-acquiring")
        return None
