"""Signals that end a run: SIGINT (Ctrl-C), SIGTERM (a service stop, `kill`), SIGHUP (the
SSH session or terminal went away), SIGQUIT (Ctrl-\\) and SIGTSTP (Ctrl-Z) become a stop
request, so that the runner leaves through its exit damping instead of dying (SIGQUIT) or
stopping (SIGTSTP) with a position target on the wire: a stopped runner sends nothing, and
the robot holds the last target for as long as it stays stopped.

SIGINT, SIGTERM, SIGQUIT and SIGTSTP are always taken over, even where the process inherited
them ignored (SIG_IGN: a job started with `&` from a script ignores SIGINT and SIGQUIT, a
parent may ignore SIGTERM), since a robot run that no signal can stop runs on until SIGKILL,
with the last target held.
SIGHUP is taken over too, unless it was inherited ignored and the caller asks to keep that
(`keep_ignored_sighup`: a run under `nohup` meant to outlive its SSH session). SIGKILL
cannot be caught; the README says what the operator does about it.

Handlers can be installed from the main thread only (a Python rule); elsewhere this does
nothing, and the caller's own thread structure decides how a run is stopped.

Imports the standard library only.
"""

from __future__ import annotations

import signal
import threading
from typing import Callable

EXIT_SIGNALS = tuple(
    getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGTSTP") if hasattr(signal, n)
)
_HANGUP = getattr(signal, "SIGHUP", None)


class ExitSignals:
    """Context manager: while inside, the exit signals call `on_signal(name)` instead of
    ending the process; the previous handlers come back on leaving (SIG_DFL where the
    previous one was installed outside Python).

    Args:
      on_signal: called in the main thread with the signal's name ("SIGTERM", …); must only
        set flags (it runs between two bytecodes of whatever the main thread is doing).
      keep_ignored_sighup: leave SIGHUP ignored where the process inherited it ignored.
    """

    def __init__(self, on_signal: Callable[[str], None], keep_ignored_sighup: bool = False):
        self._on_signal = on_signal
        self._keep_ignored_sighup = keep_ignored_sighup
        self._previous: dict[int, object] = {}
        self._kept: list[str] = []

    def __enter__(self) -> "ExitSignals":
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in EXIT_SIGNALS:
            previous = signal.getsignal(sig)
            if sig == _HANGUP and previous is signal.SIG_IGN and self._keep_ignored_sighup:
                self._kept.append(signal.Signals(sig).name)
                continue
            self._previous[sig] = previous
            signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame) -> None:
        self._on_signal(signal.Signals(signum).name)

    @property
    def installed(self) -> tuple[str, ...]:
        """Names of the signals taken over: those that end the run."""
        return tuple(signal.Signals(s).name for s in self._previous)

    def describe(self) -> str:
        """One line: which signals end the run, and which stay ignored."""
        if not self._previous:
            return "no exit signals taken over (not the main thread): only stop() ends the run"
        line = f"{', '.join(self.installed)} end the run (with the exit damping)"
        if self._kept:
            line += f"; {', '.join(self._kept)} stays ignored, as inherited (keep_ignored_sighup)"
        return line

    def __exit__(self, *exc) -> None:
        for sig, previous in self._previous.items():
            signal.signal(sig, signal.SIG_DFL if previous is None else previous)
        self._previous.clear()
