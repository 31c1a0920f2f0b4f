"""Safety layer of the hardware runner: pure checks, the damping command and a fault latch.

Every check is a small pure function of measured values and a limit from `SafetyConfig`,
so that each can be tested without a robot. The runner calls them on every received
LowState (power, orientation, e-stop, finiteness), on every sender tick (staleness of the
LowState and of the policy target) and on every policy tick (finiteness of observation and
action). Any fault trips the `SafetyLatch`; while it is latched the sender transmits the
damping command (mode 0x0A, q = PosStopF, dq = 0, Kp = 0, Kd = 3, tau = 0) at the full
rate, until the operator resets it.

Imports numpy, the standard library and egait.hw.protocol only.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import threading
import time
from typing import Sequence

import numpy as np

from egait.hw.protocol import (
    NUM_LEG_MOTORS,
    POS_STOP_F,
    REMOTE_BUTTONS,
    LowCmd,
    LowState,
    ProtocolError,
    decode_remote,
)


class Fault(enum.IntFlag):
    """Fault bits; several may be set at once."""

    NONE = 0
    POWER = 1  # Σ|τ·q̇| over the limit for `power_ticks` consecutive LowStates
    ORIENTATION = 2  # |roll| or |pitch| over the limit
    STATE_STALE = 4  # no valid LowState for longer than state_timeout_s
    TARGET_STALE = 8  # no policy target for longer than target_timeout_s
    NON_FINITE = 16  # NaN or Inf in the state, the observation or the action
    ESTOP = 32  # software e-stop: the remote's e-stop buttons, or the operator

    def names(self) -> list[str]:
        """Names of the set bits, e.g. ["POWER", "ESTOP"]."""
        return [f.name for f in Fault if f and f in self]


@dataclasses.dataclass(frozen=True)
class SafetyConfig:
    """Limits of the safety checks.

    Attributes:
      power_limit_w: mechanical power limit Σ|τ·q̇| over the 12 motors (W). The vendor's
        PowerProtect allows factor/10 × 1000 W; walk-these-ways uses 900 W.
      power_ticks: consecutive over-limit LowStates that trip POWER (6, as PowerProtect).
      max_roll, max_pitch: orientation limits (rad).
      state_timeout_s: oldest acceptable LowState (s).
      target_timeout_s: oldest acceptable policy target (s); 3 policy periods.
      damping_kd: Kd of the damping command (N·m·s/rad); 3 as unitree_guide's Passive state.
      estop_buttons: remote buttons that, held together, trip ESTOP.
      exit_damping_s: how long damping is sent on exit before the socket closes (s).
    """

    power_limit_w: float = 900.0
    power_ticks: int = 6
    max_roll: float = 1.0
    max_pitch: float = 1.0
    state_timeout_s: float = 0.05
    target_timeout_s: float = 0.06
    damping_kd: float = 3.0
    estop_buttons: tuple[str, ...] = ("L2", "B")
    exit_damping_s: float = 1.0

    def __post_init__(self):
        _in_range("power_limit_w", self.power_limit_w, 0.0, 1e5, low_open=True)
        if not isinstance(self.power_ticks, int) or not 1 <= self.power_ticks <= 1000:
            raise ValueError(f"SafetyConfig.power_ticks must be an int in [1, 1000], got {self.power_ticks!r}")
        _in_range("max_roll", self.max_roll, 0.0, math.pi, low_open=True)
        _in_range("max_pitch", self.max_pitch, 0.0, math.pi, low_open=True)
        _in_range("state_timeout_s", self.state_timeout_s, 0.0, 10.0, low_open=True)
        _in_range("target_timeout_s", self.target_timeout_s, 0.0, 10.0, low_open=True)
        # Kd travels as int16 trunc(Kd·16): > 0 and below 2047 keeps it representable
        _in_range("damping_kd", self.damping_kd, 0.0, 2047.0, low_open=True)
        _in_range("exit_damping_s", self.exit_damping_s, 0.0, 60.0)
        if not self.estop_buttons or any(b not in REMOTE_BUTTONS for b in self.estop_buttons):
            raise ValueError(
                f"SafetyConfig.estop_buttons must be a non-empty subset of {REMOTE_BUTTONS}, got {self.estop_buttons!r}"
            )


def _in_range(name: str, value: float, low: float, high: float, low_open: bool = False) -> None:
    ok = (
        isinstance(value, (int, float))
        and math.isfinite(value)
        and (value > low if low_open else value >= low)
        and value <= high
    )
    if not ok:
        bracket = "(" if low_open else "["
        raise ValueError(f"SafetyConfig.{name} must be in {bracket}{low}, {high}], got {value!r}")


# Joint targets


def joint_limits(sdk_lower, sdk_upper, model_lower, model_upper) -> tuple[np.ndarray, np.ndarray]:
    """Intersection of the SDK's and the model's joint ranges (rad), element-wise.

    Args:
      sdk_lower, sdk_upper, model_lower, model_upper: [12] each, the same joint order.
    Returns:
      (lower, upper), [12] float32 each.
    Raises:
      ValueError: if some joint's ranges do not overlap.
    """
    lower = np.maximum(np.asarray(sdk_lower, np.float32), np.asarray(model_lower, np.float32))
    upper = np.minimum(np.asarray(sdk_upper, np.float32), np.asarray(model_upper, np.float32))
    if np.any(lower >= upper):
        bad = np.nonzero(lower >= upper)[0].tolist()
        raise ValueError(f"SDK and model joint ranges do not overlap for joints {bad}")
    return lower, upper


def clamp_targets(q_target, lower, upper) -> np.ndarray:
    """Clamps commanded joint positions (rad) into [lower, upper]; [12] → [12] float32.

    Only for position-mode targets: PosStopF must never pass through here (it would be
    clamped to a real angle, as the vendor's PositionLimit does).
    """
    return np.clip(np.asarray(q_target, np.float32), lower, upper)


def move_toward(current, goal, max_step: float) -> np.ndarray:
    """One ramp step: each joint moves toward `goal` by at most `max_step` rad. [12]."""
    current = np.asarray(current, np.float32)
    return current + np.clip(np.asarray(goal, np.float32) - current, -max_step, max_step)


def ramp(start, goal, max_step: float) -> np.ndarray:
    """Waypoints from `start` to `goal` (rad, [12] each) on a straight line in joint space,
    so that every joint arrives together and no joint moves more than `max_step` rad
    between two waypoints.

    Returns:
      [n, 12] float32, n ≥ 1; the last row is `goal`, the first is one step from `start`.
    """
    start = np.asarray(start, np.float32)
    goal = np.asarray(goal, np.float32)
    n = max(1, int(np.ceil(float(np.max(np.abs(goal - start))) / max_step - 1e-9)))
    k = np.arange(1, n + 1, dtype=np.float32)[:, None] / np.float32(n)
    out = start + (goal - start) * k
    out[-1] = goal
    return out


# Checks


def mechanical_power(tau, dq) -> float:
    """Σ|τ·q̇| over the leg motors (W), from estimated torques (N·m) and speeds (rad/s)."""
    tau = np.asarray(tau, np.float64)[:NUM_LEG_MOTORS]
    dq = np.asarray(dq, np.float64)[:NUM_LEG_MOTORS]
    return float(np.sum(np.abs(tau * dq)))


def power_count(count: int, power_w: float, limit_w: float) -> int:
    """Consecutive over-limit count after one more LowState; non-finite power counts as over."""
    return count + 1 if not (math.isfinite(power_w) and power_w <= limit_w) else 0


def orientation_fault(rpy, max_roll: float, max_pitch: float) -> bool:
    """True when |roll| > max_roll or |pitch| > max_pitch (rad), or either is not finite."""
    roll, pitch = float(rpy[0]), float(rpy[1])
    return not (abs(roll) <= max_roll and abs(pitch) <= max_pitch)


def is_stale(now: float, stamp: float | None, timeout_s: float) -> bool:
    """True when the value stamped at `stamp` (s, same clock as `now`) is older than
    `timeout_s`. A value never received (`stamp` None) counts as stale."""
    return stamp is None or now - stamp > timeout_s


def non_finite(*arrays) -> bool:
    """True when any array holds a NaN or an Inf."""
    return any(not np.all(np.isfinite(np.asarray(a, np.float64))) for a in arrays)


def estop_pressed(wireless_remote: bytes, buttons: Sequence[str]) -> bool:
    """True when all `buttons` are held on the remote (from LowState.wireless_remote)."""
    try:
        return decode_remote(wireless_remote).pressed(*buttons)
    except ProtocolError:
        return False


def check_state(state: LowState, count: int, config: SafetyConfig) -> tuple[Fault, int]:
    """The checks that run on each newly received LowState.

    Args:
      state: the LowState.
      count: consecutive over-power count before this state.
      config: limits.
    Returns:
      (faults found, updated over-power count).
    """
    faults = Fault.NONE
    legs = slice(0, NUM_LEG_MOTORS)
    if non_finite(state.q[legs], state.dq[legs], state.quaternion, state.rpy, state.gyroscope):
        faults |= Fault.NON_FINITE
    count = power_count(count, mechanical_power(state.tau_est, state.dq), config.power_limit_w)
    if count >= config.power_ticks:
        faults |= Fault.POWER
    if orientation_fault(state.rpy, config.max_roll, config.max_pitch):
        faults |= Fault.ORIENTATION
    if estop_pressed(state.wireless_remote, config.estop_buttons):
        faults |= Fault.ESTOP
    return faults, count


def check_staleness(now: float, state_stamp: float | None, target_stamp: float | None, config: SafetyConfig) -> Fault:
    """The watchdog checks of each sender tick (stamps and `now` in s, one monotonic clock).

    Args:
      state_stamp: arrival time of the newest valid LowState, None before the first.
      target_stamp: time the newest policy target was published, None while no target
        is expected (before the first LowState, on exit).
    """
    faults = Fault.NONE
    if state_stamp is not None and is_stale(now, state_stamp, config.state_timeout_s):
        faults |= Fault.STATE_STALE
    if target_stamp is not None and is_stale(now, target_stamp, config.target_timeout_s):
        faults |= Fault.TARGET_STALE
    return faults


# Commands


def damping_command(kd: float = 3.0) -> LowCmd:
    """The damping command for the 12 leg motors: mode 0x0A, q = PosStopF, dq = 0,
    Kp = 0, Kd = kd (N·m·s/rad), tau = 0; motors 12..19 as InitCmdData.

    dq = 0 (not VelStopF) keeps the velocity term on, so each joint sees τ = −Kd·q̇.
    """
    return LowCmd.legs(q=POS_STOP_F, dq=0.0, kp=0.0, kd=kd, tau=0.0)


def position_command(q_target, kp, kd) -> LowCmd:
    """A PD position command for the 12 leg motors (SDK order): mode 0x0A, dq = 0, tau = 0.

    Args:
      q_target: [12] joint targets (rad), already clamped.
      kp: scalar or [12] (N·m/rad). kd: scalar or [12] (N·m·s/rad).
    """
    return LowCmd.legs(q=q_target, dq=0.0, kp=kp, kd=kd, tau=0.0)


# Latch


@dataclasses.dataclass(frozen=True)
class FaultEvent:
    """One trip of the latch: when (monotonic s), which bits, and why."""

    time: float
    faults: Fault
    reason: str


class SafetyLatch:
    """Thread-safe latch of faults: tripped by any check, cleared only by `reset`."""

    def __init__(self):
        self._lock = threading.Lock()
        self._faults = Fault.NONE
        self._events: list[FaultEvent] = []

    def trip(self, faults: Fault, reason: str = "", now: float | None = None) -> bool:
        """Latches `faults` (no-op for Fault.NONE). Returns True if new bits were set."""
        if not faults:
            return False
        with self._lock:
            new = Fault(faults & ~self._faults)
            self._faults |= faults
            if new:
                t = time.monotonic() if now is None else now
                self._events.append(FaultEvent(t, new, reason or ", ".join(new.names())))
            return bool(new)

    @property
    def faults(self) -> Fault:
        return self._faults

    @property
    def tripped(self) -> bool:
        return bool(self._faults)

    @property
    def events(self) -> list[FaultEvent]:
        with self._lock:
            return list(self._events)

    def reset(self) -> Fault:
        """Clears the latch (operator reset). Returns the faults that were latched."""
        with self._lock:
            old, self._faults = self._faults, Fault.NONE
            return old
