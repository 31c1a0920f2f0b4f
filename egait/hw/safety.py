"""Safety layer of the hardware runner: pure checks, the damping command and a fault latch.

Every check is a small pure function of measured values and a limit from `SafetyConfig`,
so that each can be tested without a robot. The runner calls them on every received
LowState (power, orientation, e-stop, finiteness, plausibility against the robot's own
ranges), on every sender tick (staleness of the LowState and of the policy target) and on
every policy tick (finiteness of observation and action, the target rate limit). Any fault
trips the `SafetyLatch`; while it is latched the sender transmits the
damping command (mode 0x0A, q = PosStopF, dq = 0, Kp = 0, Kd = 3, tau = 0) at the full
rate, until the operator resets it.

Imports numpy, the standard library, egait.actuator and egait.hw.protocol / report.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import threading
import time
from typing import Sequence

import numpy as np

from egait import actuator as act
from egait.hw.protocol import (
    MIN_KD,
    NUM_LEG_MOTORS,
    POS_STOP_F,
    REMOTE_BUTTONS,
    SDK_MOTOR_NAMES,
    LowCmd,
    LowState,
    ProtocolError,
    decode_remote,
)
from egait.hw.report import invalid_text

# The largest gains a Go1 is driven with. Kp 100 N·m/rad is the stiffest published Go1 setting
# (MuJoCo Menagerie's position actuators; walk-these-ways and egait train with 20): at 100 a
# 0.24 rad error already saturates a hip motor (23.7 N·m), so a stiffer gain only turns sensor
# noise and a wrong target into full torque. Kd 10 N·m·s/rad covers unitree_guide's damping
# (3 on the robot, 8 in Gazebo); above it the velocity noise of a joint becomes N·m of torque.
MAX_KP = 100.0
MAX_KD = 10.0


class Fault(enum.IntFlag):
    """Fault bits; several may be set at once."""

    NONE = 0
    POWER = 1  # Σ|τ·q̇| over the limit for `power_ticks` consecutive LowStates
    ORIENTATION = 2  # |roll| or |pitch| over the limit
    STATE_STALE = 4  # no new LowState (a newer tick, sensors that change) for state_timeout_s
    TARGET_STALE = 8  # no policy target for longer than target_timeout_s
    NON_FINITE = 16  # NaN or Inf in the state, the observation or the action
    ESTOP = 32  # software e-stop: the remote's e-stop buttons, or the operator
    THREAD = 64  # a runner thread raised, died or went silent
    POLICY = 128  # the policy raised or returned an action of the wrong shape
    IMPLAUSIBLE = 256  # a measured value no Go1 can produce (joint outside its range, speed, IMU)
    TRACKING = 512  # a joint far from its target for tracking_ticks policy ticks (limp, stuck)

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
      state_timeout_s: oldest acceptable LowState (s): STATE_STALE when no LowState with a
        newer tick arrives for this long, or its sensors stay bit-identical for this long;
        also how long the client waits before it takes a jumped tick as the new reference.
      target_timeout_s: oldest acceptable policy target (s); None (the default):
        `target_timeout_periods` policy periods, so that it follows the policy's control_dt.
      target_timeout_periods: the target watchdog in policy periods when target_timeout_s
        is None (3: 60 ms at 50 Hz).
      sender_timeout_s: longest the sender thread may stay silent before the policy loop
        trips THREAD (s). 0.1: 50 sends at 500 Hz; a loaded host's scheduling stalls reach
        50 ms without anything being wrong, and a truly dead sender is caught at once by its
        thread's exit.
      damping_kd: Kd of the damping command (N·m·s/rad, in [1/16, MAX_KD]); 3 as
        unitree_guide's Passive state.
      estop_buttons: remote buttons that, held together, trip ESTOP.
      exit_damping_s: how long damping is sent on exit before the socket closes (s).
      joint_range_margin: a measured joint angle further than this outside the robot's
        hard joint range (the union of the SDK's and the model's) trips IMPLAUSIBLE (rad).
      joint_speed_factor: a measured joint speed above this many times the robot's
        velocity limit trips IMPLAUSIBLE.
      quaternion_norm_tol: an IMU quaternion whose norm differs from 1 by more than this
        trips IMPLAUSIBLE.
      tracking_error_rad, tracking_ticks, tracking_share: a joint further than
        tracking_error_rad (rad) from the target of the tick before on at least
        tracking_share of the last tracking_ticks policy ticks while the policy drives trips
        TRACKING: a limp, stuck or miswired leg, also one that follows now and then (a
        window, not a run of consecutive ticks, which one near tick in eight resets). 0.8
        rad on 12 of 15 ticks (0.3 s at 50 Hz): on the stand-in the shipped policy walking
        at 1–2 m/s stays beyond 0.75 rad for at most 5 ticks (its swing legs lag their
        targets).
      frozen_motor_s: a leg motor whose record (q, dq, tauEst) stays bit-identical for this
        long (s) while position targets go out and the rest of the stream is live (the
        tick advances, the IMU changes) trips STATE_STALE: a frozen encoder, from which the
        policy would compute targets. 0.1 s: 50 LowStates at 500 Hz; a motor holding a
        target reads a current (tauEst, 1/256 N·m) and a speed that never stay equal that
        long. Only while targets go out: a leg at rest under damping may read still.
    """

    power_limit_w: float = 900.0
    power_ticks: int = 6
    max_roll: float = 1.0
    max_pitch: float = 1.0
    state_timeout_s: float = 0.05
    target_timeout_s: float | None = None
    target_timeout_periods: float = 3.0
    sender_timeout_s: float = 0.1
    damping_kd: float = 3.0
    estop_buttons: tuple[str, ...] = ("L2", "B")
    exit_damping_s: float = 1.0
    joint_range_margin: float = 0.2
    joint_speed_factor: float = 2.0
    quaternion_norm_tol: float = 0.1
    tracking_error_rad: float = 0.8
    tracking_ticks: int = 15
    tracking_share: float = 0.75
    frozen_motor_s: float = 0.1

    def __post_init__(self):
        _in_range("power_limit_w", self.power_limit_w, 0.0, 1e5, low_open=True)
        if not isinstance(self.power_ticks, int) or not 1 <= self.power_ticks <= 1000:
            raise ValueError(f"SafetyConfig.power_ticks must be an int in [1, 1000], got {self.power_ticks!r}")
        _in_range("max_roll", self.max_roll, 0.0, math.pi, low_open=True)
        _in_range("max_pitch", self.max_pitch, 0.0, math.pi, low_open=True)
        _in_range("state_timeout_s", self.state_timeout_s, 0.0, 10.0, low_open=True)
        if self.target_timeout_s is not None:
            _in_range("target_timeout_s", self.target_timeout_s, 0.0, 10.0, low_open=True)
        _in_range("target_timeout_periods", self.target_timeout_periods, 1.5, 100.0)
        _in_range("sender_timeout_s", self.sender_timeout_s, 0.0, 10.0, low_open=True)
        # Kd travels as trunc(Kd·16): below 1/16 the damping command would reach the motors as Kd 0
        _in_range("damping_kd", self.damping_kd, MIN_KD, MAX_KD)
        # every run ends in damping: a zero-length exit damping would end it on the last target
        _in_range("exit_damping_s", self.exit_damping_s, 0.1, 60.0)
        _in_range("joint_range_margin", self.joint_range_margin, 0.0, 1.0)
        _in_range("joint_speed_factor", self.joint_speed_factor, 1.0, 10.0)
        _in_range("quaternion_norm_tol", self.quaternion_norm_tol, 0.0, 0.5, low_open=True)
        _in_range("tracking_error_rad", self.tracking_error_rad, 0.0, math.pi, low_open=True)
        if not isinstance(self.tracking_ticks, int) or not 1 <= self.tracking_ticks <= 10000:
            raise ValueError(f"SafetyConfig.tracking_ticks must be an int in [1, 10000], got {self.tracking_ticks!r}")
        _in_range("tracking_share", self.tracking_share, 0.0, 1.0, low_open=True)
        _in_range("frozen_motor_s", self.frozen_motor_s, 0.0, 10.0, low_open=True)
        if not self.estop_buttons or any(b not in REMOTE_BUTTONS for b in self.estop_buttons):
            raise ValueError(
                f"SafetyConfig.estop_buttons must be a non-empty subset of {REMOTE_BUTTONS}, got {self.estop_buttons!r}"
            )


    def target_timeout(self, control_dt: float) -> float:
        """The target watchdog (s) for a policy of period `control_dt` (s).

        Raises:
          ValueError: an explicit target_timeout_s shorter than 1.5 policy periods, which
            would trip between two targets of a healthy policy.
        """
        if self.target_timeout_s is None:
            return self.target_timeout_periods * control_dt
        if self.target_timeout_s < 1.5 * control_dt:
            raise ValueError(
                f"SafetyConfig.target_timeout_s must be at least 1.5 policy periods "
                f"({1.5 * control_dt:g} s for control_dt {control_dt:g} s), got {self.target_timeout_s!r}"
            )
        return self.target_timeout_s


