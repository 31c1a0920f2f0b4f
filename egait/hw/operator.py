"""Operator input of the runner: the terminal's keys, the Go1 remote and the speed ramp.

Keys (in a terminal): Enter starts the policy, r resets a latched fault, x is a software
e-stop, Ctrl-C ends the run; with `command_source="keyboard"` also w/s, a/d, j/l change
v_x, v_y, ω_z and space zeroes the command. The remote (from LowState.wireless_remote):
the confirm button starts (on its press, not while held), the reset buttons held together
reset, and with `command_source="remote"` the sticks give the command. With
`command_source="ramp"` the command follows `egait.hw.command_shaping.SpeedRamp` and the run
ends when the profile is over.

What the operator asks for is the *requested* command; the policy gets it through the
acceleration limit of `egait.hw.command_shaping` (from 0 when the policy takes over).

Imports numpy, the standard library, egait.hw.protocol and egait.hw.command_shaping only.
"""

from __future__ import annotations

import os
import select
import sys
from typing import Sequence

import numpy as np

from egait.hw.command_shaping import CommandShaping, SpeedRamp, limit_change
from egait.hw.protocol import button_mask, decode_remote

COMMAND_SOURCES = ("flags", "keyboard", "remote", "ramp")
COMMAND_KEYS = "w/s vx±, a/d vy±, j/l wz±, space zero"
CONTROL_KEYS = "Enter start, r reset, x e-stop, Ctrl-C quit"
KEY_HELP = f"keys: {COMMAND_KEYS}, {CONTROL_KEYS}"


def key_help(command_source: str) -> str:
    """The keys that do something for this command source (velocity keys only for "keyboard")."""
    return KEY_HELP if command_source == "keyboard" else f"keys: {CONTROL_KEYS}"


class Keyboard:
    """Single-key input from a terminal without blocking (cbreak mode, restored on close).

    Disabled (no keys, ever) when stdin is not a terminal.
    """

    def __init__(self, stream=None):
        self._fd = None
        self._saved = None
        stream = sys.stdin if stream is None else stream
        try:
            if stream is not None and stream.isatty():
                import termios
                import tty

                self._fd = stream.fileno()
                self._saved = termios.tcgetattr(self._fd)
                tty.setcbreak(self._fd)  # Ctrl-C still sends SIGINT
        except (OSError, ValueError, ImportError):
            self._fd = None

    @property
    def enabled(self) -> bool:
        return self._fd is not None

    def keys(self) -> str:
        """Keys pressed since the last call ('' when none)."""
        if self._fd is None:
            return ""
        try:
            if not select.select([self._fd], [], [], 0)[0]:
                return ""
            return os.read(self._fd, 64).decode(errors="ignore")
        except OSError:
            return ""

    def close(self) -> None:
        """Restores the terminal (a terminal already gone, as after SIGHUP, is left alone)."""
        if self._fd is not None and self._saved is not None:
            import termios

            try:
                termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            except (OSError, termios.error):
                pass
        self._fd = None


def keyboard_command(command: np.ndarray, keys: str, step, limit) -> np.ndarray:
    """Applies velocity keys (w/s, a/d, j/l, space) to a command [3], clipped to ±limit."""
    cmd = np.array(command, np.float32)
    deltas = {"w": (0, 1), "s": (0, -1), "a": (1, 1), "d": (1, -1), "j": (2, 1), "l": (2, -1)}
    for k in keys:
        if k == " ":
            cmd[:] = 0.0
        elif k in deltas:
            i, sign = deltas[k]
            cmd[i] += sign * step[i]
    return np.clip(cmd, -np.asarray(limit, np.float32), np.asarray(limit, np.float32))


def remote_command(wireless_remote: bytes, limit) -> np.ndarray:
    """Velocity command [3] from the remote's sticks, as walk-these-ways maps them:
    v_x = ly, v_y = −lx, ω_z = −rx, each times its limit."""
    r = decode_remote(wireless_remote)
    sticks = np.clip(np.array([r.ly, -r.lx, -r.rx], np.float32), -1.0, 1.0)
    return sticks * np.asarray(limit, np.float32)


