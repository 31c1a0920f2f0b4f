"""egait: energy-efficient legged locomotion in pure JAX on MuJoCo MJX.

Implements Liang, Sun, Zhu et al., "Adaptive Energy Regularization for Autonomous Gait
Transition and Energy-Efficient Quadruped Locomotion": the paper's reward
(R_motion + α_en R_en) · exp(−R_aux) on a batched Go1 environment, PPO in one jitted train
step, the paper's evaluation suite, ONNX export and a 50 Hz Go1 hardware runner.

Submodules are imported lazily, so that `import egait.hw` and `egait.hw.open_policy` work on a
robot computer without JAX:

    from egait import env, ppo, rewards, trainer
    from egait.rewards import energy
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

__all__ = [
    "actuator", "atomic_file", "checkpoint", "cli", "config", "curriculum", "env", "env_interface", "eval", "export",
    "extensions", "gait", "ground", "hildebrand", "hw", "kinematics", "layout", "metrics", "networks", "obs",
    "overrides", "plots", "policies", "policy_axis", "policy_io", "ppo", "presets", "randomization", "rewards",
    "robots", "run_dirs", "run_pack", "scene", "sim2real", "sim2sim", "terrain", "train_log", "trainer", "viewer",
    "warm_start",
]


def __getattr__(name: str):
    if name in __all__:
        return importlib.import_module(f"egait.{name}")
    raise AttributeError(f"module 'egait' has no attribute {name!r}")
