"""A trained policy on disk: `policy.npz`, its parameters with the config it was trained with.

A policy file is an `egait.checkpoint` of `PolicyParams` whose metadata holds the
TrainConfig (`config`), the observation and action sizes the networks were built for
(`obs_size`, `critic_obs_size`, `action_size`), the observation layout the policy trained on
(`obs_spec`: terms, scales, history, the noise half-widths it saw; what the exporter writes
into the ONNX file) and whatever the writer stamps on it (iteration, env steps, device, …).
Loading rebuilds the networks from the config and the sizes, then restores the parameters
into them. Files written before the sizes or the layout were stored load too: their sizes
are recomputed from the config's robot and env settings (which imports the MJX environment;
nothing else here does), their layout by `trained_obs_spec`, the one builder of it.

Used by export, evaluation and the benchmarks without the training loop.
"""

from __future__ import annotations

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np

from egait import checkpoint
from egait import networks as nw
from egait.config import EnvConfig, TrainConfig
from egait.obs import ObsSpec

SIZE_KEYS = ("obs_size", "critic_obs_size", "action_size")


@dataclasses.dataclass(frozen=True)
class Policy:
    """A trained policy: networks, parameters, the config it was trained with, metadata."""

    nets: nw.Networks
    params: nw.PolicyParams
    config: TrainConfig
    metadata: dict
    path: str | None = None  # the policy.npz it was loaded from (None: built in memory)

    def act(self, obs):
        """Deterministic action [..., action_size] for obs [..., obs_size]."""
        return nw.make_policy(self.nets, self.params, deterministic=True)(obs)

    @property
    def obs_spec(self) -> ObsSpec:
        """The observation layout the policy trained on: as its file recorded it (`obs_spec`),
        or, for files written before the layout was stored (and a Policy built from a bare
        (params, config) pair), `trained_obs_spec` of its config.

        Raises:
          ValueError: the file stores none and its config's layout is not the size the
            networks read (a policy of an env its config does not describe).
        """
        stored = self.metadata.get("obs_spec")
        if stored is not None:
            return ObsSpec.from_json(json.dumps(stored))
        spec, obs_size = trained_obs_spec(self.config.env), param_sizes(self.params)["obs_size"]
        if spec.size != obs_size:
            raise ValueError(f"policy obs_spec: none stored, and the config's env ({self.config.env.robot}, "
                             f"{self.config.env.observation}) reads {spec.size} values, the networks {obs_size}")
        return spec


def trained_obs_spec(env_config: EnvConfig) -> ObsSpec:
    """The observation layout a policy trained with `env_config` saw: its robot's joints, its
    observation set and its extension modules' terms, history length, and the noise
    half-widths it was trained with (`env_config.noise`, signal units, and the extension
    terms' own; all 0 when the noise was off), as the env applies them.

    Written into every policy file at training time (`save_policy`) and read back from there;
    built here only for files that predate that."""
    return policy_obs_spec(env_config).with_noise(env_config.noise.by_term() if env_config.noise.enabled else None)


def policy_obs_spec(config: EnvConfig) -> ObsSpec:
    """The policy observation's layout of an env with this config (noise aside): its
    observation set, then the observation terms of its extension modules (`ObsSpec.extended`).
    The one builder of it: the env (`egait.env.policy_obs_spec`) reads it from here, as it
    reads `critic_obs_spec`."""
    from egait import extensions
    from egait.robots import get_robot

    spec = ObsSpec.for_joints(get_robot(config.robot).num_joints, config.history_len, config.observation)
    return spec.extended(tuple(extensions.load(config.extensions).observation_terms.values()))


def param_sizes(params: nw.PolicyParams) -> dict[str, int]:
    """{"obs_size", "critic_obs_size", "action_size"} of the networks `params` belong to."""
    return {"obs_size": int(np.shape(params.obs_norm.mean)[-1]),
            "critic_obs_size": int(np.shape(params.critic_norm.mean)[-1]),
            "action_size": int(np.shape(params.log_std)[-1])}


def critic_obs_spec(config: EnvConfig) -> ObsSpec:
    """The critic (privileged) observation's layout of an env with this config
    (`egait.obs.critic_spec`); its `step_size` is the critic observation's size."""
    from egait.obs import critic_spec
    from egait.randomization import critic_terms
    from egait.robots import get_robot

    return critic_spec(policy_obs_spec(config), critic_terms(config), len(get_robot(config.robot).foot_geoms))


def config_sizes(cfg: TrainConfig) -> dict[str, int]:
    """The sizes of the env that `cfg.env` describes (its robot, observation set, history
    length and critic terms), for policy files that do not store them. Imports MJX (the
    randomization's critic terms)."""
    from egait.robots import get_robot

    return {"obs_size": trained_obs_spec(cfg.env).size, "critic_obs_size": critic_obs_spec(cfg.env).step_size,
            "action_size": get_robot(cfg.env.robot).num_joints}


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
    """Writes PolicyParams with the TrainConfig it belongs to, its sizes and its observation
    layout (`trained_obs_spec`) (policy.npz, a few MB), atomically. Extra keyword arguments
    are stored as metadata (JSON values).

    The layout is stored only where it is the size the networks read: a policy trained on
    an env its config does not describe (a test stand-in) has none to export.

    Returns:
      path.
    """
    sizes, spec = param_sizes(params), trained_obs_spec(cfg.env)
    layout = {"obs_spec": json.loads(spec.to_json())} if spec.size == sizes["obs_size"] else {}
    return checkpoint.save(path, params, {"config": cfg.to_dict(), **sizes, **layout, **metadata})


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
    return Policy(nets=nets, params=jax.tree.map(jnp.asarray, params), config=cfg, metadata=meta, path=path)