def _in_range(name: str, value: float, low: float, high: float, low_open: bool = False) -> None:
    ok = (
        not isinstance(value, bool)
        and isinstance(value, (int, float))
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


def limit_rate(target, previous, max_step: float) -> tuple[np.ndarray, bool]:
    """The per-tick target rate limit: each joint moves at most `max_step` rad from `previous`.

    Args:
      target, previous: [12] joint targets (rad) of this tick and of the last one sent.
      max_step: largest change per joint and tick (rad).
    Returns:
      ([12] float32 target, True if any joint was held back). Joints within the limit keep
      their target bit for bit.
    """
    target = np.asarray(target, np.float32)
    previous = np.asarray(previous, np.float32)
    delta = target - previous
    over = np.abs(delta) > max_step
    if not over.any():
        return target, False
    return np.where(over, previous + np.sign(delta) * np.float32(max_step), target).astype(np.float32), True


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
    """Σ|τ||q̇| over the leg motors (W), from estimated torques (N·m) and speeds (rad/s)
    (`egait.actuator.mechanical_power`, the power the energy reward was trained on)."""
    tau = np.asarray(tau, np.float64)[:NUM_LEG_MOTORS]
    dq = np.asarray(dq, np.float64)[:NUM_LEG_MOTORS]
    return float(act.mechanical_power(np, tau, dq))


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


@dataclasses.dataclass(frozen=True)
class StateLimits:
    """What a robot can physically report (SDK motor order); beyond it a reading is garbage.

    Attributes:
      q_lower, q_upper: [12] the hard joint range widened by the margin (rad).
      dq_max: [12] the joint speed limit times the factor (rad/s).
      quaternion_norm_tol: largest | |quaternion| − 1 |.
    """

    q_lower: np.ndarray
    q_upper: np.ndarray
    dq_max: np.ndarray
    quaternion_norm_tol: float = 0.1

    @classmethod
    def from_ranges(cls, lower, upper, velocity_limits, config: SafetyConfig) -> "StateLimits":
        """From a robot's hard joint range (rad) and velocity limits (rad/s), [12] each in
        SDK order, and the margins of `config`."""
        return cls(
            q_lower=np.asarray(lower, np.float64) - config.joint_range_margin,
            q_upper=np.asarray(upper, np.float64) + config.joint_range_margin,
            dq_max=np.asarray(velocity_limits, np.float64) * config.joint_speed_factor,
            quaternion_norm_tol=config.quaternion_norm_tol,
        )


def implausible(state: LowState, limits: StateLimits) -> str:
    """Why `state` cannot be a real measurement ('' when it can).

    Non-finite values are NON_FINITE's; this names finite values outside what the robot can
    do: a joint angle outside its range, a joint speed above its limit, a non-unit quaternion.
    """
    legs = slice(0, NUM_LEG_MOTORS)
    with np.errstate(invalid="ignore"):
        q = np.asarray(state.q[legs], np.float64)
        bad = np.flatnonzero((q < limits.q_lower) | (q > limits.q_upper))
        if bad.size:
            i = int(bad[0])
            return f"joint {i} at {q[i]:.4g} rad, outside [{limits.q_lower[i]:.3f}, {limits.q_upper[i]:.3f}]"
        dq = np.abs(np.asarray(state.dq[legs], np.float64))
        bad = np.flatnonzero(dq > limits.dq_max)
        if bad.size:
            i = int(bad[0])
            return f"joint {i} at {dq[i]:.4g} rad/s, above {limits.dq_max[i]:.1f}"
        norm = float(np.linalg.norm(np.asarray(state.quaternion, np.float64)))
        if abs(norm - 1.0) > limits.quaternion_norm_tol:
            return f"IMU quaternion of norm {norm:.4g}"
    return ""


def check_state(
    state: LowState, count: int, config: SafetyConfig, limits: StateLimits | None = None
) -> tuple[Fault, int]:
    """The checks that run on each newly received LowState.

    Args:
      state: the LowState.
      count: consecutive over-power count before this state.
      config: limits.
      limits: what the robot can report; None skips the plausibility check.
    Returns:
      (faults found, updated over-power count).
    """
    faults = Fault.NONE
    legs = slice(0, NUM_LEG_MOTORS)
    if non_finite(
        state.q[legs], state.dq[legs], state.quaternion, state.rpy, state.gyroscope, state.accelerometer
    ):
        faults |= Fault.NON_FINITE
    elif limits is not None and implausible(state, limits):
        faults |= Fault.IMPLAUSIBLE
    count = power_count(count, mechanical_power(state.tau_est, state.dq), config.power_limit_w)
    if count >= config.power_ticks:
        faults |= Fault.POWER
    if orientation_fault(state.rpy, config.max_roll, config.max_pitch):
        faults |= Fault.ORIENTATION
    if estop_pressed(state.wireless_remote, config.estop_buttons):
        faults |= Fault.ESTOP
    return faults, count


def tracking_window(window, q, target, bound: float) -> np.ndarray:
    """The tracking check's window after one more policy tick: per joint, whether it was
    further than `bound` (rad) from its target on each of the last ticks; a NaN counts as far.

    Args:
      window: [ticks, 12] bool, oldest tick first (all False at the policy's start).
      q: [12] measured joint positions (rad). target: [12] the target sent on the tick before.
    Returns:
      [ticks, 12] bool: the oldest row dropped, this tick's appended.
    """
    with np.errstate(invalid="ignore"):
        far = ~(np.abs(np.asarray(q, np.float64) - np.asarray(target, np.float64)) <= bound)
    return np.concatenate([np.asarray(window, bool)[1:], far[None]], axis=0)


def tracking_fault(window, q, target, share: float) -> str:
    """Why the tracking check trips ('' while every joint was far on fewer than `share` of
    the window's ticks).

    Args:
      window: [ticks, 12] bool from `tracking_window`. q, target: [12] rad, this tick's.
      share: in (0, 1]; a joint far on at least ceil(share · ticks) of them trips.
    """
    window = np.asarray(window, bool)
    ticks = window.shape[0]
    far = window.sum(axis=0)
    bad = np.flatnonzero(far >= math.ceil(share * ticks - 1e-9))
    if not bad.size:
        return ""
    i = int(bad[0])
    return (f"joint {i} at {float(q[i]):.3f} rad, {abs(float(q[i]) - float(target[i])):.3f} rad from its target, "
            f"far on {int(far[i])} of the last {ticks} ticks")


def sensor_signature(state: LowState) -> bytes:
    """The bytes of what a LowState measures (joints, IMU, feet): equal for two states whose
    sensors read bit-identical values, which a live robot's never do for long (IMU noise)."""
    return motor_records(state).tobytes() + body_signature(state)


def body_signature(state: LowState) -> bytes:
    """The bytes of what a LowState measures beside the leg motors: the IMU and the feet."""
    parts = (state.quaternion, state.gyroscope, state.accelerometer, state.rpy, state.foot_force)
    return b"".join(np.ascontiguousarray(a).tobytes() for a in parts)


def stale_state(now: float, state_stamp: float | None, sensors_stamp: float | None, timeout_s: float) -> str:
    """Why the LowState stream is stale ('' while it is fresh, or before the first state).

    Args:
      now: time (s, monotonic).
      state_stamp: arrival of the newest new LowState (a newer tick), None before the first.
      sensors_stamp: arrival of the last LowState whose sensors differed from the one before.
      timeout_s: the oldest acceptable LowState (s).
    """
    if state_stamp is None:
        return ""
    if is_stale(now, state_stamp, timeout_s):
        return f"no new LowState (by tick) for {(now - state_stamp) * 1e3:.0f} ms"
    if is_stale(now, sensors_stamp, timeout_s):
        return f"LowState sensors bit-identical for {(now - sensors_stamp) * 1e3:.0f} ms"
    return ""


def motor_records(state: LowState) -> np.ndarray:
    """[12, 3] the bits (uint32) of each leg motor's q, dq and tauEst, SDK order: a row that
    stays equal is a motor whose record froze."""
    legs = slice(0, NUM_LEG_MOTORS)
    values = np.stack([state.q[legs], state.dq[legs], state.tau_est[legs]], axis=1)
    return np.ascontiguousarray(values, np.float32).view(np.uint32)


def frozen_motors(now: float, changed_at, since: float, timeout_s: float) -> str:
    """Why some leg motor's record is frozen ('' when none is).

    Args:
      now: time (s, monotonic).
      changed_at: [12] when each motor's record last changed (s, same clock).
      since: when the check began to apply (position targets going out); a record
        unchanged since before counts from here.
      timeout_s: `SafetyConfig.frozen_motor_s`.
    """
    still = now - np.maximum(np.asarray(changed_at, np.float64), since)
    frozen = np.flatnonzero(still > timeout_s)
    if not frozen.size:
        return ""
    which = ("all 12 motor records" if frozen.size == NUM_LEG_MOTORS else
             "motor record" + ("s " if frozen.size > 1 else " ") + ", ".join(SDK_MOTOR_NAMES[i] for i in frozen))
    return (f"{which} (q, dq, tauEst) bit-identical for {float(np.min(still[frozen])) * 1e3:.0f} ms while the tick "
            "and the IMU change: a frozen joint encoder")


SILENCE_COUNTERS = ("received", "repeated", "reordered", "crc_errors", "length_errors", "head_errors", "other_errors")


def silence_cause(newest_tick: int, ever_advanced: bool, arrived: dict[str, int]) -> str:
    """What arrived instead of a new LowState, in words.

    Args:
      newest_tick: the tick of the newest LowState taken.
      ever_advanced: whether the tick has ever advanced (more than one LowState taken).
      arrived: the `egait.hw.udp.UdpStats` counters of SILENCE_COUNTERS since it was taken.
    """
    older, same = arrived["reordered"], arrived["repeated"]
    if older:
        return (f"{older} replies carry ticks older than {newest_tick}: the tick jumped (a reboot, or one "
                "far-future tick before)")
    if same and not ever_advanced:
        return (f"{same} replies repeat tick {newest_tick}, which has never advanced: a robot whose LowState tick "
                "does not count cannot run (a new state cannot be told from a replayed one)")
    if same:
        return f"{same} replies repeat tick {newest_tick}: the robot's tick stopped advancing"
    rejected = {k: arrived[k] for k in ("crc_errors", "length_errors", "head_errors", "other_errors")}
    if sum(rejected.values()):
        return invalid_text(**rejected)
    return "no reply at all" if not arrived["received"] else "replies arrive, none newer"


def state_fault_reason(faults: Fault, state: LowState, config: SafetyConfig, limits: StateLimits | None) -> str:
    """What a LowState's faults (from `check_state`) measured, one clause per fault bit."""
    parts = []
    if Fault.NON_FINITE in faults:
        parts.append("a non-finite joint or IMU value in the LowState")
    if Fault.IMPLAUSIBLE in faults and limits is not None:
        parts.append(implausible(state, limits))
    if Fault.POWER in faults:
        parts.append(f"Σ|τ·q̇| {mechanical_power(state.tau_est, state.dq):.0f} W over {config.power_limit_w:g} W "
                     f"for {config.power_ticks} LowStates")
    if Fault.ORIENTATION in faults:
        roll, pitch = float(state.rpy[0]), float(state.rpy[1])
        parts.append(f"roll {roll:.2f} rad, pitch {pitch:.2f} rad (limits ±{config.max_roll:g}, "
                     f"±{config.max_pitch:g} rad)")
    if Fault.ESTOP in faults:
        parts.append(f"remote e-stop ({'+'.join(config.estop_buttons)})")
    return "; ".join(parts)


def check_staleness(
    now: float, state_stamp: float | None, target_stamp: float | None, state_timeout_s: float, target_timeout_s: float
) -> Fault:
    """The watchdog checks of each sender tick (stamps, `now` and timeouts in s, one
    monotonic clock).

    Args:
      state_stamp: arrival time of the newest valid LowState, None before the first.
      target_stamp: time the newest policy target was published, None while no target
        is expected (before the first LowState, on exit).
      state_timeout_s, target_timeout_s: the oldest acceptable LowState and target (see
        `SafetyConfig.target_timeout` for the latter).
    """
    faults = Fault.NONE
    if state_stamp is not None and is_stale(now, state_stamp, state_timeout_s):
        faults |= Fault.STATE_STALE
    if target_stamp is not None and is_stale(now, target_stamp, target_timeout_s):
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
