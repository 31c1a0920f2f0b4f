"""Save and restore whole pytrees (a TrainState, or just PolicyParams), atomically.

A checkpoint is one `.npz` file: every leaf of the pytree as a numpy array, in flatten
order, plus a JSON header (leaf count, shapes, dtypes, and caller-supplied metadata such as
the iteration). It is written with `egait.atomic_file.atomic_write` (a temporary file in the
same directory, flushed, fsynced and renamed over the target), so a crash or kill never
leaves a broken checkpoint: readers see either the old file or the new one.

Restoring needs a *template* pytree of the same structure (build it the way the run was
built, e.g. `init_train_state` with the saved config); leaves are checked for shape and
dtype, and the restored values are bit-identical to the saved ones.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
import zlib
from typing import Any

import jax
import numpy as np

from egait.atomic_file import TEMP_PREFIX, atomic_write, remove_stale_temporaries  # noqa: F401 (used here and by callers)

HEADER = "__egait_header__"


class CheckpointError(ValueError):
    """A file that is not a checkpoint of the expected structure (the message names it)."""


def save(path: str, tree: Any, metadata: dict | None = None) -> str:
    """Writes `tree` (any pytree of arrays) and `metadata` (JSON-serializable) to `path`.

    Returns:
      path.
    """
    leaves = [np.asarray(x) for x in jax.tree.leaves(jax.device_get(tree))]
    header = {
        "num_leaves": len(leaves),
        "shapes": [list(x.shape) for x in leaves],
        "dtypes": [str(x.dtype) for x in leaves],
        "metadata": metadata or {},
    }
    arrays = {f"leaf_{i:05d}": x for i, x in enumerate(leaves)}
    arrays[HEADER] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    return atomic_write(path, npz_bytes(arrays))


# every entry's timestamp: `np.savez` stamps the time of writing, so two saves of the same
# state would differ in a few bytes
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An `.npz` archive of `arrays` (as `np.savez` writes it, read by `np.load`) whose bytes
    depend on the arrays alone: entries in order, one fixed timestamp. The same state saved
    twice, by two processes or two machines, gives the same file."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_TIME)
            info.create_system = 3  # Unix, whatever system writes it
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()


# what reading a broken .npz raises: a 0-byte file (EOFError), a torn or CRC-bad zip member
# (BadZipFile, zlib.error), a member that is not an array (ValueError), one that is missing
# (KeyError), an unreadable disk (OSError)
_READ_ERRORS = (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error)


def _open(path: str):
    """The npz archive at `path` and its header; CheckpointError for a file that is not one."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such file")
    if os.path.getsize(path) == 0:
        raise CheckpointError(f"{path} is not an egait checkpoint: the file is empty (0 bytes)")
    try:
        z = np.load(path)
    except _READ_ERRORS as e:
        raise CheckpointError(f"{path} is not an egait checkpoint (.npz): {_reason(e)}") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise CheckpointError(f"{path} is not an egait checkpoint (.npz)")
    try:
        header = json.loads(bytes(z[HEADER]).decode())
        if not (isinstance(header, dict) and isinstance(header.get("num_leaves"), int)
                and isinstance(header.get("metadata"), dict)):
            raise ValueError("it lacks num_leaves or metadata")
    except (*_READ_ERRORS, UnicodeDecodeError) as e:
        z.close()
        raise CheckpointError(f"{path} is not an egait checkpoint: no readable header ({_reason(e)})") from None
    return z, header


def _reason(error: BaseException) -> str:
    """An exception as a few words on one line."""
    text = " ".join(str(error).split())
    return text or type(error).__name__


def read_metadata(path: str) -> dict:
    """The metadata dict stored with a checkpoint."""
    z, header = _open(path)
    z.close()
    return header["metadata"]


def read_metadata_leaves(path: str) -> int:
    """The number of leaves a checkpoint's header records."""
    z, header = _open(path)
    z.close()
    return header["num_leaves"]


def restore(path: str, template: Any) -> tuple[Any, dict]:
    """Loads a checkpoint into the structure of `template`.

    Args:
      template: a pytree of arrays, or of `jax.ShapeDtypeStruct`s (from `jax.eval_shape`:
        no values need computing).
    Returns:
      (tree, metadata); the tree's leaves are numpy arrays (put them on devices as needed).
    Raises:
      CheckpointError (a ValueError): the file is not a checkpoint, or does not match the
        template (leaf count, shape or dtype).
    """
    t_leaves, treedef = jax.tree.flatten(template)
    z, header = _open(path)
    with z:
        if header["num_leaves"] != len(t_leaves):
            raise CheckpointError(f"{path}: checkpoint has {header['num_leaves']} leaves, the template "
                                  f"{len(t_leaves)} (was it written with another config?)")
        leaves = []
        for i, t in enumerate(t_leaves):
            try:
                x = z[f"leaf_{i:05d}"]
            except _READ_ERRORS as e:
                raise CheckpointError(f"{path}: leaf {i} cannot be read ({_reason(e)}): the file is incomplete or "
                                      "corrupted") from None
            shape = tuple(t.shape) if hasattr(t, "shape") else np.shape(t)
            dtype = np.dtype(t.dtype) if hasattr(t, "dtype") else np.asarray(t).dtype
            if tuple(x.shape) != tuple(shape) or x.dtype != dtype:
                raise CheckpointError(f"{path}: leaf {i} is {x.dtype}{list(x.shape)}, the template expects "
                                      f"{dtype}{list(shape)}")
            leaves.append(x)
    return jax.tree.unflatten(treedef, leaves), header["metadata"]


def non_finite_leaves(tree: Any) -> list[str]:
    """The key paths (as `jax.tree_util.keystr` writes them) of the floating-point leaves of
    `tree` that hold a NaN or an infinity."""
    bad = []
    for key, x in jax.tree_util.tree_flatten_with_path(tree)[0]:
        x = np.asarray(x)
        if np.issubdtype(x.dtype, np.inexact) and not np.all(np.isfinite(x)):
            bad.append(jax.tree_util.keystr(key))
    return bad
