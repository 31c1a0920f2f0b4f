"""Actor and critic MLPs, the Gaussian policy, and the running observation normalizer.

Asymmetric actor-critic: the actor reads the 30-step observation history (what the robot
has), the critic the privileged observation (clean signals, base velocity, randomization).
The normalizers are part of `PolicyParams`, so whatever holds the parameters (checkpoint,
ONNX export) holds the statistics too.

With an estimator (`NetworkConfig.estimator.terms`, the released code's adaptation module),
an MLP maps the normalized history to an estimate of randomized terms of the episode, and
the actor reads [history, estimate]. The estimate enters the actor without gradient: the
estimator learns by regression alone (`egait.ppo.estimator_update`), so its output stays an
estimate of the named terms, which the exported policy reports beside its actions.
"""

from __future__ import annotations

from typing import Callable, Sequence

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from egait.config import NetworkConfig

NORM_EPS = 1e-4


# ---------------------------------------------------------------------------------------------
# running observation statistics


@struct.dataclass
class Normalizer:
    """Running mean/variance (Chan et al.'s parallel Welford), over the leading axis.

    count: [] samples seen; mean: [D]; m2: [D] sum of squared deviations;
    updates: [] int number of `update_normalizer` calls (for freezing).
    """

    count: jax.Array
    mean: jax.Array
    m2: jax.Array
    updates: jax.Array

    @property
    def std(self) -> jax.Array:
        # unit variance before any data: an empty normalizer must not scale inputs by 1/√eps
        var = jnp.where(self.count > 0, self.m2 / jnp.maximum(self.count, 1.0), 1.0)
        return jnp.sqrt(var + NORM_EPS)


def init_normalizer(dim: int) -> Normalizer:
    return Normalizer(count=jnp.zeros(()), mean=jnp.zeros(dim), m2=jnp.zeros(dim), updates=jnp.zeros((), jnp.int32))


def update_normalizer(norm: Normalizer, batch: jax.Array, freeze_after: int = 0, axis_name: str | None = None
                      ) -> Normalizer:
    """Folds a batch [..., D] into the statistics.

    Args:
      freeze_after: stop updating after this many updates (0: never freeze).
      axis_name: if the batch is sharded over a named mapped axis, the statistics of all
        shards are combined (psum), so every device keeps identical statistics.
    """
    x = batch.reshape(-1, batch.shape[-1]).astype(jnp.float32)
    n = jnp.asarray(x.shape[0], jnp.float32)
    s1, s2 = jnp.sum(x, 0), None
    if axis_name is not None:
        n = jax.lax.psum(n, axis_name)
        s1 = jax.lax.psum(s1, axis_name)
    b_mean = s1 / n
    s2 = jnp.sum(jnp.square(x - b_mean), 0)
    if axis_name is not None:
        s2 = jax.lax.psum(s2, axis_name)
    total = norm.count + n
    delta = b_mean - norm.mean
    mean = norm.mean + delta * n / total
    m2 = norm.m2 + s2 + jnp.square(delta) * norm.count * n / total
    new = Normalizer(count=total, mean=mean, m2=m2, updates=norm.updates + 1)
    if freeze_after > 0:
        frozen = norm.updates >= freeze_after
        return jax.tree.map(lambda old, upd: jnp.where(frozen, old, upd), norm, new)
    return new


def normalize(norm: Normalizer, x: jax.Array, clip: float = 10.0) -> jax.Array:
    """clip((x − mean) / std, ±clip)."""
    return jnp.clip((x - norm.mean) / norm.std, -clip, clip)


# ---------------------------------------------------------------------------------------------
# networks


class MLP(nn.Module):
    """ELU MLP: hidden layers, then a linear output of size `out`."""

    hidden: Sequence[int]
    out: int
    out_scale: float = 1.0  # init scale of the output layer (small for the policy mean)

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.elu(nn.Dense(h, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_scale))(x)


@struct.dataclass
class PolicyParams:
    """Everything a trained policy is: actor, critic, log-std, both normalizers, and the
    estimator's parameters ({} without an estimator)."""

    actor: dict
    critic: dict
    log_std: jax.Array  # [action_size]
    obs_norm: Normalizer
    critic_norm: Normalizer
    estimator: dict = struct.field(default_factory=dict)


