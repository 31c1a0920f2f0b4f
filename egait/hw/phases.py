"""The runner's state machine: where a run is, and which joint target each phase holds.

    WAIT (no LowState yet: damping) → HOLD (hold the measured pose for `hold_s`) → RAMP (to
    the default pose on a straight line in joint space, at most `ramp_step` rad per joint
    and tick) → READY (hold the default pose until the operator confirms, or `auto_start`)
    → POLICY (the policy's targets).

A latched fault moves to FAULT (damping) from any phase; an operator reset restarts at WAIT,
so that the robot is picked up again from its measured pose. EXIT is the damping before
the socket closes. `StartupSequence` is pure: it takes the time and the measured pose and
returns targets; the runner owns the threads, the latch and the socket.

Imports numpy, the standard library and egait.hw.safety only.
"""

from __future__ import annotations

import enum
from typing import Callable

import numpy as np

from egait.hw.safety import clamp_targets, ramp


class Phase(enum.IntEnum):
    """Where the runner is in its sequence (logged per tick)."""

    WAIT = 0  # no LowState yet
    HOLD = 1  # holding the measured pose
    RAMP = 2  # moving to the default pose
    READY = 3  # holding the default pose, waiting for the operator
    POLICY = 4  # the policy drives the robot
    FAULT = 5  # damping, latched
    EXIT = 6  # damping before the socket closes


class StartupSequence:
    """WAIT → HOLD → RAMP → READY → POLICY, one policy tick at a time (model joint order).

    Args:
      default_pose: [12] rad, where the ramp ends and READY holds.
      lower, upper: [12] rad, the target clamp (the ramp starts from the clamped pose).
      hold_s: how long HOLD holds the measured pose (s).
      ramp_step: largest target change per joint and tick during RAMP (rad).
      auto_start: go from READY to POLICY without a start request.
      on_change: called with (old, new) Phase on every change.
    """

    def __init__(
        self,
        default_pose: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        hold_s: float,
        ramp_step: float,
        auto_start: bool,
        on_change: Callable[[Phase, Phase], None] | None = None,
    ):
        self.default_pose = np.asarray(default_pose, np.float32)
        self.lower, self.upper = lower, upper
        self.hold_s, self.ramp_step, self.auto_start = hold_s, ramp_step, auto_start
        self._on_change = on_change
        self.phase = Phase.WAIT
        self._hold_pose: np.ndarray | None = None
        self._ramp: np.ndarray | None = None  # [n, 12] waypoints to the default pose
        self._ramp_i = 0
        self._phase_t = 0.0

    def set(self, new: Phase) -> None:
        """Moves to `new` (FAULT, WAIT, EXIT come from outside: the latch, a reset, the exit)."""
        old, self.phase = self.phase, new
        if old != new and self._on_change is not None:
            self._on_change(old, new)

    def target(self, now: float, q_measured: np.ndarray, start_requested: bool) -> np.ndarray | None:
        """The joint target of this tick, advancing the sequence.

        Args:
          now: time (s, monotonic).
          q_measured: [12] measured joint positions (rad, model order).
          start_requested: the operator confirmed the start (READY → POLICY).
        Returns:
          [12] target (rad), or None once in POLICY: the policy's turn.
        """
        if self.phase in (Phase.WAIT, Phase.FAULT, Phase.EXIT):
            self._hold_pose = np.asarray(q_measured, np.float32).copy()
            self._phase_t = now
            self.set(Phase.HOLD)
        if self.phase == Phase.HOLD:
            if now - self._phase_t < self.hold_s:
                return self._hold_pose
            start = clamp_targets(self._hold_pose, self.lower, self.upper)
            self._ramp, self._ramp_i = ramp(start, self.default_pose, self.ramp_step), 0
            self.set(Phase.RAMP)
        if self.phase == Phase.RAMP:
            target = self._ramp[self._ramp_i]
            self._ramp_i += 1
            if self._ramp_i == len(self._ramp):
                self.set(Phase.READY)
            return target
        if self.phase == Phase.READY:
            if not (self.auto_start or start_requested):
                return self.default_pose
            self.set(Phase.POLICY)
        return None
