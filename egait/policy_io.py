"""A trained policy on disk: `policy.npz`, its parameters with the config it was trained with.

A policy file is an `egait.checkpoint` of `PolicyParams` whose metadata holds the
TrainConfig (`config`), the observation and action sizes the networks were built for
(`obs_size`, `critic_obs_size`, `action_size`) and whatever the writer stamps on it
(iteration, env steps, device, …). Loading rebuilds the networks from the config and the
sizes, then restores the parameters into them. Files written before the sizes were stored
load too: their sizes are recomputed from the config's robot and env settings (which
imports the MJX environment; nothing else here does).

Used by export, evaluation and the benchmarks without the training loop.
"""

from __future__ import annotations

import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np

from egait import checkpoint
from egait import networks as nw
from egait.config import TrainConfig

SIZE_KEYS = ("obs_size", "critic_obs_size", "action_size")


@dataclasses.dataclass(frozen=True)
class Policy:
    """A trained policy: networks, parameters, the config it was trained with, metadata."""

    nets: nw.Networks
    params: nw.PolicyParams
    config: TrainConfig
    metadata: dict

    def act(self, obs):
        """Deterministic action [..., action_size] for obs [..., obs_size]."""
        return nw.make_policy(self.nets, self.params, deterministic=True)(obs)


def param_sizes(params: nw.PolicyParams) -> dict[str, int]:
    """{"obs_size", "critic_obs_size", "action_size"} of the networks `params` belong to."""
    return {"obs_size": int(np.shape(params.obs_norm.mean)[-1]),
            "critic_obs_size": int(np.shape(params.critic_norm.mean)[-1]),
            "action_size": int(np.shape(params.log_std)[-1])}


def config_sizes(cfg: TrainConfig) -> dict[str, int]:
    """The sizes of the env that `cfg.env` describes (its robot, observation set, history
    length and critic terms), for policy files that do not store them. Imports the MJX env."""
    from egait.obs import ObsSpec
    from egait.robots import get_robot
    from egait.env import critic_obs_spec

    robot = get_robot(cfg.env.robot)
    spec = ObsSpec.for_joints(robot.num_joints, cfg.env.history_len, cfg.env.observation)
    return {"obs_size": spec.size, "critic_obs_size": critic_obs_spec(cfg.env).step_size,
            "action_size": robot.num_joints}


def policy_template(cfg: TrainConfig, sizes: dict | None = None) -> tuple[nw.Networks, nw.PolicyParams]:
    """The networks of a policy trained with `cfg` and zero parameters of their shapes.

    Args:
      sizes: {"obs_size", "critic_obs_size", "action_size"} (default: `config_sizes(cfg)`).
    Returns:
      (networks, PolicyParams of numpy zeros), a template for `checkpoint.restore`.
    """
    sizes = config_sizes(cfg) if sizes is None else sizes
    nets = nw.make_networks(sizes["action_size"], cfg.network)
    params = jax.eval_shape(lambda k: nw.init_params(k, nets, sizes["obs_size"], sizes["critic_obs_size"]),
                            jax.random.PRNGKey(0))
    params = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), params)
    return nets, params


def save_policy(path: str, params: nw.PolicyParams, cfg: TrainConfig, **metadata) -> str:
    """Writes PolicyParams with the TrainConfig it belongs to and its sizes (policy.npz, a few
    MB), atomically. Extra keyword arguments are stored as metadata (JSON values).

    Returns:
      path.
    """
    return checkpoint.save(path, params, {"config": cfg.to_dict(), **param_sizes(params), **metadata})


def load_policy(path: str) -> Policy:
    """Loads `policy.npz`, or the `policy.npz` inside a policy/run directory.

    Raises:
      FileNotFoundError: there is no such file.
      checkpoint.CheckpointError (a ValueError): the file is not an egait policy, or its
        parameters are not finite.
    """
    if os.path.isdir(path):
        path = os.path.join(path, "policy.npz")
    meta = checkpoint.read_metadata(path)
    if "config" not in meta:
        raise checkpoint.CheckpointError(f"{path} is an egait checkpoint but not a policy (no config in it)")
    cfg = TrainConfig.from_dict(meta["config"])
    stored = {k: int(meta[k]) for k in SIZE_KEYS} if all(k in meta for k in SIZE_KEYS) else None
    nets, template = policy_template(cfg, stored)
    params, meta = checkpoint.restore(path, template)
    bad = checkpoint.non_finite_leaves(params)
    if bad:
        raise checkpoint.CheckpointError(f"{path} holds non-finite parameters ({', '.join(bad[:3])})")
    return Policy(nets=nets, params=jax.tree.map(jnp.asarray, params), config=cfg, metadata=meta)
