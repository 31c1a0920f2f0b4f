"""MuJoCo's interactive viewer on the C-MuJoCo sim-to-sim loop (`examples/play.py --viewer`).

The loop is `egait.sim2sim.Sim2Sim.run`, unchanged: the viewer shows its model and data after
every control step, at the speed of the simulation (`RealTime`), and the velocity command
follows the keyboard as the hardware runner's keyboard mode maps it (`KeyCommands`: w/s v_x,
a/d v_y, j/l ω_z, space zero; steps and limits of `egait.hw.runner.RunnerConfig`). A fall
restarts the robot; closing the window ends the run. MuJoCo's viewer keeps its own shortcuts
(W is also its wireframe switch, S shadows, ...): they only change what is drawn.

`watch` takes any viewer with MuJoCo's passive-viewer methods (`is_running`, `sync`, `lock`,
`opt`, `cam`), so the loop runs headless in tests; `launch` opens the real one, which needs a
display (`display_problem` says in one line where there is none). No JAX.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Callable

import numpy as np

from egait.hw.operator import COMMAND_KEYS, keyboard_command

KEY_HELP = f"viewer keys: {COMMAND_KEYS}; a fall restarts the robot; close the window to stop"


def display_problem(environ=None, platform: str | None = None, executable: str | None = None) -> str | None:
    """None where MuJoCo's viewer can open a window; else one line saying why it cannot."""
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    executable = sys.executable if executable is None else executable
    if platform.startswith("linux") and not (environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY")):
        return ("no display (DISPLAY and WAYLAND_DISPLAY are not set): the viewer needs a desktop session or X "
                "forwarding (ssh -X); --video writes an .mp4 instead")
    if platform == "darwin" and os.path.basename(executable) != "mjpython":
        return "on macOS MuJoCo's viewer runs under mjpython: mjpython examples/play.py --viewer ..."
    return None


def runner_key_settings() -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(keyboard_step, max_command) of the hardware runner's defaults (m/s, m/s, rad/s)."""
    from egait.hw.runner import RunnerConfig

    defaults = {f.name: f.default for f in dataclasses.fields(RunnerConfig)}
    return tuple(defaults["keyboard_step"]), tuple(defaults["max_command"])


class KeyCommands:
    """The velocity command (v_x, v_y, ω_z) that the viewer's keys set.

    Args:
      start: [3] the command before any key (clipped to ±limit).
      step: [3] change per key press; limit: [3] |limit| of each component.
    """

    def __init__(self, start, step, limit):
        self.step, self.limit = tuple(step), tuple(limit)
        self.command = np.clip(np.asarray(start, np.float32), -np.asarray(limit), np.asarray(limit))

    def press(self, keycode: int) -> None:
        """A key press as the viewer reports it (a GLFW key code: a letter is its upper-case
        ASCII code, space 32); keys that set no command are ignored."""
        key = chr(keycode).lower() if 0 <= keycode < 128 else ""
        self.command = keyboard_command(self.command, key, self.step, self.limit)

    def __call__(self, t: float) -> np.ndarray:
        """The command now, (3,) (a `Sim2Sim.run` command: a function of time)."""
        return np.asarray(self.command, np.float64)


class RealTime:
    """Paces a loop at simulated time: `wait(t)` sleeps until t seconds of simulation are due
    on the wall clock since the first call. A machine that falls behind by more than
    `max_lag_s` starts counting again from where it is, rather than racing to catch up."""

    def __init__(self, clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                 max_lag_s: float = 0.5):
        self.clock, self.sleep, self.max_lag_s = clock, sleep, max_lag_s
        self._start = None

    def wait(self, sim_t: float) -> None:
        now = self.clock()
        if self._start is None:
            self._start = now - sim_t
        delay = self._start + sim_t - now
        if delay > 0:
            self.sleep(delay)
        elif delay < -self.max_lag_s:
            self._start = now - sim_t


def _look(sim, viewer) -> None:
    """The viewer as the videos look: collision geoms shown (they carry the robot's look), the
    camera following the trunk."""
    import mujoco

    with viewer.lock():
        viewer.opt.geomgroup[3] = 1
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        viewer.cam.trackbodyid = sim.trunk_id
        viewer.cam.distance = 3.0 * float(sim.robot.init_height) / 0.34  # a Go1 fills a third of the view


def watch(sim, viewer, keys: KeyCommands, seconds: float, pace: RealTime, settle_s: float = 0.0):
    """Runs `sim` (an `egait.sim2sim.Sim2Sim`) for `seconds` or until the viewer closes, the
    viewer synced after every control step, the command from `keys`, paced by `pace`; a fall
    restarts the robot. `settle_s`: hold the default pose this long first. Returns the run's
    SimLog."""
    _look(sim, viewer)

    def on_step(k: int, s) -> bool:
        viewer.sync()
        pace.wait((k + 1) * s.control_dt)
        return viewer.is_running()

    return sim.run(keys, seconds, settle_s=settle_s, stop_on_fall=False, restart_on_fall=True, on_step=on_step)


def launch(sim, keys: KeyCommands, seconds: float, settle_s: float = 0.0):
    """Opens MuJoCo's passive viewer on `sim` and runs `watch` in it. Raises RuntimeError
    with one line where no window can be opened."""
    import mujoco.viewer

    try:
        viewer = mujoco.viewer.launch_passive(sim.model, sim.data, key_callback=keys.press)
    except Exception as e:  # GLFW's errors come as several types
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise RuntimeError(f"MuJoCo's viewer could not open a window ({first})") from None
    with viewer:
        return watch(sim, viewer, keys, seconds, RealTime(), settle_s=settle_s)
