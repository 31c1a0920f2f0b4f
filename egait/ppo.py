"""PPO as pure top-level functions, composed into ONE jitted train step.

    train_step(TrainState) = rollout (lax.scan over the horizon, vmap over envs, curriculum
                             updated every step) → normalizer update → GAE → clipped PPO
                             epochs over minibatches with the adaptive-KL learning rate

Everything the run needs lives in the `TrainState` pytree (params, optimizer state,
normalizers, curriculum, env states, keys, counters), so

  * several train steps can be `lax.scan`ned per host call (`make_train_fn`),
  * the whole training `vmap`s over seeds and over α_en (stack one `init_train_state` per
    policy, as `init_stacked_train_state` does, and vmap the train step), and
  * the env batch can be sharded over devices (`shard_train_state`): the jitted step is
    partitioned by XLA along the env axis and gradients / statistics reduce across devices.

Defaults (PPOConfig) are the authors' released ones: horizon 24, γ 0.99, λ 0.95, clip 0.2,
value coefficient 1.0 with clipped value loss, entropy 0.01, 5 epochs × 4 minibatches,
lr 1e-3 adapted to a KL target of 0.01, gradient norm 1.0.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from egait import curriculum as cur
from egait import networks as nw
from egait.config import PPOConfig, TrainConfig
from egait.env_interface import Environment, EnvParams, EnvState, EnvStateMismatch

# ---------------------------------------------------------------------------------------------
# GAE


def gae(rewards, values, bootstrap_value, terminated, truncated, gamma, lam, *, final_values=None):
    """Generalized advantage estimation with time-outs bootstrapped, not treated as terminal.

    Args:
      rewards: [T, B] r_t.
      values: [T, B] V(s_t).
      bootstrap_value: [B] V(s_T), the state after the last step.
      terminated: [T, B] bool, s_{t+1} is terminal (next value 0).
      truncated: [T, B] bool, the episode was cut by the time limit after step t; the next
        state is then bootstrapped from `final_values[t]`, the value of the observation the
        episode ended in (which the rollout supplies: after the auto-reset the stored next
        state belongs to a new episode). Without `final_values`, V(s_t) stands in for it (the
        approximation rsl_rl uses).
      gamma, lam: discount and GAE λ.
      final_values: [T, B] or None.
    Returns:
      (advantages [T, B], returns [T, B]) with returns = advantages + values. The advantage
      trace is cut at every episode end (terminated or truncated).
    """
    rewards, values = jnp.asarray(rewards), jnp.asarray(values)
    terminated = jnp.asarray(terminated, bool)
    truncated = jnp.asarray(truncated, bool) & ~terminated
    final_values = values if final_values is None else jnp.asarray(final_values)
    next_values = jnp.concatenate([values[1:], jnp.asarray(bootstrap_value)[None]], axis=0)
    next_values = jnp.where(truncated, final_values, next_values)
    next_values = jnp.where(terminated, 0.0, next_values)
    deltas = rewards + gamma * next_values - values
    cont = 1.0 - (terminated | truncated).astype(rewards.dtype)

    def back(adv_next, x):
        delta, c = x
        adv = delta + gamma * lam * c * adv_next
        return adv, adv

    _, adv = jax.lax.scan(back, jnp.zeros_like(bootstrap_value, dtype=rewards.dtype), (deltas, cont), reverse=True)
    return adv, adv + values


# ---------------------------------------------------------------------------------------------
# losses


@struct.dataclass
class Batch:
    """Flat training samples, [N, ...] (or [T, B, ...] before flattening)."""

    obs: jax.Array
    critic_obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    mean: jax.Array  # old policy mean, for the KL
    value: jax.Array
    advantage: jax.Array
    ret: jax.Array
    privileged: jax.Array  # [N, P] the estimator's targets (P = 0 without an estimator)


def surrogate_loss(log_prob, old_log_prob, advantage, clip):
    """Clipped PPO surrogate, −E[min(ρA, clip(ρ, 1±ε)A)]. Inputs [N]."""
    ratio = jnp.exp(log_prob - old_log_prob)
    return -jnp.mean(jnp.minimum(ratio * advantage, jnp.clip(ratio, 1.0 - clip, 1.0 + clip) * advantage))


def value_loss(value, old_value, ret, clip):
    """Clipped value loss, E[max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²)]. Inputs [N]."""
    clipped = old_value + jnp.clip(value - old_value, -clip, clip)
    return jnp.mean(jnp.maximum(jnp.square(value - ret), jnp.square(clipped - ret)))


def gaussian_kl(mean_old, log_std_old, mean_new, log_std_new, log_eps: float = 0.0):
    """KL(old ‖ new) of diagonal Gaussians, summed over the action dim. [...].

    `log_eps` > 0 computes the log-ratio of the stds as log(σ_new/σ_old + log_eps), as
    rsl_rl / walk-these-ways do (1e-5): the KL of two identical policies is then
    A·log(1 + log_eps) > 0 instead of exactly 0 (A: action size).
    """
    var_old, var_new = jnp.exp(2 * log_std_old), jnp.exp(2 * log_std_new)
    log_ratio = log_std_new - log_std_old if log_eps == 0.0 else jnp.log(jnp.exp(log_std_new - log_std_old) + log_eps)
    return jnp.sum(log_ratio + (var_old + jnp.square(mean_old - mean_new)) / (2 * var_new) - 0.5, axis=-1)


def adapt_learning_rate(lr: jax.Array, kl: jax.Array, cfg: PPOConfig) -> jax.Array:
    """The adaptive-KL rule of rsl_rl / walk-these-ways, for one minibatch.

    lr ÷ 1.5 when kl > 2·desired_kl; lr × 1.5 when 0 < kl < desired_kl / 2; else unchanged;
    then clipped to `lr_bounds`. A KL of exactly 0 (the first minibatch of an update, where
    the policy has not moved yet) carries no information and leaves the rate alone.

    Args:
      lr: [] current learning rate.
      kl: [] mean KL(rollout policy ‖ current policy) on the minibatch.
    Returns:
      [] the learning rate for this minibatch's gradient step.
    """
    lr = jnp.where(kl > 2.0 * cfg.desired_kl, lr / 1.5,
                   jnp.where((kl < 0.5 * cfg.desired_kl) & (kl > 0.0), lr * 1.5, lr))
    return jnp.clip(lr, *cfg.lr_bounds)


def trainable(params: nw.PolicyParams) -> dict:
    """The parameters the optimizer updates (the normalizers are statistics, not trained)."""
    return {"actor": params.actor, "critic": params.critic, "log_std": params.log_std}


def with_trainable(params: nw.PolicyParams, t: dict) -> nw.PolicyParams:
    return params.replace(actor=t["actor"], critic=t["critic"], log_std=t["log_std"])


def ppo_loss(params: nw.PolicyParams, nets: nw.Networks, batch: Batch, cfg: PPOConfig):
    """Total PPO loss on a minibatch, and its parts."""
    adv = batch.advantage
    if cfg.normalize_advantages:
        adv = (adv - jnp.mean(adv)) / (jnp.std(adv) + 1e-8)
    dist = nw.distribution(nets, params, batch.obs)
    log_prob = dist.log_prob(batch.action)
    entropy = jnp.mean(dist.entropy())
    pg = surrogate_loss(log_prob, batch.log_prob, adv, cfg.clip)
    v = nw.value(nets, params, batch.critic_obs)
    vl = value_loss(v, batch.value, batch.ret, cfg.value_clip)
    total = pg + cfg.value_coef * vl - cfg.entropy_coef * entropy
    return total, {"loss/policy": pg, "loss/value": vl, "loss/entropy": entropy, "loss/total": total}


# ---------------------------------------------------------------------------------------------
# train state


@struct.dataclass
class Knobs:
    """Training settings that are traced values rather than static config, so that policies
    differing in them train side by side, vmapped, in one program (as α_en does through
    `EnvParams`). Built from a TrainConfig by `knobs_from_config`.

    update_normalizers: [] bool, fold each rollout into the observation normalizers
      (`NetworkConfig.normalize_obs`); False keeps them at the identity (mean 0, std 1).
    """

    update_normalizers: jax.Array


def knobs_from_config(cfg: TrainConfig) -> Knobs:
    return Knobs(update_normalizers=jnp.asarray(cfg.network.normalize_obs, bool))


@struct.dataclass
class TrainState:
    """Everything a run needs to continue exactly where it stopped."""

    params: nw.PolicyParams
    opt_state: Any
    env_params: EnvParams
    env_state: EnvState  # batched over envs, [B, ...]
    key: jax.Array
    iteration: jax.Array  # [] int
    env_steps: jax.Array  # [] float (exact up to 2**53)
    knobs: Knobs
    estimator_opt_state: Any = None  # the estimator's optimizer state (None without one)
    # PPO's record of the episodes (what `episode/return` logs). Last, so that a checkpoint
    # written before it existed holds this state's leaves but its
    episodes: Episodes | None = None


def make_optimizer(cfg: PPOConfig) -> optax.GradientTransformation:
    """Adam with global-norm clipping; the learning rate is a hyperparameter in the state so
    that the adaptive-KL schedule can change it inside the jitted step."""
    return optax.inject_hyperparams(
        lambda learning_rate: optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(learning_rate))
    )(learning_rate=cfg.learning_rate)


def make_estimator_optimizer(nets: nw.Networks) -> optax.GradientTransformation:
    """Adam at the estimator's own learning rate (the released adaptation module's 1e-3)."""
    return optax.adam(nets.config.estimator.learning_rate)


def learning_rate(ts: TrainState) -> jax.Array:
    """The current (KL-adapted) learning rate of the PPO optimizer, []."""
    return ts.opt_state.hyperparams["learning_rate"]


def with_learning_rate(opt_state, lr: jax.Array):
    """`opt_state` of `make_optimizer` with its learning rate set to `lr`, []."""
    return opt_state._replace(hyperparams={**opt_state.hyperparams, "learning_rate": jnp.asarray(lr, jnp.float32)})


def init_train_state(env: Environment, nets: nw.Networks, cfg: TrainConfig, key: jax.Array, alpha=None,
                     env_params=None, random_start=None) -> TrainState:
    """A fresh TrainState. Stack one per policy on a leading axis (`init_stacked_train_state`)
    to train several policies in one vmapped program; vmapping this function itself works on
    a GPU, but on a CPU its batched QR (the orthogonal initializer) can deadlock jaxlib's
    thread pool (two batched LAPACK QRs at once on a 2-thread pool each wait for workers the
    other holds). Policies whose configs differ only in per-policy fields
    (`egait.policy_axis.PER_POLICY_FIELDS`) each get their state from their own `cfg` and
    `env_params` and still share one program.

    Args:
      cfg: this policy's TrainConfig (its PPO knobs are read here).
      key: the run's PRNG key (from the seed).
      alpha: [] α_en (None: the one in `env_params`).
      env_params: this policy's env parameters (None: `env.default_params()`).
      random_start: [] bool, start the envs' first episodes at random steps
        (`EnvConfig.start_at_random_step`; None: `cfg`'s).
    """
    k_params, k_env, k_run = jax.random.split(key, 3)
    params = nw.init_params(k_params, nets, env.obs_size, env.critic_obs_size)
    env_params = env.default_params() if env_params is None else env_params
    if alpha is not None:
        env_params = env_params.replace(alpha=jnp.asarray(alpha, jnp.float32))
    env_state = jax.vmap(env.reset, in_axes=(None, 0))(env_params, jax.random.split(k_env, cfg.ppo.num_envs))
    random_start = cfg.env.start_at_random_step if random_start is None else random_start
    if not (isinstance(random_start, bool) and not random_start):  # static False: the states as they were
        # walk-these-ways' init_at_random_ep_len: the first episodes end at spread-out times
        steps = cur.random_start_steps(jax.random.fold_in(k_env, 1), cfg.ppo.num_envs, cfg.env.episode_steps)
        ep = env_state.episode
        env_state = env_state.replace(episode=ep.replace(step=jnp.where(random_start, steps, ep.step)))
    est_opt = None if nets.estimator is None else make_estimator_optimizer(nets).init(params.estimator)
    ts = TrainState(params=params, opt_state=make_optimizer(cfg.ppo).init(trainable(params)), env_params=env_params,
                    env_state=env_state, key=k_run, iteration=jnp.zeros((), jnp.int32),
                    env_steps=jnp.zeros((), jnp.float32), knobs=knobs_from_config(cfg), estimator_opt_state=est_opt,
                    episodes=Episodes.zeros(cfg.ppo.num_envs))
    # distinct buffers for every leaf: the jitted train function donates its input
    return jax.tree.map(lambda x: jnp.array(x, copy=True), ts)


def init_stacked_train_state(env: Environment, nets: nw.Networks, cfg: TrainConfig,
                             policy_configs: Sequence[TrainConfig]) -> TrainState:
    """One fresh TrainState per policy of one program, stacked on a leading policy axis [P, ...].

    Args:
      cfg: the run's base config (its static fields: the program).
      policy_configs: P per-policy configs (`egait.policy_axis.PolicySpec.config`); each gives
        its policy's key (from its seed), env parameters and PPO knobs.

    Initialized one policy at a time (one compiled init, called P times): a vmapped
    orthogonal initializer runs batched QRs, which can deadlock XLA's CPU thread pool
    (see `init_train_state`)."""
    random = any(c.env.start_at_random_step for c in policy_configs)
    init = jax.jit(lambda k, ep, knobs, start: init_train_state(
        env, nets, cfg, k, env_params=ep, random_start=start if random else False).replace(knobs=knobs))
    states = [init(jax.random.PRNGKey(c.seed), env.default_params(config=c.env), knobs_from_config(c),
                   jnp.asarray(c.env.start_at_random_step)) for c in policy_configs]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


# ---------------------------------------------------------------------------------------------
# rollout


@struct.dataclass
class Transition:
    obs: jax.Array  # [B, obs]
    critic_obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    mean: jax.Array
    value: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    final_value: jax.Array
    privileged: jax.Array  # [B, P] the estimator's targets


EPISODE_WINDOW = 100  # finished episodes the logged episode means are over (rsl_rl's reward buffer)


@struct.dataclass
class Episodes:
    """PPO's own record of one policy's episodes, from the rewards it trains on.

    running_return: [B] each env's return so far in its running episode: the sum of the step
      rewards PPO optimizes, whatever the env's own `done_return` says (an env subclass that
      rescales its reward is logged as trained).
    returns, lengths, fell: [EPISODE_WINDOW] the last finished episodes' return, length
      (steps) and whether they ended in a terminal state (1.0) or a time-out (0.0), a ring
      buffer; `count` [] int32 episodes finished in all, so `min(count, EPISODE_WINDOW)` slots
      hold episodes.
    """

    running_return: jax.Array
    returns: jax.Array
    lengths: jax.Array
    fell: jax.Array
    count: jax.Array

    @classmethod
    def zeros(cls, num_envs: int) -> "Episodes":
        w = jnp.zeros(EPISODE_WINDOW)
        return cls(running_return=jnp.zeros(num_envs), returns=w, lengths=w, fell=w, count=jnp.zeros((), jnp.int32))

    def after_step(self, reward: jax.Array, done: jax.Array, length: jax.Array, terminated: jax.Array) -> "Episodes":
        """The record after one step of every env ([B] each): the returns summed, and the
        episodes that ended on it filed into the ring (the last EPISODE_WINDOW of them, where
        more end at once), in env order."""
        ret = self.running_return + reward
        n = jnp.sum(done.astype(jnp.int32))
        rank = jnp.cumsum(done.astype(jnp.int32)) - 1  # 0 … n − 1 over the envs that ended
        slot = jnp.where(done & (rank >= n - EPISODE_WINDOW), (self.count + rank) % EPISODE_WINDOW, EPISODE_WINDOW)
        put = lambda ring, v: ring.at[slot].set(jnp.asarray(v, ring.dtype), mode="drop")  # noqa: E731 (slot N: dropped)
        return Episodes(running_return=jnp.where(done, 0.0, ret), returns=put(self.returns, ret),
                        lengths=put(self.lengths, length), fell=put(self.fell, terminated), count=self.count + n)

    def means(self) -> dict:
        """The logged episode statistics: `episode/return`, `episode/length` and
        `episode/fall_fraction`, means over the last finished episodes (at most EPISODE_WINDOW;
        0 while none has ended), and `episode/window`, how many they are (0: none yet)."""
        filled = jnp.minimum(self.count, EPISODE_WINDOW)
        valid = jnp.arange(EPISODE_WINDOW) < filled
        mean = lambda x: jnp.sum(jnp.where(valid, x, 0.0)) / jnp.maximum(filled, 1)  # noqa: E731
        return {"episode/return": mean(self.returns), "episode/length": mean(self.lengths),
                "episode/fall_fraction": mean(self.fell), "episode/window": filled}


def rollout(env: Environment, nets: nw.Networks, params: nw.PolicyParams, env_params: EnvParams,
            env_state: EnvState, key: jax.Array, horizon: int, episodes: Episodes | None = None):
    """Runs the stochastic policy for `horizon` steps on every env of the batch `env_state`
    (see `egait.env_interface.Environment`; `update_params` runs after every step).

    Args:
      episodes: PPO's record of the envs' episodes (None: a fresh one), carried on.
    Returns:
      (env_params, env_state, transitions [T, B, ...], step_metrics {name: [T]}, episodes
      after the rollout).
    """
    vstep = jax.vmap(env.step, in_axes=(None, 0, 0))
    vobs = jax.vmap(env.observation)
    terms = nets.config.estimator.terms
    vpriv = jax.vmap(lambda st: env.privileged(st, terms)) if nets.estimator is not None else None

    def one(carry, k):
        ep, es, record = carry
        obs = vobs(es)
        dist = nw.distribution(nets, params, obs)
        action = dist.sample(seed=k)
        log_prob = dist.log_prob(action)
        val = nw.value(nets, params, es.critic_obs)
        priv = vpriv(es) if vpriv is not None else jnp.zeros((obs.shape[0], 0))
        nxt = vstep(ep, es, action)
        check_same_state(es, nxt)
        final_value = nw.value(nets, params, nxt.final_critic_obs)
        ep = env.update_params(ep, nxt)
        tr = Transition(obs=obs, critic_obs=es.critic_obs, action=action, log_prob=log_prob, mean=dist.mean(),
                        value=val, reward=nxt.reward, terminated=nxt.terminated, truncated=nxt.truncated,
                        final_value=final_value, privileged=priv)
        done = nxt.terminated | nxt.truncated
        m = dict(env.metrics(nxt))
        m.update({"reward/total": jnp.mean(nxt.reward), "episode/done": jnp.sum(done)})
        return (ep, nxt, record.after_step(nxt.reward, done, nxt.done_length, nxt.terminated)), (tr, m)

    if episodes is None:
        episodes = Episodes.zeros(jax.tree.leaves(env_state)[0].shape[0])
    (env_params, env_state, episodes), (trs, ms) = jax.lax.scan(
        one, (env_params, env_state, episodes), jax.random.split(key, horizon))
    return env_params, env_state, trs, ms, episodes


def check_same_state(before: EnvState, after: EnvState) -> None:
    """Refuses, while the rollout is traced (before anything compiles), an env whose `step`
    returns a state of another structure than it was given: a reward term or other field
    that its step adds and its reset lacks would otherwise stop `lax.scan` with a pytree
    mismatch. Raises EnvStateMismatch naming the fields that one has and the other lacks."""
    if jax.tree.structure(before) == jax.tree.structure(after):
        return
    paths = lambda tree: {jax.tree_util.keystr(k) for k, _ in jax.tree_util.tree_flatten_with_path(tree)[0]}  # noqa: E731
    b, a = paths(before), paths(after)
    parts = [f"the step adds {sorted(a - b)}" if a - b else "", f"drops {sorted(b - a)}" if b - a else ""]
    what = " and ".join(p for p in parts if p) or "its structure changes"
    raise EnvStateMismatch(f"env state: {what} (step vs reset; e.g. a reward_terms key only the step sets): reset "
                           "and step must give states of one structure")


def _summarize(ms: dict, episodes: Episodes) -> dict:
    """Reduces per-step metrics [T] to one value per iteration: the env's floating metrics
    averaged, its integer ones (counts) summed; `episode/count`, the episodes that ended in
    this iteration, and the means over the last finished ones (`Episodes.means`)."""
    out = {k: jnp.sum(v) if jnp.issubdtype(v.dtype, jnp.integer) else jnp.mean(v)
           for k, v in ms.items() if not k.startswith("episode/")}
    out["episode/count"] = jnp.sum(ms["episode/done"])
    out.update(episodes.means())
    return out


# ---------------------------------------------------------------------------------------------
# update


def minibatch_epochs(step: Callable, carry, batch: Batch, key: jax.Array, cfg: PPOConfig):
    """`epochs` passes over `minibatches` shuffled minibatches of the flat batch [N, ...]
    (N // minibatches samples each, the remainder left out), `step(carry, minibatch)` on each.

    Returns:
      (the final carry, step's outputs stacked [epochs, minibatches, ...]).
    """
    n = batch.obs.shape[0]
    mb = n // cfg.minibatches

    def epoch(carry, k):
        perm = jax.random.permutation(k, n)[: mb * cfg.minibatches].reshape(cfg.minibatches, mb)
        return jax.lax.scan(lambda c, idx: step(c, jax.tree.map(lambda x: x[idx], batch)), carry, perm)

    return jax.lax.scan(epoch, carry, jax.random.split(key, cfg.epochs))


def update(nets: nw.Networks, params: nw.PolicyParams, opt_state, batch: Batch, key: jax.Array, cfg: PPOConfig,
           optimizer: optax.GradientTransformation):
    """`epochs` passes over `minibatches` shuffled minibatches of the flat batch [N, ...].

    Before every gradient step, the KL between the rollout policy and the current one on the
    minibatch adapts the learning rate (`adapt_learning_rate`), as rsl_rl / walk-these-ways do.
    """
    grad_fn = jax.grad(lambda t, p, b: ppo_loss(with_trainable(p, t), nets, b, cfg), has_aux=True)
    rollout_log_std = params.log_std

    def minibatch_step(carry, b):
        params, opt_state = carry
        if cfg.adaptive_lr:
            new_mean = nw.action_mean(nets, params, b.obs)
            kl = jnp.mean(gaussian_kl(b.mean, rollout_log_std, new_mean, params.log_std, cfg.kl_log_eps))
            opt_state.hyperparams["learning_rate"] = adapt_learning_rate(opt_state.hyperparams["learning_rate"], kl,
                                                                         cfg)
        else:
            kl = jnp.zeros(())
        t = trainable(params)
        grads, aux = grad_fn(t, params, b)
        updates, opt_state = optimizer.update(grads, opt_state, t)
        new_params = with_trainable(params, optax.apply_updates(t, updates))
        grad_norm = jnp.sqrt(sum(jnp.sum(jnp.square(g)) for g in jax.tree.leaves(grads)))
        aux = dict(aux, **{"ppo/kl": kl, "ppo/grad_norm": grad_norm})
        return (new_params, opt_state), aux

    (params, opt_state), aux = minibatch_epochs(minibatch_step, (params, opt_state), batch, key, cfg)
    return params, opt_state, jax.tree.map(jnp.mean, aux)


def estimator_loss(nets: nw.Networks, params: nw.PolicyParams, obs: jax.Array, target: jax.Array):
    """Mean squared error of the estimate, E[(estimate(obs) − target)²] over samples and terms.

    Args:
      obs: [N, obs_size] observation histories; target: [N, P] the true scaled terms.
    """
    return jnp.mean(jnp.square(nw.estimate(nets, params, obs) - target))


def estimator_update(nets: nw.Networks, params: nw.PolicyParams, opt_state, batch: Batch, key: jax.Array,
                     cfg: PPOConfig, optimizer: optax.GradientTransformation):
    """The estimator's regression on the rollout: `epochs` passes over `minibatches` shuffled
    minibatches, one Adam step each (the released adaptation module's schedule), touching
    only `params.estimator`.

    Returns:
      (params, opt_state, {"estimator/loss": mean minibatch loss before each step}).
    """
    grad_fn = jax.value_and_grad(lambda e, b: estimator_loss(nets, params.replace(estimator=e), b.obs, b.privileged))

    def minibatch_step(carry, b):
        est, opt_state = carry
        loss, grads = grad_fn(est, b)
        updates, opt_state = optimizer.update(grads, opt_state, est)
        return (optax.apply_updates(est, updates), opt_state), loss

    (est, opt_state), losses = minibatch_epochs(minibatch_step, (params.estimator, opt_state), batch, key, cfg)
    return params.replace(estimator=est), opt_state, {"estimator/loss": jnp.mean(losses)}


def collect_batch(env: Environment, nets: nw.Networks, cfg: PPOConfig, ts: TrainState, key: jax.Array):
    """The train step's first half: a rollout of the current policy, GAE, this rollout folded
    into the normalizers (where `ts.knobs` says so), and the flat batch [N, ...] with its
    log-probabilities, means and values measured under the new statistics.

    Returns:
      (params with the new statistics, batch, env_params, env_state, transitions [T, B, ...],
      per-step metrics {name: [T]}, the episode record after the rollout).
    """
    env_params, env_state, trs, ms, episodes = rollout(env, nets, ts.params, ts.env_params, ts.env_state, key,
                                                       cfg.horizon, ts.episodes)
    bootstrap = nw.value(nets, ts.params, env_state.critic_obs)
    adv, ret = gae(trs.reward, trs.value, bootstrap, trs.terminated, trs.truncated, cfg.gamma, cfg.lam,
                   final_values=trs.final_value)
    # normalizer statistics from this rollout, before the update (as Brax does), so the
    # update and the next rollout see the same normalization
    freeze = nets.config.normalizer_freeze_after
    updated = ts.params.replace(obs_norm=nw.update_normalizer(ts.params.obs_norm, trs.obs, freeze),
                                critic_norm=nw.update_normalizer(ts.params.critic_norm, trs.critic_obs, freeze))
    params = jax.tree.map(lambda new, old: jnp.where(ts.knobs.update_normalizers, new, old), updated, ts.params)
    flat = lambda x: x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:])
    batch = Batch(obs=flat(trs.obs), critic_obs=flat(trs.critic_obs), action=flat(trs.action),
                  log_prob=flat(trs.log_prob), mean=flat(trs.mean), value=flat(trs.value),
                  advantage=flat(adv), ret=flat(ret), privileged=flat(trs.privileged))
    # the rollout acted under the previous normalizer statistics; measure the ratio and the
    # KL from the same policy under the new ones, so that a change of statistics is not
    # mistaken for a policy step (it would collapse the adaptive learning rate)
    dist = nw.distribution(nets, params, batch.obs)
    batch = batch.replace(log_prob=dist.log_prob(batch.action), mean=dist.mean(),
                          value=nw.value(nets, params, batch.critic_obs))
    return params, batch, env_params, env_state, trs, ms, episodes


def make_train_step(env: Environment, nets: nw.Networks, cfg: TrainConfig) -> Callable[[TrainState], tuple]:
    """The single train step: rollout + curriculum + normalizer + GAE + PPO update.

    Returns:
      train_step(ts) → (ts, metrics dict of scalars). Pure; jit/vmap/scan it.
    """
    pc = cfg.ppo
    optimizer = make_optimizer(pc)
    est_optimizer = make_estimator_optimizer(nets)

    def train_step(ts: TrainState):
        k_roll, k_upd, k_next = jax.random.split(ts.key, 3)
        params, batch, env_params, env_state, trs, ms, episodes = collect_batch(env, nets, pc, ts, k_roll)
        params, opt_state, losses = update(nets, params, ts.opt_state, batch, k_upd, pc, optimizer)
        est_state = ts.estimator_opt_state
        if nets.estimator is not None:
            k_est = jax.random.fold_in(k_upd, 1)  # the PPO update's key stream stays as without an estimator
            params, est_state, est_losses = estimator_update(nets, params, est_state, batch, k_est, pc, est_optimizer)
            losses = dict(losses, **est_losses)
        metrics = _summarize(ms, episodes)
        metrics.update(losses)
        metrics.update(env.params_metrics(env_params))
        metrics["ppo/learning_rate"] = opt_state.hyperparams["learning_rate"]
        metrics["ppo/action_std"] = jnp.mean(jnp.exp(params.log_std))
        metrics["ppo/value_mean"] = jnp.mean(trs.value)
        # a blown-up statistic blinds the policy to those inputs; make it visible in the log
        metrics["normalizer/obs_max_std"] = jnp.max(params.obs_norm.std)
        metrics["normalizer/critic_max_std"] = jnp.max(params.critic_norm.std)
        new = TrainState(params=params, opt_state=opt_state, env_params=env_params, env_state=env_state,
                         key=k_next, iteration=ts.iteration + 1,
                         env_steps=ts.env_steps + pc.horizon * pc.num_envs, knobs=ts.knobs,
                         estimator_opt_state=est_state, episodes=episodes)
        return new, metrics

    return train_step


def make_train_fn(env: Environment, nets: nw.Networks, cfg: TrainConfig, num_policies: int | None = None) -> Callable:
    """`steps_per_call` train steps scanned inside one jitted call.

    Args:
      num_policies: if given, the TrainState carries a leading policy axis (seeds × α) and
        the step is vmapped over it; over an axis of one policy, the step runs on its one
        slice instead (the same computation: vmap's batching of the step's scans would trace
        it a second time, doubling the trace of cpu-smoke's train step, 13 s to 7 s on a CPU).
    Returns:
      jitted fn(ts) → (ts, metrics of the last step). The input state is donated.
    """
    step = make_train_step(env, nets, cfg)
    if num_policies == 1:
        one = step

        def step(ts):
            ts, metrics = one(jax.tree.map(lambda x: x[0], ts))
            return jax.tree.map(lambda x: x[None], (ts, metrics))
    elif num_policies is not None:
        step = jax.vmap(step)

    def many(ts):
        ts, ms = jax.lax.scan(lambda s, _: step(s), ts, None, length=cfg.steps_per_call)
        return ts, jax.tree.map(lambda x: x[-1], ms)

    return jax.jit(many, donate_argnums=0)


# ---------------------------------------------------------------------------------------------
# devices


def env_mesh(devices=None) -> jax.sharding.Mesh:
    """A 1-D mesh named "data" over the given (default: all visible) devices."""
    devices = jax.devices() if devices is None else devices
    return jax.sharding.Mesh(np.asarray(devices), ("data",))


def shard_train_state(ts: TrainState, mesh: jax.sharding.Mesh, policy_axis: bool = False) -> TrainState:
    """Places the env batch of `ts` split over the mesh's "data" axis, the rest replicated.

    The number of envs must be divisible by the number of devices. The jitted train step
    then runs data-parallel: physics and rollout stay on each device; minibatch gathers,
    gradient and statistics reductions cross devices as XLA inserts them.
    """
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P

    lead = (None,) if policy_axis else ()
    n_dev = mesh.devices.size
    repl = NamedSharding(mesh, P())

    def place_env(x):
        num_envs = x.shape[len(lead)]
        if num_envs % n_dev:
            raise ValueError(f"PPOConfig.num_envs={num_envs} must be divisible by the {n_dev} devices")
        return jax.device_put(x, NamedSharding(mesh, P(*lead, "data")))

    env_state = jax.tree.map(place_env, ts.env_state)
    running = None if ts.episodes is None else place_env(ts.episodes.running_return)
    rest = jax.tree.map(lambda x: jax.device_put(x, repl), ts.replace(env_state=None))
    if running is not None:
        rest = rest.replace(episodes=rest.episodes.replace(running_return=running))
    return rest.replace(env_state=env_state)
