"""The velocity command as the policy gets it: changed at a bounded acceleration, and the
speed ramp of the paper's real-robot experiment (Fig. 2).

Whatever the operator asks for (the flags, a key, a stick, the ramp), the command handed to
the policy moves towards it by at most `accel · control_dt` per policy tick in v_x and in
v_y and `yaw_accel · control_dt` in ω_z, starting from 0 when the policy takes over: a step
from the keyboard becomes a ramp at `accel`, and a robot is never asked to jump from
standing to a gallop. The paper's Fig. 2 run accelerates at 0.5 m/s², the default.

The ramp (`SpeedRamp`) is therefore only a schedule of *requests*: rest (v_x 0), v_max until
the command has got there and held it for `hold_s`, then 0 again until the command is back
at rest and has rested; the acceleration limit turns each step of the schedule into the
ramp 0 → v_max → 0 at `accel`.

Imports numpy and the standard library only.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

# the largest acceleration a Go1 command may ask for: 10 m/s² takes a Go1 from standing to
# its top speed (~3.5 m/s) in a third of a second, past anything a policy trained on
MAX_ACCEL = 10.0


def _in_range(name: str, value, lo: float, hi: float, unit: str, lo_open: bool = True) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not ((lo < value) if lo_open else (lo <= value)) or value > hi:
        raise ValueError(f"{name} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}, got {value!r}")


@dataclasses.dataclass(frozen=True)
class CommandShaping:
    """How fast the command the policy gets may change.

    Attributes:
      accel: largest rate of change of v_x and of v_y, each (m/s²); 0.5, the paper's.
      yaw_accel: largest rate of change of ω_z (rad/s²).
    """

    accel: float = 0.5
    yaw_accel: float = 1.0

    def __post_init__(self):
        _in_range("CommandShaping.accel", self.accel, 0.0, MAX_ACCEL, "m/s²")
        _in_range("CommandShaping.yaw_accel", self.yaw_accel, 0.0, 2.0 * MAX_ACCEL, "rad/s²")

    def max_step(self, control_dt: float) -> np.ndarray:
        """[3] the largest change of (v_x, v_y, ω_z) in one policy tick of `control_dt` s."""
        return np.array([self.accel, self.accel, self.yaw_accel], np.float64) * control_dt


def limit_change(current, requested, max_step) -> np.ndarray:
    """One tick of the acceleration limit: `current` [3] moved towards `requested` [3] by at
    most `max_step` [3] per component (so it lands on `requested` once within reach).

    Returns:
      [3] float32 (m/s, m/s, rad/s).
    """
    current = np.asarray(current, np.float64)
    step = np.clip(np.asarray(requested, np.float64) - current, -np.asarray(max_step), np.asarray(max_step))
    return (current + step).astype(np.float32)


@dataclasses.dataclass(frozen=True)
class SpeedRamp:
    """The paper's Fig. 2 profile as requests: v_x 0 → v_max → 0, at the shaping's `accel`.

    Attributes:
      v_max: the top of the ramp (m/s), 2.5 as in the paper.
      hold_s: how long the command stays at v_max (s).
      rest_s: how long the command stays at 0 before the ramp and after the return (s).
    """

    v_max: float = 2.5
    hold_s: float = 2.0
    rest_s: float = 1.0

    def __post_init__(self):
        _in_range("SpeedRamp.v_max", self.v_max, 0.0, 4.0, "m/s")
        _in_range("SpeedRamp.hold_s", self.hold_s, 0.0, 600.0, "s", lo_open=False)
        _in_range("SpeedRamp.rest_s", self.rest_s, 0.0, 600.0, "s", lo_open=False)

    def duration_s(self, accel: float) -> float:
        """Length of the whole profile at `accel` m/s² (s): rest, up, hold, down, rest."""
        return 2.0 * (self.rest_s + self.v_max / accel) + self.hold_s

    def requested(self, t: float, accel: float) -> np.ndarray:
        """[3] the command requested `t` s after the policy took over (v_x only; v_y, ω_z 0).

        v_max from `rest_s` until the acceleration limit has reached it and held it for
        `hold_s`, 0 before and after; the limit makes the ramp out of it.
        """
        up = self.rest_s <= t < self.rest_s + self.v_max / accel + self.hold_s
        return np.array([self.v_max if up else 0.0, 0.0, 0.0], np.float32)

    def done(self, t: float, accel: float) -> bool:
        """Whether the profile is over `t` s after the policy took over."""
        return t >= self.duration_s(accel)
