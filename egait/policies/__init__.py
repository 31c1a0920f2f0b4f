"""Trained policies shipped with egait, one directory each (numpy-free lookup, so the robot
computer can use it too):

    from egait import policies
    policies.onnx_path("go1_flat")     # .../egait/policies/go1_flat/policy.onnx
    policies.directory("go1_flat")     # policy.npz, config.json, metrics.jsonl, README.md

Each directory holds the exported ONNX actor (`policy.onnx`), the JAX parameters with their
TrainConfig (`policy.npz`, for `egait.trainer.load_policy`), the training config and metrics
log, and a README with how it was trained and what it was measured to do.
"""

from __future__ import annotations

import os

_HERE = os.path.dirname(os.path.abspath(__file__))


def names() -> list[str]:
    """The shipped policies (directories holding a policy.onnx)."""
    return sorted(d for d in os.listdir(_HERE) if os.path.isfile(os.path.join(_HERE, d, "policy.onnx")))


def directory(name: str = "go1_flat") -> str:
    """The directory of a shipped policy. Raises ValueError for an unknown name."""
    if name not in names():
        raise ValueError(f"policy name must be one of {names()}, got {name!r}")
    return os.path.join(_HERE, name)


def onnx_path(name: str = "go1_flat") -> str:
    """The exported ONNX file of a shipped policy."""
    return os.path.join(directory(name), "policy.onnx")
