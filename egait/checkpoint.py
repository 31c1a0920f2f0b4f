"""Save and restore whole pytrees (a TrainState, or just PolicyParams), atomically.

A checkpoint is one `.npz` file: every leaf of the pytree as a numpy array, in flatten
order, plus a JSON header (leaf count, shapes, dtypes, and caller-supplied metadata such as
the iteration). It is written to a temporary file in the same directory, flushed, fsynced
and renamed over the target, so a crash or kill never leaves a broken checkpoint: readers
see either the old file or the new one.

Restoring needs a *template* pytree of the same structure (build it the way the run was
built, e.g. `init_train_state` with the saved config); leaves are checked for shape and
dtype, and the restored values are bit-identical to the saved ones.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from typing import Any

import jax
import numpy as np

HEADER = "__egait_header__"


def _atomic_write(path: str, payload: bytes) -> None:
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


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
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _atomic_write(path, buf.getvalue())
    return path


def read_metadata(path: str) -> dict:
    """The metadata dict stored with a checkpoint."""
    with np.load(path) as z:
        return json.loads(bytes(z[HEADER]).decode())["metadata"]


def restore(path: str, template: Any) -> tuple[Any, dict]:
    """Loads a checkpoint into the structure of `template`.

    Returns:
      (tree, metadata); the tree's leaves are numpy arrays (put them on devices as needed).
    Raises:
      ValueError: the file does not match the template (leaf count, shape or dtype).
    """
    t_leaves, treedef = jax.tree.flatten(template)
    with np.load(path) as z:
        header = json.loads(bytes(z[HEADER]).decode())
        if header["num_leaves"] != len(t_leaves):
            raise ValueError(f"{path}: checkpoint has {header['num_leaves']} leaves, the template {len(t_leaves)} "
                             "(was it written with another config?)")
        leaves = []
        for i, t in enumerate(t_leaves):
            x = z[f"leaf_{i:05d}"]
            if tuple(x.shape) != tuple(np.shape(t)) or x.dtype != np.asarray(t).dtype:
                raise ValueError(f"{path}: leaf {i} is {x.dtype}{list(x.shape)}, the template expects "
                                 f"{np.asarray(t).dtype}{list(np.shape(t))}")
            leaves.append(x)
    return jax.tree.unflatten(treedef, leaves), header["metadata"]
