"""Writing a file whole or not at all: `atomic_write`.

The payload goes to a temporary file in the target's directory, is flushed and fsynced, and
is renamed over the target, so that readers see the old file or the new one, never a part.
A write killed before its rename (SIGKILL, power loss) leaves its temporary file behind; the
temporary's name carries the writer's process id, and the next write into the same
directory removes those whose writer is gone.

The standard library only (no JAX, no numpy), so that the policy exporter and the robot
computer use the same writer as the trainer's checkpoints.
"""

from __future__ import annotations

import os
import re
import tempfile

TEMP_PREFIX = ".tmp-"
_TEMP_PID = re.compile(re.escape(TEMP_PREFIX) + r"(\d+)-")


def _writer_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True  # this process's own write in flight (another thread)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temporaries(directory: str) -> list[str]:
    """Removes the temporary files of writes into `directory` that were killed before their
    rename: those whose writer process is gone, and those of the earlier naming without a
    process id. Returns the removed paths."""
    removed = []
    for name in os.listdir(directory):
        if not name.startswith(TEMP_PREFIX):
            continue
        m = _TEMP_PID.match(name)
        if m is None or not _writer_alive(int(m.group(1))):
            path = os.path.join(directory, name)
            try:
                os.remove(path)
                removed.append(path)
            except FileNotFoundError:  # another writer's cleanup got there first
                pass
    return removed


def atomic_write(path: str, payload: bytes) -> str:
    """Writes `payload` to `path` through a temporary file in the same directory (flushed,
    fsynced, renamed over `path`): readers see the old file or the new one, never a part.
    Stale temporary files of killed writes in that directory are removed first.

    Returns:
      path.
    Raises:
      OSError: naming `path` (a full disk, a file-size limit, a read-only directory);
        `path` is then as it was and no temporary file is left.
    """
    directory = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(directory, exist_ok=True)
        remove_stale_temporaries(directory)
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f"{TEMP_PREFIX}{os.getpid()}-",
                                   suffix="-" + os.path.basename(path))
    except OSError as e:
        raise _naming(e, path) from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.remove(tmp)
        if isinstance(e, OSError):
            raise _naming(e, path) from None  # a full disk (ENOSPC), a size limit (EFBIG): `path` is as it was
        raise
    return path


def _naming(error: OSError, path: str) -> OSError:
    """`error` naming `path` (the file a caller writes), not a temporary; same errno and
    subclass (PermissionError, …)."""
    return OSError(error.errno, error.strerror, path) if error.errno is not None else error
