"""An exported policy file opened for inference: `open_policy` gives an `OnnxPolicy`.

The one reader of egait's ONNX policy files: the hardware runner, `examples/play.py`,
sim-to-sim (`egait.sim2sim`) and `egait.export.load` all open a file here. Opening reads
the file's bytes (a missing file, a run directory, a `.npz` checkpoint or a corrupted file
is refused with one line saying which), starts an onnxruntime session on them, decodes every
metadata entry from JSON and types it (`egait.hw.policy_file.PolicyMetadata`, which also
decides what a file exported before an entry existed means). The Go1 runner's own checks
(hashes, its observation set, probe inferences) are `egait.hw.policy_file.check_policy`.

Imports numpy, the standard library, egait.obs and egait.hw.policy_file; onnxruntime when a
file is opened. No JAX, no onnx: this runs on the robot's computer.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np

from egait.hw.policy_file import (
    PolicyFileError,
    PolicyMetadata,
    onnx_graph_bytes,
    onnx_metadata_keys,
    read_policy_bytes,
)
from egait.obs import ObsSpec


@dataclasses.dataclass(frozen=True)
class OnnxPolicy:
    """An exported policy run by onnxruntime, with its metadata.

    Call it with obs float32 [batch, obs_dim] (or [obs_dim]) to get actions [batch, J]
    (or [J]).

    Attributes:
      path: the .onnx file it was opened from.
      metadata: every metadata entry, JSON-decoded, as the file stores it: what
        `policy_sha256` covers (`egait.hw.policy_file.verify_hashes`).
      typed_metadata: the same entries checked and typed (obs_spec, gains, actuator,
        estimated_terms, …; `PolicyMetadata`).
      session: the onnxruntime InferenceSession.
      model: the file's bytes, read once: those the session was built from and the
        metadata decoded from, so that the hashes are checked on what runs
        (`egait.hw.policy_file.verify_hashes`), not on a second read of a file that may
        have changed since.
    """

    path: str
    metadata: dict
    typed_metadata: PolicyMetadata
    session: Any
    model: bytes | None = dataclasses.field(default=None, repr=False)

    @property
    def obs_spec(self) -> ObsSpec:
        """The observation layout the policy reads (stored at export)."""
        return self.typed_metadata.obs_spec

    @property
    def obs_dim(self) -> int:
        """Size of one observation (history included)."""
        return self.obs_spec.size

    @property
    def actuator(self) -> str:
        """The actuator model the policy trained with (egait.actuator.ACTUATORS)."""
        return self.typed_metadata.actuator

    @property
    def estimated_terms(self) -> tuple[str, ...]:
        """Names of the estimator's outputs; () without an estimator."""
        return self.typed_metadata.estimated_terms

    @property
    def estimated_ranges(self) -> tuple[tuple[float, float], ...]:
        """[lo, hi] training range of each estimated term (its estimate's −1 and 1)."""
        return self.typed_metadata.estimated_ranges

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions [batch, J] (or [J]) for obs [batch, obs_dim] (or [obs_dim]), float32."""
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        out = self.session.run(["actions"], {"obs": obs[None] if single else obs})[0]
        return out[0] if single else out

    def estimate(self, obs: np.ndarray) -> np.ndarray:
        """The estimator's output for obs [batch, obs_dim] (or [obs_dim]): [batch, P] (or [P]),
        each entry scaled to [−1, 1] over its training range; P = 0 without an estimator."""
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if not self.estimated_terms:
            out = np.zeros((batch.shape[0], 0), np.float32)
        else:
            out = self.session.run(["estimate"], {"obs": batch})[0]
        return out[0] if single else out


def open_policy(path: str, threads: int = 1) -> OnnxPolicy:
    """Opens an exported policy file for inference, without JAX.

    Args:
      path: the .onnx file.
      threads: onnxruntime intra-op threads (1 keeps the runner on one core).
    Returns:
      an `OnnxPolicy`, its metadata decoded and typed (the Go1 runner's own checks, the
      hashes among them, are `egait.hw.policy_file.check_policy`).
    Raises:
      PolicyFileError: not a file, not an ONNX model, not an egait policy, or a metadata
        entry out of its range (one line naming the file and the field).
    """
    import onnxruntime as ort

    data = read_policy_bytes(path)
    try:
        onnx_graph_bytes(data)
        keys = onnx_metadata_keys(data)
    except ValueError as e:
        raise PolicyFileError(None, f"is not an ONNX model ({e})", path) from None
    repeated = sorted({k for k in keys if keys.count(k) > 1})
    if repeated:  # readers disagree on which value counts: onnxruntime keeps one, onnx lists both
        raise PolicyFileError(f"metadata {repeated[0]}", f"appears {keys.count(repeated[0])} times; each key must "
                              "appear once (the file was edited after export): export it again", path)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    try:
        session = ort.InferenceSession(data, sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own exception types, one per failure
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise PolicyFileError(None, f"onnxruntime cannot load it ({first})", path) from None
    props = session.get_modelmeta().custom_metadata_map
    if "obs_spec" not in props or "robot" not in props:
        raise PolicyFileError(None, "is not an egait policy (its metadata has no obs_spec or robot)", path)
    metadata = {}
    for key, text in props.items():
        try:
            metadata[key] = json.loads(text)
        except ValueError:
            raise PolicyFileError(f"metadata {key}", f"must be JSON, got {text[:40]!r}", path) from None
    try:
        typed = PolicyMetadata.from_dict(metadata)
    except PolicyFileError as e:
        raise e.at(path) from None
    return OnnxPolicy(path=path, metadata=metadata, typed_metadata=typed, session=session, model=data)