class OperatorInput:
    """Keys, remote and ramp → the velocity command and the operator's requests.

    `requested` is what the operator asks for; `command` is what the policy gets: 0 until the
    policy takes over, then moved towards `requested` by `advance` on each policy tick at
    the shaping's accelerations.

    Args:
      command_source: "flags" (the fixed command), "keyboard", "remote" or "ramp".
      command: [3] the start command (v_x m/s, v_y m/s, ω_z rad/s).
      max_command: [3] |limit| of each component. keyboard_step: [3] change per key.
      confirm_button: remote button whose press confirms the start.
      reset_buttons: remote buttons that, held together, reset a fault.
      keyboard: the key source, or None.
      shaping: the acceleration limits. control_dt: the policy period (s).
      speed_ramp: the profile of `command_source="ramp"`.
    """

    def __init__(
        self,
        command_source: str,
        command: Sequence[float],
        max_command: Sequence[float],
        keyboard_step: Sequence[float],
        confirm_button: str,
        reset_buttons: Sequence[str],
        keyboard: Keyboard | None,
        shaping: CommandShaping,
        control_dt: float,
        speed_ramp: SpeedRamp,
    ):
        self.command_source = command_source
        self._start_command = np.asarray(command, np.float32)
        self.max_command, self.keyboard_step = max_command, keyboard_step
        self.confirm_button, self.reset_buttons = confirm_button, tuple(reset_buttons)
        self.keyboard = keyboard
        self.shaping, self.control_dt, self.speed_ramp = shaping, control_dt, speed_ramp
        self._max_step = shaping.max_step(control_dt)
        self.reset()

    def reset(self) -> None:
        """Back to the start: the start command requested, 0 given (the policy's ramp starts
        again from rest), the ramp's clock at 0; the remote's buttons count as released."""
        self.requested = self._start_command.copy()
        self.command = np.zeros(3, np.float32)
        self.policy_ticks = 0  # policy ticks since the policy took over: the ramp's clock
        self._prev_buttons = 0

    def advance(self) -> np.ndarray:
        """One policy tick: `command` moved towards the requested command by at most the
        shaping's accelerations times control_dt. Returns the command [3] for this tick."""
        if self.command_source == "ramp":
            self.requested = self.speed_ramp.requested(self.policy_ticks * self.control_dt, self.shaping.accel)
        self.command = limit_change(self.command, self.requested, self._max_step)
        self.policy_ticks += 1
        return self.command

    def ramp_done(self) -> bool:
        """Whether the ramp of `command_source="ramp"` is over (always False otherwise)."""
        t = self.policy_ticks * self.control_dt
        return self.command_source == "ramp" and self.speed_ramp.done(t, self.shaping.accel)

    def poll(self, wireless_remote: bytes | None) -> set[str]:
        """Reads the keys and the remote (None: no LowState yet); updates `requested`.

        Returns:
          the requests of this tick, a subset of {"start", "reset", "estop", "stop"}
          ("stop": the ramp is over).
        """
        requests = {"stop"} if self.ramp_done() else set()
        keys = self.keyboard.keys() if self.keyboard is not None else ""
        if "\n" in keys or "\r" in keys:
            requests.add("start")
        if "r" in keys:
            requests.add("reset")
        if "x" in keys:
            requests.add("estop")
        if self.command_source == "keyboard":
            self.requested = keyboard_command(self.requested, keys, self.keyboard_step, self.max_command)
        if wireless_remote is not None:
            remote = decode_remote(wireless_remote)
            pressed_now = remote.buttons & ~self._prev_buttons
            self._prev_buttons = remote.buttons
            if remote.pressed(self.confirm_button) and pressed_now & button_mask(self.confirm_button):
                requests.add("start")
            if remote.pressed(*self.reset_buttons):
                requests.add("reset")
            if self.command_source == "remote":
                self.requested = remote_command(wireless_remote, self.max_command)
        return requests
