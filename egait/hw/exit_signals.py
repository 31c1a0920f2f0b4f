"""Signals that end a run: SIGINT (Ctrl-C), SIGTERM (a service stop, `kill`) and SIGHUP (the
SSH session or terminal went away) become a stop request, so that the runner leaves through
its exit damping instead of dying with a position target on the wire.

Only signals whose disposition would end the process are taken over: one that is ignored
(SIG_IGN, e.g. SIGHUP under `nohup`) stays ignored, since whoever started the process asked
for that. SIGKILL cannot be caught; the README says what the operator does about it.

Handlers can be installed from the main thread only (a Python rule); elsewhere this does
nothing, and the caller's own thread structure decides how a run is stopped.

Imports the standard library only.
"""

from __future__ import annotations

import signal
import threading
from typing import Callable

EXIT_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class ExitSignals:
    """Context manager: while inside, the exit signals call `on_signal(name)` instead of
    ending the process; the previous handlers come back on leaving.

    Args:
      on_signal: called in the main thread with the signal's name ("SIGTERM", …); must only
        set flags (it runs between two bytecodes of whatever the main thread is doing).
    """

    def __init__(self, on_signal: Callable[[str], None]):
        self._on_signal = on_signal
        self._previous: dict[int, object] = {}

    def __enter__(self) -> "ExitSignals":
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in EXIT_SIGNALS:
            previous = signal.getsignal(sig)
            if previous is signal.SIG_IGN or previous is None:  # None: set outside Python; leave it
                continue
            self._previous[sig] = previous
            signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame) -> None:
        self._on_signal(signal.Signals(signum).name)

    @property
    def installed(self) -> tuple[str, ...]:
        """Names of the signals taken over."""
        return tuple(signal.Signals(s).name for s in self._previous)

    def __exit__(self, *exc) -> None:
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)
        self._previous.clear()