@struct.dataclass
class Networks:
    """The modules and the static network config (not a pytree: no arrays)."""

    actor: MLP = struct.field(pytree_node=False)
    critic: MLP = struct.field(pytree_node=False)
    config: NetworkConfig = struct.field(pytree_node=False)
    estimator: MLP | None = struct.field(pytree_node=False, default=None)

    @property
    def num_estimated(self) -> int:
        return 0 if self.estimator is None else self.estimator.out


def make_networks(action_size: int, config: NetworkConfig = NetworkConfig()) -> Networks:
    terms = config.estimator.terms
    estimator = MLP(tuple(config.estimator.hidden), len(terms), out_scale=1.0) if terms else None
    return Networks(actor=MLP(tuple(config.actor_hidden), action_size, out_scale=0.01),
                    critic=MLP(tuple(config.critic_hidden), 1, out_scale=1.0), config=config, estimator=estimator)


def init_params(key: jax.Array, nets: Networks, obs_size: int, critic_obs_size: int) -> PolicyParams:
    """Fresh parameters: orthogonal init, log-std = log(init_std), empty normalizers."""
    k_a, k_c, k_e = jax.random.split(key, 3)
    action_size = nets.actor.out
    return PolicyParams(
        actor=nets.actor.init(k_a, jnp.zeros((1, obs_size + nets.num_estimated))),
        critic=nets.critic.init(k_c, jnp.zeros((1, critic_obs_size))),
        log_std=jnp.full((action_size,), np.log(nets.config.init_std), jnp.float32),
        obs_norm=init_normalizer(obs_size),
        critic_norm=init_normalizer(critic_obs_size),
        estimator={} if nets.estimator is None else nets.estimator.init(k_e, jnp.zeros((1, obs_size))),
    )


def _norm(norm: Normalizer, x, nets: Networks):
    # always applied: with `normalize_obs=False` the statistics are never updated and stay the
    # identity (mean 0, std 1), so one code path serves both settings (and their vmapped mix)
    return normalize(norm, x, nets.config.obs_clip)


def estimate(nets: Networks, params: PolicyParams, obs: jax.Array) -> jax.Array:
    """The estimator's estimate of its terms (each scaled to [−1, 1] over its randomization
    range, `egait.env.Env.privileged`) from the observation history. [..., num_estimated]."""
    if nets.estimator is None:
        return jnp.zeros(obs.shape[:-1] + (0,), obs.dtype)
    return nets.estimator.apply(params.estimator, _norm(params.obs_norm, obs, nets))


def action_mean(nets: Networks, params: PolicyParams, obs: jax.Array) -> jax.Array:
    """Deterministic action: the actor's mean on normalized observations (and, with an
    estimator, its estimate, without gradient). [..., A]."""
    x = _norm(params.obs_norm, obs, nets)
    if nets.estimator is not None:
        x = jnp.concatenate([x, jax.lax.stop_gradient(nets.estimator.apply(params.estimator, x))], axis=-1)
    return nets.actor.apply(params.actor, x)


def distribution(nets: Networks, params: PolicyParams, obs: jax.Array) -> distrax.Distribution:
    """The Gaussian policy π(·|obs) with state-independent std."""
    mean = action_mean(nets, params, obs)
    return distrax.MultivariateNormalDiag(mean, jnp.broadcast_to(jnp.exp(params.log_std), mean.shape))


def value(nets: Networks, params: PolicyParams, critic_obs: jax.Array) -> jax.Array:
    """V(s) from the privileged observation. [...]."""
    return nets.critic.apply(params.critic, _norm(params.critic_norm, critic_obs, nets))[..., 0]


def make_policy(nets: Networks, params: PolicyParams, deterministic: bool = True) -> Callable:
    """The inference function used by evaluation, export and hardware.

    Returns:
      policy(obs [..., obs_size], key=None) → action [..., A]. A stochastic policy
      (deterministic=False) needs a key.
    """

    def policy(obs, key=None):
        if deterministic:
            return action_mean(nets, params, obs)
        if key is None:
            raise ValueError("make_policy(deterministic=False): policy(obs, key) needs a PRNG key")
        return distribution(nets, params, obs).sample(seed=key)

    return policy
