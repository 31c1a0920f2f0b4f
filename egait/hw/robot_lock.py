"""One runner per robot on a computer: an exclusive lock named by the robot's address.

Two runners that drive one robot (each from its own local port) interleave their targets at
the motors, and neither sees it: the robot answers whoever sent last. Before its socket
opens, a run takes `RobotLock(robot_ip, robot_port)`: an `flock` on
`<lock dir>/egait-robot-<ip>-<port>.lock`, which the kernel releases when the process ends
however it ends (`kill -9` included), so a lock never outlives its runner. A second runner
for the same address on the same computer is refused with one line naming the first one's
pid. A runner on another computer cannot be seen from here (the robot accepts LowCmds from
any address); the README says so.

The lock directory is /tmp, not $TMPDIR: two shells with different TMPDIRs must find the
same lock. The file holds the holder's pid, and goes when the run ends; a runner that took
the lock on a file removed meanwhile (it opened the file just before its holder removed it)
sees that the path is no longer its file and takes the lock anew, so that two runners never
hold locks on two different files of one name.

Imports the standard library only (fcntl: Linux and macOS, where the runner runs).
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import tempfile

LOCK_DIR = "/tmp" if os.path.isdir("/tmp") else tempfile.gettempdir()


class RobotBusyError(RuntimeError):
    """Another runner on this computer holds the robot's lock. The message is one line."""


class RobotLock:
    """Context manager: holds the lock of the robot at `robot_ip`:`robot_port` while inside.

    Args:
      robot_ip, robot_port: the robot's address, as the runner sends to it.
      directory: where the lock file lives (default LOCK_DIR).
    Raises (on entering):
      RobotBusyError: another process (or another RobotLock of this one) holds it.
      OSError: the lock file cannot be opened at all.
    """

    def __init__(self, robot_ip: str, robot_port: int, directory: str | None = None):
        self.address = f"{robot_ip}:{robot_port}"
        name = re.sub(r"[^0-9A-Za-z.-]", "_", f"{robot_ip}-{int(robot_port)}")
        self.path = os.path.join(directory or LOCK_DIR, f"egait-robot-{name}.lock")
        self._fd: int | None = None

    def __enter__(self) -> "RobotLock":
        while True:
            fd = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                holder = _read_pid(fd)
                os.close(fd)
                if e.errno not in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES):
                    raise
                raise RobotBusyError(
                    f"another runner{f' (pid {holder})' if holder else ''} drives {self.address} from this "
                    f"computer (lock {self.path}); stop it first: two controllers would interleave their targets"
                ) from None
            if _is_file_at(fd, self.path):
                break
            os.close(fd)  # its holder removed it as we opened it: the lock is on the path's new file
        try:  # for the message of the next runner; a lock file of another user stays as it is
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError:
            pass
        self._fd = fd
        return self

    def _open(self) -> int:
        flags = os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        try:
            return os.open(self.path, os.O_RDWR | flags, 0o666)
        except PermissionError:  # another user's lock file (mode 0644 under their umask): a read lock works too
            return os.open(self.path, os.O_RDONLY | flags)

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            try:  # removed while still locked: a runner that opened it meanwhile finds it gone, and retries
                os.unlink(self.path)
            except OSError:  # another user's file in a sticky /tmp: it stays, unlocked
                pass
            os.close(self._fd)  # releases the flock
            self._fd = None


def _is_file_at(fd: int, path: str) -> bool:
    """Whether the open file `fd` is still the file at `path`."""
    try:
        st = os.stat(path, follow_symlinks=False)
    except FileNotFoundError:
        return False
    own = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (own.st_dev, own.st_ino)


def _read_pid(fd: int) -> str:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        return ""
    return text if text.isdigit() else ""
